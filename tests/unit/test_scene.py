"""Scene validation: every bad value is rejected with file, field, expected, given."""

import copy
import math

import numpy as np
import pytest

from hybrid_fx.scene import Plate, SceneError, Sphere, parse_scene


def base():
    return {
        "scene": {"end_time": "3 us"},
        "resolution": {"cells_through_thinnest": 2},
        "bodies": [
            {"type": "plate", "name": "bumper", "material": "aluminium",
             "thickness": "1.27 mm", "size": ["3 cm", "3 cm"], "center": [0, 0, 0]},
            {"type": "sphere", "name": "ball", "material": "aluminium", "diameter": "5 mm",
             "center": [0, 0, "0.5 cm"],
             "velocity": {"speed": "7 km/s", "direction": [0, 0, -1]}},
        ],
    }


def test_valid_scene_parses_in_internal_units():
    s = parse_scene(base(), "demo.toml")
    plate, ball = s.bodies
    assert isinstance(plate, Plate) and isinstance(ball, Sphere)
    assert plate.thickness == pytest.approx(0.127)
    assert ball.radius == pytest.approx(0.25)
    assert ball.velocity.speed == pytest.approx(0.7)
    assert s.cell_size == pytest.approx(0.0635)
    assert s.end_time == 3.0 and s.output_interval == pytest.approx(0.3)
    assert set(s.materials) == {"aluminium"}


def test_sphere_by_mass_has_that_mass():
    d = base()
    del d["bodies"][1]["diameter"]
    d["bodies"][1]["mass"] = "1.38 g"
    d["bodies"][1]["center"] = [0, 0, "1 cm"]
    ball = parse_scene(d).bodies[1]
    assert 4 / 3 * math.pi * ball.radius**3 * 2.7 == pytest.approx(1.38, rel=1e-12)


def test_obliquity_is_measured_from_the_first_plate_normal():
    d = base()
    d["bodies"][1]["velocity"] = {"speed": "7 km/s", "obliquity": "45 deg"}
    v = parse_scene(d).bodies[1].velocity
    assert np.dot(v.direction, [0, 0, -1]) == pytest.approx(math.cos(math.pi / 4))


def mutate(path, value):
    d = copy.deepcopy(base())
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize(("path", "value", "field"), [
    (("bodies", 0, "thikness"), 1.0, "bodies[0].thikness"),  # unknown key
    (("bodies", 0, "thickness"), KeyError, "bodies[0].thickness"),  # missing key
    (("bodies", 0, "thickness"), "-1 mm", "bodies[0].thickness"),  # negative
    (("bodies", 0, "thickness"), "thick", "bodies[0].thickness"),  # wrong type
    (("bodies", 0, "size"), [1.0], "bodies[0].size"),
    (("bodies", 1, "center"), [0, 0, 0.1], "bodies[1]"),  # overlaps the plate
    (("bodies", 1, "material"), "unobtainium", "bodies[1].material"),
    (("bodies", 1, "velocity", "speed"), "7 km", "bodies[1].velocity.speed"),
    (("scene", "end_time"), 0, "scene.end_time"),
    (("scene", "colour"), "red", "scene.colour"),
    (("resolution", "cells_through_thinnest"), 0, "resolution.cells_through_thinnest"),
    (("numerics",), {"cfl": 2.0}, "numerics.cfl"),
    (("numerics",), {"viscosity_update": "implicit"}, "numerics.viscosity_update"),
    (("numerics",), {"contact_surface": "glue"}, "numerics.contact_surface"),
    (("numerics",), {"viscosity_linear_contact": -0.1}, "numerics.viscosity_linear_contact"),
    # the relaxation lives in kick-drift-kick's kicks: not with a Runge-Kutta scheme
    (("numerics",), {"viscosity_update": "kick", "scheme": "3bs"}, "numerics.viscosity_update"),
    (("materials",), {"al": {"base": "aluminium", "density": 0}}, "materials.al.density"),
    (("materials",), {"al": {"base": "aluminium", "colour": 1}}, "materials.al.colour"),
    (("materials",), {"al": {"base": "aluminium", "eos": "sesame"}}, "materials.al.eos"),
    # tungsten has no Tillotson constants in the library: all nine are needed
    (("materials",), {"w": {"base": "tungsten", "eos": "tillotson"}}, "materials.w.eos"),
    (("materials",), {"w": {"base": "tungsten", "tillotson": {"a": 0.5}}},
     "materials.w.tillotson.A"),
    (("materials",), {"al": {"base": "aluminium", "tillotson": {"A": "-1 GPa"}}},
     "materials.al.tillotson.A"),
    (("materials",), {"al": {"base": "aluminium", "tillotson": {"E_cv": "2 MJ/kg"}}},
     "materials.al.tillotson.E_cv"),
    (("materials",), {"al": {"base": "aluminium", "tillotson": {"E0": "5 GPa"}}},
     "materials.al.tillotson.E0"),  # a pressure where a specific energy is expected
    (("materials",), {"al": {"base": "aluminium", "tillotson": {"gamma": 1}}},
     "materials.al.tillotson.gamma"),
])
def test_bad_values_name_the_field(path, value, field):
    with pytest.raises(SceneError) as info:
        parse_scene(mutate(path, value), "bad.toml")
    err = info.value
    assert err.file == "bad.toml"
    assert err.field == field
    assert "expected" in str(err) and "given" in str(err)


