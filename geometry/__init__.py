"""gmsh builders for shield plates and projectiles, and the gmsh -> DOLFINx step.

- :mod:`hybrid_fx.geometry.bodies`: ``plate`` and ``sphere`` add one all-hexahedral body
  (transfinite, recombined geo-kernel blocks) to the current gmsh model.
- :mod:`hybrid_fx.geometry.mesh`: ``build_mesh`` meshes a list of such bodies on rank 0 and
  distributes them as one DOLFINx mesh whose cell tag is the body index + 1;
  ``hex_volumes``, ``min_scaled_jacobian`` and ``cell_corners`` measure its hexahedra.

Lengths are in cm. Corner arrays use the DOLFINx/basix hexahedron vertex order.
"""
