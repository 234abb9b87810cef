"""The model layer: the scene's particle and element terms as one right-hand side.

:class:`ParticleModel` assembles the rates of Hamilton's equations (eq 31) from its parts,
each in its own module:

* :mod:`.density`: the reference density of an evaluation (eqs 4 and 5, the stencil's
  term);
* :mod:`.material_state`: each material's EOS and the entropy variable X;
* :mod:`.step_records`: the per-particle and global step bounds of the evaluations;
* :mod:`.evaluation`: the records an evaluation reads and leaves (inputs, fields);
* :mod:`.particle_model`: the forces (pairs, bonds, elements), the once-per-step element
  update and the energy accounting.
"""

from hybrid_fx.diagnostics import NumericalBlowUp
from hybrid_fx.model.density import KERNEL_BETA, ParticleDensity
from hybrid_fx.model.evaluation import Dissipation, EvaluationInputs, Fields
from hybrid_fx.model.material_state import X_MIN, MaterialState
from hybrid_fx.model.particle_model import BLOCK, InitialContact, ParticleModel
from hybrid_fx.model.step_records import BoundInputs, ParticleStepBounds

__all__ = ["BLOCK", "KERNEL_BETA", "X_MIN", "BoundInputs", "Dissipation", "EvaluationInputs",
           "Fields", "InitialContact", "MaterialState", "NumericalBlowUp", "ParticleDensity",
           "ParticleModel", "ParticleStepBounds"]
