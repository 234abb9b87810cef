import math

import pytest

from hybrid_fx.units import Dimension, UnitError, parse_quantity, to_unit


@pytest.mark.parametrize(("text", "dim", "value"), [
    ("11.41 km/s", Dimension.VELOCITY, 1.141),
    ("1.27 mm", Dimension.LENGTH, 0.127),
    ("45 deg", Dimension.ANGLE, math.pi / 4),
    ("3 us", Dimension.TIME, 3.0),
    ("500 ns", Dimension.TIME, 0.5),
    ("70 GPa", Dimension.PRESSURE, 0.7),
    ("2700 kg/m3", Dimension.DENSITY, 2.7),
    ("1220 K", Dimension.TEMPERATURE, 1.22),
    ("0.884 J/(g*K)", Dimension.SPECIFIC_HEAT, 0.884e-2),
    (0.4826, Dimension.LENGTH, 0.4826),
    ("1e-3 g", Dimension.MASS, 1e-3),
])
def test_values_with_units_convert_to_internal_units(text, dim, value):
    assert parse_quantity(text, dim) == pytest.approx(value, rel=1e-14)


@pytest.mark.parametrize(("text", "dim"), [
    ("11.41 km/s", Dimension.LENGTH),  # wrong dimension
    ("12 furlongs", Dimension.LENGTH),  # unknown unit
    ("fast", Dimension.VELOCITY),  # no number
    (True, Dimension.LENGTH),  # not a quantity
    ([1, 2], Dimension.LENGTH),
])
def test_bad_quantities_are_rejected_with_the_accepted_units(text, dim):
    with pytest.raises(UnitError):
        parse_quantity(text, dim)


def test_to_unit_inverts_parse():
    assert to_unit(parse_quantity("7 km/s", Dimension.VELOCITY), Dimension.VELOCITY,
                   "km/s") == pytest.approx(7.0)
