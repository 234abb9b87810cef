"""Eq 4 corrected to be exact under affine deformation, on hand-made BCC arrays (no mesh)."""

import numpy as np
import pytest

from hybrid_fx.particles import deformation, kernels
from hybrid_fx.particles.stencil_density import StencilDensity
from tests.unit.particles.test_deformation import _pairs, assert_forces_are_the_gradient, bonds
from tests.unit.particles.test_kernels import BETA, RHO0, bcc_block


def stencil(b, form="affine_corrected"):
    pairs = _pairs(b)[0]
    x = np.ascontiguousarray(b["x"])
    return pairs, StencilDensity.at_rest(form, *pairs, x, size_local=len(x), nhat=b["nhat"])


def density(b, x, pairs, sd):
    """(terms, eq 4 density) at positions x."""
    x = np.ascontiguousarray(x)
    rho_k, contact = b["rho0"].copy(), np.zeros(len(x))
    kernels.kernel_density(*pairs, x, b["rho0"], b["h"], b["nhat"], BETA, rho_k, contact)
    return (sd.evaluate(bonds(pairs, len(x)), x, b["x"], rho_k, nhat=b["nhat"],
                        rho0_local=b["rho0"]), rho_k)


AFFINE = {
    "uniaxial 0.9": np.diag([1.0, 1.0, 0.9]),
    "uniaxial 0.5": np.diag([1.0, 1.0, 0.5]),
    "uniform 0.8": 0.8 * np.eye(3),
    "triaxial": np.diag([0.95, 0.85, 0.7]),
    "simple shear": np.array([[1.0, 0.0, 0.25], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    "rotated compression": (np.array([[np.cos(0.5), -np.sin(0.5), 0.0],
                                      [np.sin(0.5), np.cos(0.5), 0.0], [0.0, 0.0, 1.0]])
                            @ np.diag([0.9, 1.0, 0.75])),
    "uniaxial stretch 1.08": np.diag([1.0, 1.0, 1.08]),
}


@pytest.mark.parametrize("name", list(AFFINE))
def test_the_density_is_rho0_over_det_f_under_every_affine_deformation(name):
    # Given any affine map F (compression, shear, rotation), Then every particle with a usable
    # stencil reads max(rho0 / det F, rho0) to round-off, where eq 4 alone reads otherwise.
    f = AFFINE[name]
    b = bcc_block(3)
    pairs, sd = stencil(b)
    terms, rho_k = density(b, b["x"] @ f.T, pairs, sd)
    use = sd.usable
    assert use.any() and np.array_equal(terms.active, use)
    exact = RHO0 * max(1.0 / np.linalg.det(f), 1.0)
    np.testing.assert_allclose(terms.rho_ref[use], exact, rtol=1e-12)
    if name not in ("uniaxial stretch 1.08", "uniform 0.8"):  # (eq 4 is exact for those)
        assert np.abs(rho_k[use] / exact - 1).max() > 1e-3  # eq 4's error, corrected
    # Faces, edges and corners keep eq 4 alone.
    np.testing.assert_array_equal(terms.rho_ref[~use], rho_k[~use])


def _shifted(b, x, shift):
    """x with the centre sublattice moved by ``shift`` (3,) against the corners."""
    out = x.copy()
    out[b["kind"] == 1] += shift
    return out


def _translation_density(sd, delta):
    """kappa rho0 eta_t of a stencil of 8 bonds of |D|^2 = 3 a^2 / 4 shifted by delta."""
    return sd.sublattice_stiffness * RHO0 * delta**2 / (0.75 * 0.1**2)


def test_a_sublattice_shift_raises_the_density_by_eq_4_and_the_translation_term():
    # Given a block under uniaxial compression, When the centre sublattice is shifted against
    # the corners (a non-affine mode that changes no interior F), Then the affine-corrected
    # density changes as eq 4 does plus kappa rho0 eta_t, eta_t = n |t|^2 / tr A the
    # stencil's translation, where the max form does not change at all (its zero-energy
    # mode).
    b = bcc_block(3)
    x = b["x"] * np.array([1.0, 1.0, 0.8])
    shifted = _shifted(b, x, np.array([0.0, 0.0, 0.004]))
    pairs, sd = stencil(b)
    (t0, k0), (t1, k1) = density(b, x, pairs, sd), density(b, shifted, pairs, sd)
    use = sd.usable
    change = t1.rho_ref - t0.rho_ref
    # a 0.004 cm shift of 0.1 cm cells: eq 4 +9.2e-4 rho0, the translation 8.5e-3 rho0
    np.testing.assert_allclose(change[use], (k1 - k0)[use] + _translation_density(sd, 0.004),
                               rtol=1e-9)
    assert np.all((k1 - k0)[use] > 5e-4 * RHO0)
    np.testing.assert_allclose(t1.nonaffinity[use], 0.0, atol=1e-15)  # no fade: F sees it all
    _, sd_max = stencil(b, "deformation_gradient")
    m0, m1 = density(b, x, pairs, sd_max)[0], density(b, shifted, pairs, sd_max)[0]
    np.testing.assert_allclose(m1.rho_ref[m0.active], m0.rho_ref[m0.active], rtol=1e-12)


@pytest.mark.parametrize("stretch", [0.6, 0.5, 0.35])
def test_a_strongly_compressed_lattice_resists_the_sublattice_shift(stretch):
    # Given a block compressed along z to 0.6-0.35 of its height (the shocked lattice of a
    # 10-70 km/s impact), When the centre sublattice is shifted along z by 0.02 to 0.2 of a
    # cell, Then eq 4 alone reads less (its bonds lie nearly across the shift: the lattice
    # would buckle into it) and the corrected density reads more, rising with the shift, and
    # is not faded (a shift is not a broken stencil).
    b = bcc_block(3)
    pairs, sd = stencil(b)
    use = sd.usable
    x = b["x"] * np.array([1.0, 1.0, stretch])
    t0, k0 = density(b, x, pairs, sd)
    last = 0.0
    for frac in (0.02, 0.06, 0.1, 0.2):
        t1, k1 = density(b, _shifted(b, x, np.array([0.0, 0.0, frac * 0.1])), pairs, sd)
        assert np.all(k1[use] < k0[use])
        rise = t1.rho_ref[use] - t0.rho_ref[use]
        assert np.all(rise > last)
        last = rise.min()
        assert np.array_equal(t1.active, t0.active)


def _irregular_block(cells, seed, jitter):
    """A BCC block whose reference positions are jittered (sum_j D_ij != 0 inside)."""
    rng = np.random.default_rng(seed)
    b = bcc_block(cells)
    b["x"] = b["x"] + rng.normal(0, jitter, b["x"].shape)
    for c in np.flatnonzero(b["kind"] == 1):
        b["ref_rest"][c] = np.linalg.norm(b["x"][b["ref_keys"][c]] - b["x"][c], axis=1)
    return b, rng


def _energy_and_forces(b, x, coef, pairs, sd):
    """U = sum_i c_i rho_ref,i and -dU/dx from the pair and bond kernels."""
    n = len(x)
    x = np.ascontiguousarray(x)
    terms, _ = density(b, x, pairs, sd)
    a_ref, q, g, spring, shift = terms.factors(coef)
    force = np.zeros((n, 3))
    deformation.bond_forces(bonds(pairs, n), x, b["x"], np.ascontiguousarray(g), q, spring,
                            shift, force)
    zeros = [np.zeros(n) for _ in range(4)]
    kernels.pair_forces(*pairs, x, np.zeros((n, 3)), b["rho0"], b["h"], b["nhat"], 0.0, coef,
                        a_ref, np.ones(n), np.ones(n), np.ones(n), np.ones(n), 0.0, 0.0, 0.0,
                        np.ones(n), force, *zeros, np.zeros(len(pairs[0])), np.zeros(n))
    return float(coef @ terms.rho_ref), force, terms


def _assert_exact_forces(b, x, coef, pairs, sd, particles):
    """The kernels' forces on ``particles`` are -dU/dx by central differences, to 1e-6."""
    force = _energy_and_forces(b, x, coef, pairs, sd)[1]
    assert_forces_are_the_gradient(lambda y: _energy_and_forces(b, y, coef, pairs, sd)[0], x,
                                   force, particles)


def test_forces_are_the_gradient_of_the_corrected_density_with_stretched_bonds():
    # Given a block compressed 30% along z and jittered, one corner pulled so that its bonds
    # are in the fade range, When U = sum c_i rho_i is differenced, Then the forces match to
    # 1e-6 (eq 4's bonds, the correction's F terms and the fade's bond terms together).
    rng = np.random.default_rng(5)
    b = bcc_block(2)
    pairs, sd = stencil(b)
    x = b["x"] * np.array([1.0, 1.0, 0.7]) + rng.normal(0, 2e-3, b["x"].shape)
    corner = 13
    x[corner] += np.array([0.0, 0.0, 0.03])
    coef = rng.uniform(0.5, 1.5, len(x))
    terms = _energy_and_forces(b, x, coef, pairs, sd)[2]
    w = np.ones(len(x))
    deformation.bond_sums(bonds(pairs, len(x)), np.ascontiguousarray(x), b["x"],
                          np.zeros((len(x), 3, 3)), np.zeros(len(x), np.int64), w)
    faded = (w > 0) & (w < 1) & terms.active
    assert faded.any(), "no particle in the fade range"
    _assert_exact_forces(b, x, coef, pairs, sd, [corner, *np.flatnonzero(faded)[:3],
                                                 *np.flatnonzero(b["kind"] == 1)[:3]])


def test_forces_are_exact_with_the_translation_on_an_irregular_reference():
    # Given a block whose reference lattice is jittered by 2% of a cell (sum_j D_ij != 0, as
    # in a sphere's distorted cells), compressed 40% along z with its centre sublattice
    # shifted by 5% of a cell and jittered, Then the forces are the gradient of
    # U = sum c_i rho_i (the translation's bond term and its G-form term through F included),
    # and the translation raises the density where the stencils are active.
    b, rng = _irregular_block(3, seed=7, jitter=0.002)
    pairs, sd = stencil(b)
    assert sd.usable.any()
    x = _shifted(b, b["x"] * np.array([1.0, 1.0, 0.6]), np.array([0.001, -0.002, 0.005]))
    x = x + rng.normal(0, 3e-4, x.shape)
    terms = density(b, x, pairs, sd)[0]
    assert terms.count > 0 and np.abs(terms.shift[terms.active]).min() > 0
    off = StencilDensity(sd.form, sd.a_inv, sd.usable, sd.trace_a, sublattice_stiffness=0.0)
    plain = density(b, x, pairs, off)[0]
    assert np.all(terms.rho_ref[terms.active] > plain.rho_ref[terms.active])
    _assert_exact_forces(b, x, rng.uniform(0.5, 1.5, len(x)), pairs, sd,
                         [*np.flatnonzero(terms.active)[:4],
                          *np.flatnonzero(b["kind"] == 0)[20:22]])


def test_the_forces_are_equal_and_opposite_and_torque_free():
    rng = np.random.default_rng(3)
    b = bcc_block(2)
    pairs, sd = stencil(b)
    x = b["x"] @ np.diag([0.9, 0.95, 0.7]) + rng.normal(0, 1e-3, b["x"].shape)
    x[13] += np.array([0.0, 0.0, 0.03])
    _, force, terms = _energy_and_forces(b, x, rng.uniform(1e-5, 1e-4, len(x)), pairs, sd)
    assert terms.count > 0
    scale = np.abs(force).sum()
    np.testing.assert_allclose(force.sum(axis=0), 0.0, atol=1e-14 * scale)
    np.testing.assert_allclose(np.cross(x, force).sum(axis=0), 0.0, atol=1e-13 * scale)


def test_a_stencil_whose_f_reads_more_than_its_bonds_reads_rho0_and_forces_stay_exact():
    # Given a block at rest jittered by 5% of a cell (non-affine noise: for some particles
    # the least-squares F reads a shear whose eq 4 excess K(F) exceeds what eq 4 reads on the
    # actual bonds, as in flowing debris), Then those particles read rho0 exactly (the
    # particle terms carry no tension), none reads below rho0, and the forces are still the
    # gradient of U = sum c_i rho_i.
    rng = np.random.default_rng(1)
    b = bcc_block(3)
    pairs, sd = stencil(b)
    x = b["x"] + rng.normal(0, 0.005, b["x"].shape)
    terms, rho_k = density(b, x, pairs, sd)
    floored = terms.eq4_off
    assert floored.any() and (terms.active & ~floored).any()
    np.testing.assert_allclose(terms.rho_ref[floored], RHO0, rtol=1e-14)
    assert np.all(terms.rho_ref >= RHO0 * (1 - 1e-14))
    assert np.all(rho_k[floored] > RHO0)  # eq 4 alone reads these compressed
    _assert_exact_forces(b, x, rng.uniform(0.5, 1.5, len(x)), pairs, sd,
                         [*np.flatnonzero(floored)[:3],
                          *np.flatnonzero(terms.active & ~floored)[:3]])


def test_the_correction_fades_with_the_stencils_non_affinity_and_forces_stay_exact():
    # Given a compressed block jittered by 8% of a cell, some stencils are in the
    # non-affinity fade (one bond crushed to 0.42 r0 reads eta = 0.026, an affine stencil 0),
    # Then a stencil past the fade reads eq 4 alone, and the forces are the gradient of
    # U = sum c_i rho_i through the fade (the misfit's terms included).
    rng = np.random.default_rng(2)
    b = bcc_block(3)
    pairs, sd = stencil(b)
    start, end = sd.nonaffine_fade
    x = b["x"] * np.array([1.0, 1.0, 0.8]) + rng.normal(0, 0.008, b["x"].shape)
    terms, rho_k = density(b, x, pairs, sd)
    eta = terms.nonaffinity
    fading = sd.usable & (eta > start) & (eta < end)
    gone = sd.usable & (eta >= end)
    assert fading.any() and gone.any()
    np.testing.assert_array_equal(terms.rho_ref[gone], rho_k[gone])
    _assert_exact_forces(b, x, rng.uniform(0.5, 1.5, len(x)), pairs, sd,
                         [*np.flatnonzero(fading)[:4], *np.flatnonzero(gone)[:2]])


def test_bond_passes_do_not_depend_on_the_thread_count():
    # Given a compressed, jittered block with bonds in the fade range, When the bond sums
    # and the correction's kernel sums (particle by particle) run on one thread and on
    # numba's threads, Then they agree exactly; and the bond forces split over three
    # per-thread sums agree with one sum to round-off.
    import numba

    from tests.conftest import one_and_three_threads

    rng = np.random.default_rng(11)
    b = bcc_block(3)
    pairs, sd = stencil(b)
    x = np.ascontiguousarray(b["x"] * np.array([0.9, 1.0, 0.75])
                             + rng.normal(0, 2e-3, b["x"].shape))
    x[13] += np.array([0.0, 0.0, 0.03])
    n = len(x)
    coef = rng.uniform(0.5, 1.5, n)
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one numba thread: nothing to compare the one-thread sums with")
    threads = numba.get_num_threads()
    try:
        runs = []
        for nt in (1, numba.config.NUMBA_NUM_THREADS):
            numba.set_num_threads(nt)
            terms = density(b, x, pairs, sd)[0]
            runs.append((terms.rho_ref, terms.gradient, terms.weight, terms.nonaffinity))
    finally:
        numba.set_num_threads(threads)
    for p, q in zip(runs[0], runs[-1], strict=True):
        np.testing.assert_array_equal(q, p)
    _, q, g, spring, shift = terms.factors(coef)
    assert np.abs(g).sum() > 0 and np.abs(spring).sum() > 0 and np.abs(shift).sum() > 0
    one, three = one_and_three_threads(
        deformation._bond_force_rows, deformation._bond_force_threads, n,
        (*bonds(pairs, n), x, b["x"], np.ascontiguousarray(g), q, spring, shift,
         np.zeros(n, dtype=np.int64), 0),
        lambda: (np.zeros((n, 3)),))
    assert np.abs(one[0]).sum() > 0
    np.testing.assert_allclose(three[0], one[0], rtol=1e-12, atol=1e-14 * np.abs(one[0]).max())


def test_the_correction_fades_beyond_any_shock_compression_and_forces_stay_exact():
    # Given a block crushed along z to 0.26-0.30 of its height (rho0 / det F from 3.3 to
    # 3.8 rho0, inside the compression fade) and jittered, Then the forces are the gradient
    # of U = sum c_i rho_i on stencils inside the fade (its det F term included).
    rng = np.random.default_rng(3)
    b = bcc_block(3)
    pairs, sd = stencil(b)
    start, end = sd.crush_fade
    x = b["x"] * np.array([1.0, 1.0, 0.28]) + rng.normal(0, 5e-4, b["x"].shape)
    x[:, 2] *= 1.0 + 0.07 * np.sin(7.0 * b["x"][:, 0])  # a spread of det F across the block
    terms, rho_k = density(b, x, pairs, sd)
    f = np.zeros((len(x), 3, 3))
    count, w = np.zeros(len(x), np.int64), np.ones(len(x))
    deformation.bond_sums(bonds(pairs, len(x)), np.ascontiguousarray(x), b["x"], f, count, w)
    crush = np.zeros(len(x))
    for i in np.flatnonzero(terms.active):
        crush[i] = 1.0 / np.linalg.det(f[i] @ sd.a_inv[i])
    fading = terms.active & (crush > start) & (crush < end)
    assert fading.sum() >= 3
    _assert_exact_forces(b, x, rng.uniform(0.5, 1.5, len(x)), pairs, sd,
                         list(np.flatnonzero(fading)[:4]))


def test_a_flattened_stencil_reads_eq_4_alone():
    # Given a block stretched 1.286x in x and y and collapsed to 0.05 in z (det F = 0.083,
    # so rho0 / det F = 12 rho0, with every bond F D 5% longer than at rest: eq 4 reads
    # rho0, and the bonds are inside the stretch fade, w > 0), Then the correction is off
    # and the density is eq 4's (without the compression fade it reads far more here, and
    # such a stencil at a plate's edge blew a 10 km/s run up).
    b = bcc_block(3)
    pairs, sd = stencil(b)
    x = b["x"] * np.array([1.286, 1.286, 0.05])
    terms, rho_k = density(b, x, pairs, sd)
    w = np.ones(len(x))
    deformation.bond_sums(bonds(pairs, len(x)), np.ascontiguousarray(x), b["x"],
                          np.zeros((len(x), 3, 3)), np.zeros(len(x), np.int64), w)
    inner = sd.usable
    assert inner.any() and np.all(w[inner] > 0.0)
    np.testing.assert_array_equal(terms.rho_ref[inner], rho_k[inner])
    np.testing.assert_allclose(rho_k[inner], RHO0)