def test_material_override_keeps_the_rest_of_the_base():
    d = base()
    d["materials"] = {"soft_al": {"base": "aluminium", "yield_initial": "0.1 GPa"}}
    d["bodies"][0]["material"] = "soft_al"
    m = parse_scene(d).materials["soft_al"]
    assert m.yield_initial == pytest.approx(1e-3)
    assert m.density == 2.7 and m.hugoniot_slope == 1.4


def test_tillotson_material_with_overridden_constants():
    # Given eos = "tillotson" on aluminium with two constants overridden (with units),
    # Then the material has the library's other constants and the new two in internal units.
    d = base()
    d["materials"] = {"al_t": {"base": "aluminium", "eos": "tillotson",
                               "tillotson": {"A": "70 GPa", "E_cv": "12 MJ/kg"}}}
    d["bodies"][0]["material"] = "al_t"
    m = parse_scene(d).materials["al_t"]
    assert m.eos.value == "tillotson"
    assert m.tillotson.A == pytest.approx(0.7) and m.tillotson.E_cv == pytest.approx(0.12)
    assert m.tillotson.b == 1.63 and m.tillotson.E_iv == pytest.approx(0.03)


def test_load_scene_resolution_overrides(tmp_path):
    from hybrid_fx.scene import load_scene

    path = tmp_path / "s.toml"
    path.write_text(
        '[scene]\nend_time = "1 us"\n[resolution]\ncells_through_thinnest = 2\n'
        '[[bodies]]\ntype = "plate"\nmaterial = "aluminium"\nthickness = "1 mm"\n'
        'size = ["1 cm", "1 cm"]\ncenter = [0, 0, 0]\n')
    assert load_scene(path).cell_size == pytest.approx(0.05)
    assert load_scene(path, cells_through_thinnest=4).cell_size == pytest.approx(0.025)
    assert load_scene(path, cell_size="2 mm").cell_size == pytest.approx(0.2)
    with pytest.raises(SceneError) as err:
        load_scene(path, cells_through_thinnest=4, cell_size="2 mm")
    assert err.value.field == "resolution"


def test_load_scene_viscosity_update_override(tmp_path):
    from hybrid_fx.scene import load_scene

    path = tmp_path / "s.toml"
    path.write_text(
        '[scene]\nend_time = "1 us"\n[resolution]\ncells_through_thinnest = 2\n'
        '[numerics]\nviscosity_update = "rates"\n'
        '[[bodies]]\ntype = "plate"\nmaterial = "aluminium"\nthickness = "1 mm"\n'
        'size = ["1 cm", "1 cm"]\ncenter = [0, 0, 0]\n')
    assert load_scene(path).numerics.viscosity_update == "rates"
    assert load_scene(path, viscosity_update="kick").numerics.viscosity_update == "kick"
    with pytest.raises(SceneError) as err:
        load_scene(path, viscosity_update="nowhere")
    assert err.value.field == "numerics.viscosity_update" and err.value.file == str(path)


def test_load_scene_contact_surface_override(tmp_path):
    from hybrid_fx.scene import load_scene

    path = tmp_path / "s.toml"
    path.write_text(
        '[scene]\nend_time = "1 us"\n[resolution]\ncells_through_thinnest = 2\n'
        '[[bodies]]\ntype = "plate"\nmaterial = "aluminium"\nthickness = "1 mm"\n'
        'size = ["1 cm", "1 cm"]\ncenter = [0, 0, 0]\n')
    assert load_scene(path).numerics.contact_surface == "cell_faces"
    assert load_scene(path, contact_surface="particles").numerics.contact_surface == \
        "particles"
    with pytest.raises(SceneError) as err:
        load_scene(path, contact_surface="glue")
    assert err.value.field == "numerics.contact_surface" and err.value.file == str(path)
