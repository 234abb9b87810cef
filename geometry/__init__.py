"""gmsh builders for shield plates and projectiles, and the gmsh -> DOLFINx step."""
