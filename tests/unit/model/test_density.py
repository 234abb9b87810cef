"""The model's density part: forms wired to the pair lists and halo (serial and mpirun)."""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.model import ParticleDensity
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up
from tests.conftest import plate_scene

UNIAXIAL = np.diag([1.0, 1.0, 0.95])
SHEAR = np.array([[1.0, 0.0, 0.1], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def density_at(form, deformation):
    """A fresh density part of ``form`` on the blocks' neighbourhood, at rest and deformed."""
    sim = set_up(MPI.COMM_WORLD, parse_scene(plate_scene(density=form)))
    nb, ps = sim.model.nbr, sim.model.particles
    part = ParticleDensity(form)
    rest = {}
    for name, x in (("rest", ps.x), ("deformed", ps.x @ deformation.T)):
        x = np.ascontiguousarray(x)
        nb.update(x)
        xl = nb.local(x)
        nb.build_pairs(xl)
        if name == "rest" and part.stencil is None:
            part.at_rest(nb, xl, nhat=ps.nhat)
            nb.invalidate()  # the usable stencils travel with the next halo
            nb.update(x)
            xl = nb.local(x)
            nb.build_pairs(xl)
        part.pairs_built(nb)
        rest[name] = part.evaluate(nb, xl, nhat=ps.nhat)
    return rest, ps


@pytest.mark.parametrize("form", ["kernel", "deformation_gradient", "affine_corrected"])
def test_every_form_reads_rho0_at_rest(form):
    # Given the blocks at rest (no eq 5 contact between them), Then every particle's density
    # is its reference density, on any number of ranks: exactly with eq 4 alone (no bond is
    # compressed), to round-off with a stencil (its F is the identity to round-off).
    got, ps = density_at(form, np.eye(3))
    np.testing.assert_allclose(got["rest"].rho, ps.rho0, rtol=0 if form == "kernel" else 1e-15)
    assert (got["rest"].stencil is None) == (form == "kernel")


@pytest.mark.parametrize("name, deformation, det",
                         [("uniaxial", UNIAXIAL, 0.95), ("shear", SHEAR, 1.0)])
def test_the_affine_correction_is_exact_where_eq_4_is_not(name, deformation, det):
    # Given a uniform uniaxial compression (5%) or an isochoric simple shear of both blocks,
    # When the affine-corrected form evaluates, Then every particle whose stencil term
    # counts (most of them) reads rho0 / det F to round-off, across the rank boundary too;
    # eq 4 alone reads more than 1e-3 off on those particles (measured: 1.7e-3 low in the
    # compression, 5.2e-2 high in the shear, where only the compressed bonds count).
    comm = MPI.COMM_WORLD
    corrected, ps = density_at("affine_corrected", deformation)
    kernel, _ = density_at("kernel", deformation)
    d = corrected["deformed"]
    active = d.stencil.active
    total = comm.allreduce(ps.size_local)
    assert comm.allreduce(int(active.sum())) > 0.5 * total
    exact = ps.rho0[active] / det
    np.testing.assert_allclose(d.rho[active], exact, rtol=1e-12)
    off = np.abs(kernel["deformed"].rho[active] / exact - 1.0)
    assert comm.allreduce(int(np.count_nonzero(off > 1e-3))) > 0.5 * total


def test_a_form_not_known_is_refused():
    with pytest.raises(ValueError, match="density must be one of"):
        ParticleDensity("sph")
    with pytest.raises(ValueError, match="contact_stiffening must be >= 0"):
        ParticleDensity("kernel", contact_stiffening=-1.0)
