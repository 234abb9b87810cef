"""Curved bodies cut from a cubic lattice: every cell has the requested size.

The block-structured sphere and cylinders of :mod:`hybrid_fx.geometry.bodies` follow the
curved surface, but their cells are not all of one size: the sphere's span 0.23 to 0.8 of the
requested size (its smallest cells set the step before contact, docs/stability.md), a thick
tube's inner cells are R_in / R of its outer ones. A lattice body keeps the cells of a cubic
lattice whose centres lie inside the shape, so every cell is a cube of the requested size
(along a cylinder's axis the cells are stretched by at most 1/(2n) to fit its length
exactly), at the price of a stepped surface one cell deep. The body's mesh is rescaled to
the analytic volume afterwards (:func:`hybrid_fx.geometry.mesh.build_mesh`), so its mass is
exact.

The lattice is aligned with a cylinder's axis (flat, exact end faces). A sphere's lattice
has a body diagonal along the sphere's velocity, so that it meets a target with a small
terrace of (111) steps first (3 to 21 particles within a quarter cell of the front for radii
of 3 to 20 cells), as a round body does, rather than with the flat (100) facet about a
lattice axis (25 to 77 particles, about 2 sqrt(R a) wide).

Each body is added to the current gmsh model as a discrete volume with its hexahedra (after
the geo bodies are meshed: see :class:`LatticeBody`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import gmsh
import numpy as np
import numpy.typing as npt

from hybrid_fx.geometry.bodies import check_cylinder, frame

#: Fewest cells across a lattice body's diameter, and across a tube's wall: a body thinner
#: than that gets smaller cells (a 0.5 mm sphere at 0.5 mm cells would have none).
MIN_CELLS_ACROSS = 4
MIN_CELLS_ACROSS_WALL = 2

# gmsh node k of an 8-node hexahedron is DOLFINx corner _DOLFINX_OF_GMSH[k].
_DOLFINX_OF_GMSH = (0, 1, 3, 2, 4, 5, 7, 6)
_GMSH_HEX8 = 5
_CORNERS = np.array([[(k >> d) & 1 for d in range(3)] for k in range(8)])


def lattice_cells(inside: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.bool_]],
                  half_extent: npt.NDArray[np.float64], spacing: npt.NDArray[np.float64]
                  ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """The cells of a lattice whose centres lie inside a shape, in the shape's frame.

    Args:
        inside: Whether points (n, 3) [cm] of the body frame lie inside the shape.
        half_extent: Half the shape's bounding box along the frame axes [cm], (3,).
        spacing: Cell edge along each frame axis [cm], (3,).

    Returns:
        (vertices (m, 3) [cm], cells (n, 8) vertex indices in DOLFINx order). The lattice
        has a vertex at the origin (the body's centre) and is symmetric about it.

    Raises:
        ValueError: If no cell centre lies inside (the shape is thinner than a cell).
    """
    counts = np.ceil(half_extent / spacing).astype(np.int64) + 1
    axes = [np.arange(-c, c) for c in counts]  # cell k spans [k, k + 1] * spacing
    idx = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    keep = inside((idx + 0.5) * spacing)
    if not keep.any():
        raise ValueError(f"no cell of size {spacing.tolist()} cm fits inside the body")
    lower = idx[keep]
    corners = lower[:, None, :] + _CORNERS[None, :, :]  # (n, 8, 3) integer lattice points
    flat = corners.reshape(-1, 3)
    unique, inverse = np.unique(flat, axis=0, return_inverse=True)
    return unique * spacing, inverse.reshape(-1, 8)


@dataclass(frozen=True)
class LatticeBody:
    """A builder for :func:`hybrid_fx.geometry.mesh.build_mesh`: a lattice-cut body.

    Called after the geo bodies are meshed (``discrete`` tells build_mesh so); adds one
    discrete gmsh volume with the body's hexahedra and returns its tag.

    Attributes:
        inside: Whether points of the body frame (n, 3) [cm] lie inside the shape.
        half_extent: Half the bounding box along the frame axes [cm].
        spacing: Cell edges along the frame axes [cm].
        origin: The body's centre in the world [cm].
        axes: Rows: the frame's unit axes in the world (right-handed).
    """

    inside: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.bool_]]
    half_extent: tuple[float, float, float]
    spacing: tuple[float, float, float]
    origin: tuple[float, float, float]
    axes: tuple[tuple[float, float, float], ...]
    discrete: bool = True

    def __call__(self) -> list[int]:
        """Add the body's nodes and hexahedra to the current gmsh model; its volume tag."""
        vertices, cells = lattice_cells(self.inside, np.asarray(self.half_extent),
                                        np.asarray(self.spacing))
        world = np.asarray(self.origin) + vertices @ np.asarray(self.axes)
        tag = gmsh.model.addDiscreteEntity(3)
        first_node = int(gmsh.model.mesh.getMaxNodeTag()) + 1
        first_element = int(gmsh.model.mesh.getMaxElementTag()) + 1
        node_tags = np.arange(first_node, first_node + len(world))
        gmsh.model.mesh.addNodes(3, tag, node_tags.tolist(), world.ravel().tolist())
        conn = node_tags[cells[:, _DOLFINX_OF_GMSH]]
        gmsh.model.mesh.addElementsByType(
            tag, _GMSH_HEX8, np.arange(first_element, first_element + len(cells)).tolist(),
            conn.ravel().tolist())
        return [tag]


def sphere(*, radius: float, center: tuple[float, float, float],
           direction: tuple[float, float, float], cell_size: float) -> LatticeBody:
    """A lattice sphere of cubes of edge ``cell_size`` [cm], a body diagonal along direction.

    The cells are smaller where the sphere is under :data:`MIN_CELLS_ACROSS` cells across.

    Raises:
        ValueError: On a non-positive radius or cell size.
    """
    if not (radius > 0.0 and cell_size > 0.0):
        raise ValueError("radius and cell_size must be positive")
    cell_size = min(cell_size, 2.0 * radius / MIN_CELLS_ACROSS)
    # Rotate a frame whose z is the direction so that the lattice diagonal (1,1,1)/sqrt 3
    # becomes that z: the lattice axes are then the rows of R^T F.
    along = frame(direction)
    d = np.array([1.0, 1.0, 1.0]) / math.sqrt(3.0)
    e1 = np.array([1.0, -1.0, 0.0]) / math.sqrt(2.0)
    diagonal_frame = np.stack([e1, np.cross(d, e1), d])  # rows: its own axes in lattice terms
    axes = diagonal_frame.T @ along  # lattice axis k in the world
    r2 = radius * radius
    return LatticeBody(inside=lambda p: np.einsum("ij,ij->i", p, p) < r2,
                       half_extent=(radius,) * 3, spacing=(cell_size,) * 3,
                       origin=center, axes=tuple(map(tuple, axes)))


def cylinder(*, radius: float, length: float, center: tuple[float, float, float],
             axis: tuple[float, float, float], cell_size: float,
             inner_radius: float = 0.0) -> LatticeBody:
    """A lattice cylinder or tube: cubes across, cells along the axis fit its length.

    The cells are smaller where the diameter is under :data:`MIN_CELLS_ACROSS` cells or a
    tube's wall under :data:`MIN_CELLS_ACROSS_WALL`.

    Raises:
        ValueError: On non-positive sizes or a bore not inside the radius.
    """
    check_cylinder(radius, length, cell_size, inner_radius)
    cell_size = min(cell_size, 2.0 * radius / MIN_CELLS_ACROSS)
    if inner_radius > 0.0:
        cell_size = min(cell_size, (radius - inner_radius) / MIN_CELLS_ACROSS_WALL)
    # An even number of cells along the axis, so that the vertex at the centre is on a face.
    along = length / (2 * max(1, round(length / (2 * cell_size))))
    half = 0.5 * length

    def inside(p: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        r2 = p[:, 0] ** 2 + p[:, 1] ** 2
        return (r2 < radius**2) & (r2 > inner_radius**2) & (np.abs(p[:, 2]) < half)

    return LatticeBody(inside=inside, half_extent=(radius, radius, half),
                       spacing=(cell_size, cell_size, along), origin=center,
                       axes=tuple(map(tuple, frame(axis))))
