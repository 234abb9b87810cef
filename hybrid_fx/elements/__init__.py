"""Element half of the hybrid method: hexahedron shear, pyramid tension, plasticity, damage."""
