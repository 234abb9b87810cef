"""The pure measurements of hybrid_fx.verification.problems (no mesh, no particles)."""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.verification.problems import (
    ARRIVAL_LEVELS,
    elastic_mode,
    elastic_wave,
    front_arrival,
)


def test_a_linear_ramp_arrives_at_its_middle():
    # v rises linearly from t0 to t0 + tau: the levels' mean is symmetric about the half,
    # so the arrival is t0 + tau / 2 whatever the sampling (linear interpolation is exact).
    t = np.linspace(0.0, 2.0, 37)
    t0, tau, plateau = 0.61, 0.47, 0.01
    v = plateau * np.clip((t - t0) / tau, 0.0, 1.0)
    assert front_arrival(t, v, plateau) == pytest.approx(t0 + tau / 2, rel=1e-12)


def test_a_staircase_reads_steadier_than_one_level():
    # A front rising in three steep stairs (risers 0.02 long, 0.13 apart, sampled every
    # 0.1), shifted by fractions of a sample: the half level's crossing jumps by 0.08 with
    # the shift (its riser falls between samples), the levels' mean by 0.04.
    t = np.arange(0.0, 3.0, 0.1)
    shifts = np.linspace(0.0, 0.3, 31)
    mean, half = [], []
    for s in shifts:
        v = sum(np.clip((t - a - s) / 0.02, 0.0, 1.0) for a in (1.0, 1.13, 1.26)) / 3
        mean.append(front_arrival(t, v, 1.0) - s)
        j = int(np.argmax(v > 0.5))
        half.append(t[j - 1] + (0.5 - v[j - 1]) * 0.1 / (v[j] - v[j - 1]) - s)
    assert np.ptp(mean) < 0.6 * np.ptp(half)
    assert np.mean(mean) == pytest.approx(np.mean(half), abs=1e-3)  # the same centre
    assert min(ARRIVAL_LEVELS) > 0.0 and max(ARRIVAL_LEVELS) < 1.0


def test_a_front_that_never_arrives_is_an_error():
    t = np.linspace(0.0, 1.0, 11)
    with pytest.raises(RuntimeError, match="never reached"):
        front_arrival(t, 0.5 * t, 1.0)  # reaches half the plateau only


@pytest.mark.parametrize("problem", [elastic_wave, elastic_mode])
def test_an_unknown_wave_geometry_is_refused_before_any_mesh(problem):
    with pytest.raises(ValueError, match="expected 'uniaxial' or 'bar', given 'rod'"):
        problem(MPI.COMM_WORLD, 0.05, geometry="rod")
