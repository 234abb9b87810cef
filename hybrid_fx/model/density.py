"""The particles' reference density of one evaluation (numerics.density); local.

Computed on the positions the neighbourhood holds (owned and halo), from eq 4 and eq 5 over
the pairs and the stencil's term:

* "kernel": the report's eq 4 (reference bonds) plus eq 5 (contact between bodies and
  debris), :func:`hybrid_fx.particles.kernels.kernel_density`;
* the stencil forms (:data:`hybrid_fx.particles.stencil_density.STENCIL_FORMS`): eq 4
  read through each particle's stencil of reference bonds, found at rest, plus eq 5
  (:mod:`hybrid_fx.particles.stencil_density`).

What the pair and bond force passes need of the stencil goes to the halo with the EOS
results (:meth:`hybrid_fx.particles.stencil_density.StencilTerms.factors`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from hybrid_fx.neighbourhood import Neighbourhood
from hybrid_fx.particles import cell_faces, deformation, kernels
from hybrid_fx.particles.stencil_density import STENCIL_FORMS, StencilDensity, StencilTerms
from hybrid_fx.scene import CONTACT_SURFACES, DENSITY_MODELS

#: 1/(2 alpha^3) of eq 5: equal pair stiffness of the two kernels at first contact for an
#: interior BCC particle (nhat = 8, 2 h = rest distance): 3/(8 r0) = beta / (2 h).
KERNEL_BETA = 3.0 / 8.0


class Density(NamedTuple):
    """One evaluation's density of the owned particles."""

    #: Reference density plus eq 5's contact density [g/cm3] (n,).
    rho: npt.NDArray[np.float64]
    #: The stencil's terms (None for eq 4 alone).
    stencil: StencilTerms | None


class ParticleDensity:
    """The reference density model of a particle set.

    Args:
        form: One of :data:`hybrid_fx.scene.DENSITY_MODELS`.
        contact_stiffening: gamma of the stiffened eq 5 kernel [-] (0: eq 5 as printed;
            :func:`hybrid_fx.particles.kernels.contact_shape`).
        contact_surface: One of :data:`hybrid_fx.scene.CONTACT_SURFACES` ("cell_faces":
            :mod:`hybrid_fx.particles.cell_faces`).
    """

    def __init__(self, form: str, *, contact_stiffening: float = 0.0,
                 contact_surface: str = "cell_faces"):
        if form not in DENSITY_MODELS:
            raise ValueError(f"density must be one of {DENSITY_MODELS}, got {form!r}")
        if not contact_stiffening >= 0.0:
            raise ValueError(f"contact_stiffening must be >= 0, got {contact_stiffening!r}")
        if contact_surface not in CONTACT_SURFACES:
            raise ValueError(f"contact_surface must be one of {CONTACT_SURFACES}, "
                             f"got {contact_surface!r}")
        self.form = form
        #: Where bodies meet (:data:`hybrid_fx.scene.CONTACT_SURFACES`).
        self.contact_surface = contact_surface
        #: gamma of the stiffened eq 5 kernel [-] (0: eq 5 as printed).
        self.contact_stiffening = float(contact_stiffening)
        #: The stencil of the stencil forms, found at rest (None: eq 4, or not yet).
        self.stencil: StencilDensity | None = None
        #: The owned particles' reference bonds in the current pair list (stencil forms).
        self.bonds: deformation.Bonds | None = None
        #: Owned particles whose stencil term counted at the last evaluation.
        self.stencil_count = 0

    def at_rest(self, nb: Neighbourhood, xl: npt.NDArray[np.float64], *,
                nhat: npt.NDArray[np.float64]) -> None:
        """Find the stencils from the pair list at rest (every reference bond present).

        Marks the usable stencils on ``nb`` (they travel to the halo with its static
        columns). Nothing to do for eq 4 alone.
        """
        if self.form in STENCIL_FORMS:
            self.stencil = StencilDensity.at_rest(self.form, nb.pi, nb.pj, nb.r0, xl,
                                                  size_local=nb.size_local, nhat=nhat)
            nb.usable = self.stencil.usable

    def pairs_built(self, nb: Neighbourhood) -> None:
        """Mark a freshly built pair list: corners that meet as one, the reference bonds."""
        if self.contact_surface == "cell_faces":
            nb.r0 = cell_faces.meeting_corners(nb.pi, nb.pj, nb.r0, nb.kind, nb.columns[3],
                                               nb.body)
        if self.stencil is not None:
            nb.r0 = deformation.bonded_pairs(nb.pi, nb.pj, nb.r0, nb.x0, nb.columns[2],
                                             nb.body, nb.usable_local)
            self.bonds = deformation.reference_bonds(nb.pi, nb.pj, nb.r0,
                                                     size_local=nb.size_local)

    def evaluate(self, nb: Neighbourhood, xl: npt.NDArray[np.float64], *,
                 nhat: npt.NDArray[np.float64]) -> Density:
        """The owned particles' density at local (owned + halo) positions ``xl`` [cm].

        Args:
            nb: The neighbourhood whose pairs and columns ``xl`` belongs to.
            xl: Owned and halo positions [cm].
            nhat: Reference bonds expected per owned particle.
        """
        n = nb.size_local
        _, rho0_l, h_l, nhat_l, _ = nb.columns
        rho_ref, rho_contact = rho0_l.copy(), np.zeros(xl.shape[0])
        kernels.kernel_density(nb.pi, nb.pj, nb.r0, xl, rho0_l, h_l, nhat_l, KERNEL_BETA,
                               rho_ref, rho_contact, stiffening=self.contact_stiffening)
        if self.stencil is None:
            return Density(rho_ref[:n] + rho_contact[:n], None)
        assert self.bonds is not None  # (marked with the pairs)
        terms = self.stencil.evaluate(self.bonds, xl, nb.x0, rho_ref[:n], nhat=nhat,
                                      rho0_local=rho0_l)
        self.stencil_count = terms.count
        return Density(terms.rho_ref + rho_contact[:n], terms)
