"""The kick-drift-kick TS: second order, symplectic, and the viscous stability limit k dt < 1.

A tiny system in the state layout of the model (blocks of 7: position, momentum, entropy
variable) is advanced through a PETSc TS of type python with the scheme's context, so the
tests exercise the very step the runs use, without a mesh.
"""

import numpy as np
import pytest

import hybrid_fx  # noqa: F401  (sets up the DOLFINx wheel before petsc4py)
from hybrid_fx.solvers.verlet import KickDriftKick

BLOCK = 7


def advance(rhs, y0, *, dt, steps, mass=1.0, relax=None):
    """Run the KDK TS on one local block from y0; returns the states after each step."""
    from petsc4py import PETSc

    n = y0.shape[0]
    x = PETSc.Vec().createSeq(n * BLOCK, comm=PETSc.COMM_SELF)
    x.getArray()[:] = y0.ravel()

    def f(ts, t, xv, fv):
        fv.getArray()[:] = rhs(t, xv.getArray(readonly=True).reshape(-1, BLOCK)).ravel()

    ts = PETSc.TS().create(PETSc.COMM_SELF)
    ts.setType(PETSc.TS.Type.PYTHON)
    ts.setPythonContext(KickDriftKick(np.full(n, mass), block=BLOCK, relax=relax))
    ts.setRHSFunction(f, x.duplicate())
    ts.setSolution(x)
    ts.setTime(0.0)
    ts.setTimeStep(dt)
    ts.setMaxSteps(steps + 1)
    ts.setUp()
    out = []
    for _ in range(steps):
        ts.step()
        out.append(x.getArray(readonly=True).reshape(-1, BLOCK).copy())
    assert ts.getTime() == pytest.approx(steps * dt)
    return np.array(out)


def oscillator(stiffness=1.0, damping=0.0, mass=1.0):
    """dc/dt = p/m, dp/dt = -K c - k p (p taken from the state handed in), dX/dt = 1."""

    def rhs(t, y):
        r = np.zeros_like(y)
        r[:, :3] = y[:, 3:6] / mass
        r[:, 3:6] = -stiffness * y[:, :3] - damping * y[:, 3:6]
        r[:, 6] = 1.0
        return r

    return rhs


def start(c=1.0, p=0.0):
    y = np.zeros((1, BLOCK))
    y[0, 0], y[0, 3] = c, p
    return y


def test_harmonic_oscillator_converges_at_second_order_and_keeps_its_energy():
    # Given a unit oscillator from c = 1, When it is run to t = 10 with dt and dt/2, Then the
    # position error falls by 4 (second order) and the energy stays within dt^2/8 of 1/2
    # (leapfrog's bounded modified-energy error).
    errors = []
    for dt in (0.1, 0.05):
        ys = advance(oscillator(), start(), dt=dt, steps=round(10 / dt))
        errors.append(abs(ys[-1, 0, 0] - np.cos(10.0)))
        energy = 0.5 * (ys[:, 0, 0] ** 2 + ys[:, 0, 3] ** 2)
        assert np.abs(energy - 0.5).max() < dt**2 / 8
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.05)


def test_entropy_variable_is_kicked_with_its_rate():
    # Given dX/dt = 1, When 7 steps of 0.3 are taken, Then X grew by exactly 2.1.
    y0 = start()
    y0[0, 6] = 1.0
    ys = advance(oscillator(), y0, dt=0.3, steps=7)
    assert ys[-1, 0, 6] == pytest.approx(3.1, abs=1e-12)


@pytest.mark.parametrize("k_dt, grows", [(0.98, False), (1.02, True)])
def test_pure_damping_is_stable_below_k_dt_of_1_and_unstable_above(k_dt, grows):
    # Given dp/dt = -k p evaluated at the predicted momentum (as the viscosity is), When 400
    # steps are taken at k dt = 0.98 and 1.02, Then the momentum decays in the first and
    # grows in the second: the limit the step control uses (verlet.RATE_INTERVAL = 1).
    ys = advance(oscillator(stiffness=0.0, damping=1.0), start(c=0.0, p=1.0), dt=k_dt,
                 steps=400)
    final = abs(ys[-1, 0, 3])
    assert (final > 1.0) == grows
    if not grows:
        assert final < 1e-3


def test_a_relaxation_wraps_each_step_and_the_prediction_repeats_it():
    # Given no force and a relaxation hook p -> p exp(-k tau), When 10 steps of dt are
    # taken, Then p = exp(-k t) to round-off (the hook ran for dt/2 before and after each
    # step and nothing else moved p), and each evaluation saw the momentum predicted by
    # repeating the opening relaxation: p_open + (p_open - p_start).
    k, dt = 3.0, 0.1
    seen = []

    def relax(y, duration):
        change = np.zeros_like(y)
        change[:, 3:6] = y[:, 3:6] * np.expm1(-k * duration)
        y[:, 3:] += change[:, 3:]
        return change

    def rhs(t, y):
        seen.append(y[0, 3])
        return oscillator(stiffness=0.0)(t, y) * np.array([1, 1, 1, 1, 1, 1, 0])

    ys = advance(rhs, start(c=0.0, p=1.0), dt=dt, steps=10, relax=relax)
    assert ys[-1, 0, 3] == pytest.approx(np.exp(-k * 1.0), rel=1e-12)
    half = np.exp(-k * dt / 2)
    # seen[0]: the opening evaluation at the start; seen[1]: step 1's prediction.
    assert seen[0] == 1.0
    assert seen[1] == pytest.approx(2 * half - 1.0, rel=1e-12)
