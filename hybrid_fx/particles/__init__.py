"""Particle half of the hybrid method: lattice, neighbours, kernel density, forces."""
