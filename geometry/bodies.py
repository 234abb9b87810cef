"""All-hexahedral bodies added to the current gmsh model with the built-in (geo) kernel.

Every body is a union of transfinite blocks: the twelve edges of a block are transfinite
curves, its six faces transfinite recombined surfaces and the block a transfinite volume.
That combination is what makes gmsh emit 8-node hexahedra only. Points are computed
directly in world coordinates (cm), so no geo transformation is applied afterwards.

The builders only add geo entities; the caller synchronises and meshes (see
:func:`hybrid_fx.geometry.mesh.build_mesh`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import gmsh
import numpy as np
import numpy.typing as npt

Vec3 = tuple[float, float, float]

# Half side of the sphere's inner cube over the radius. With straight radial edges the worst
# corner (a cube corner meeting its radial edge, scaled Jacobian 1/sqrt(3)) and the volume
# deficit do not depend on this ratio; it only balances cell sizes. Measured over 0.2..0.45
# at n = 4..8 cells per block edge, 0.28 minimises the spread of edge lengths over the whole
# sphere (longest/shortest 3.3-3.4) with cell aspect ratios at most 2.7; smaller cubes give
# tiny core cells (cell volumes spread 25-34x at 0.2), larger ones flat shell cells (aspect
# up to 6 at 0.45), and both shrink the stable explicit time step.
SPHERE_CORE_RATIO = 0.28

# gmsh expects the 8 corners of a transfinite volume as the bottom face counter-clockwise,
# then the top face; DOLFINx/basix number them lexicographically (bit 0 = x, bit 1 = y, ...).
_GMSH_FROM_DOLFINX = (0, 1, 3, 2, 4, 5, 7, 6)


def _corner_signs(k: int) -> npt.NDArray[np.float64]:
    """Return the (+-1, +-1, +-1) position of hexahedron corner k in DOLFINx order."""
    return np.array([2.0 * ((k >> bit) & 1) - 1.0 for bit in range(3)])


class _BlockBuilder:
    """Adds transfinite hexahedral blocks that share their curves and faces.

    The geo kernel only produces a conforming mesh across blocks that share the very same
    curve and surface entities, so both are cached by their corner points. Curves between
    two points on the sphere become great-circle arcs and faces with all four corners on
    the sphere become spherical patches; everything else is straight and planar.
    """

    def __init__(
        self, *, sphere_center: int | None = None, on_sphere: frozenset[int] = frozenset()
    ):
        self._sphere_center = sphere_center
        self._on_sphere = on_sphere
        self._curves: dict[tuple[int, int], int] = {}
        self._faces: dict[frozenset[int], int] = {}

    def _spherical(self, points: Sequence[int]) -> bool:
        return self._sphere_center is not None and all(p in self._on_sphere for p in points)

    def _curve(self, p: int, q: int, nodes: int) -> int:
        """Return the signed tag of the curve running from point p to point q."""
        key = (min(p, q), max(p, q))
        tag = self._curves.get(key)
        if tag is None:
            if self._spherical(key):
                assert self._sphere_center is not None
                tag = gmsh.model.geo.addCircleArc(key[0], self._sphere_center, key[1])
            else:
                tag = gmsh.model.geo.addLine(*key)
            gmsh.model.geo.mesh.setTransfiniteCurve(tag, nodes)
            self._curves[key] = tag
        return tag if p == key[0] else -tag

    def _face(self, corners: tuple[int, int, int, int], nodes: tuple[int, int]) -> int:
        """Return the surface on 4 corners listed cyclically; nodes along edges 0-1 and 1-2."""
        key = frozenset(corners)
        tag = self._faces.get(key)
        if tag is None:
            loop = gmsh.model.geo.addCurveLoop(
                [self._curve(corners[i], corners[(i + 1) % 4], nodes[i % 2]) for i in range(4)]
            )
            if self._spherical(corners):
                tag = gmsh.model.geo.addSurfaceFilling([loop], sphereCenterTag=self._sphere_center)
            else:
                tag = gmsh.model.geo.addPlaneSurface([loop])
            gmsh.model.geo.mesh.setTransfiniteSurface(tag, cornerTags=list(corners))
            gmsh.model.geo.mesh.setRecombine(2, tag)
            self._faces[key] = tag
        return tag

    def block(self, corners: Sequence[int], cells: tuple[int, int, int]) -> int:
        """Add one hexahedral block.

        Args:
            corners: 8 point tags in DOLFINx vertex order.
            cells: Number of cells along the local x, y and z edges.

        Returns:
            The volume tag.
        """
        c = corners
        nx, ny, nz = (n + 1 for n in cells)
        faces = [
            self._face((c[0], c[2], c[6], c[4]), (ny, nz)),  # local x = 0
            self._face((c[1], c[3], c[7], c[5]), (ny, nz)),  # local x = 1
            self._face((c[0], c[1], c[5], c[4]), (nx, nz)),  # local y = 0
            self._face((c[2], c[3], c[7], c[6]), (nx, nz)),  # local y = 1
            self._face((c[0], c[1], c[3], c[2]), (nx, ny)),  # local z = 0
            self._face((c[4], c[5], c[7], c[6]), (nx, ny)),  # local z = 1
        ]
        volume = gmsh.model.geo.addVolume([gmsh.model.geo.addSurfaceLoop(faces)])
        gmsh.model.geo.mesh.setTransfiniteVolume(
            volume, cornerTags=[c[i] for i in _GMSH_FROM_DOLFINX]
        )
        return volume


def _unit(v: Sequence[float], what: str) -> npt.NDArray[np.float64]:
    a = np.asarray(v, dtype=float)
    norm = float(np.linalg.norm(a))
    if a.shape != (3,) or not norm > 0.0:
        raise ValueError(f"{what} must be a non-zero 3-vector, got {v!r}")
    return a / norm


def _in_plane_axis(
    normal: npt.NDArray[np.float64], in_plane_x: Sequence[float] | None
) -> npt.NDArray[np.float64]:
    """Return a unit vector perpendicular to the unit vector normal.

    A given in_plane_x is orthogonalised against the normal (so a nearly perpendicular
    vector is accepted); without one, the coordinate axis least aligned with the normal is
    used, which is deterministic and never degenerate.
    """
    if in_plane_x is None:
        guess = np.eye(3)[int(np.argmin(np.abs(normal)))]
    else:
        guess = _unit(in_plane_x, "in_plane_x")
    projected = guess - np.dot(guess, normal) * normal
    if np.linalg.norm(projected) < 1e-6:
        raise ValueError(f"in_plane_x {in_plane_x!r} is parallel to the normal")
    return projected / np.linalg.norm(projected)


def plate(
    *,
    thickness: float,
    size: tuple[float, float],
    center: Vec3,
    normal: Vec3,
    in_plane_x: Vec3 | None,
    cells_through: int,
    lateral_cell_size: float,
) -> list[int]:
    """Add a structured all-hex rectangular slab to the current gmsh model.

    Args:
        thickness: Extent along normal (cm).
        size: Lateral extents (cm) along in_plane_x and along normal x in_plane_x.
        center: Centre of the slab (cm).
        normal: Plate normal; need not be normalised.
        in_plane_x: Direction of size[0]; orthogonalised against normal. None picks the
            coordinate axis least aligned with the normal.
        cells_through: Number of cells through the thickness.
        lateral_cell_size: Target lateral cell size (cm); each lateral direction gets
            max(1, round(size / lateral_cell_size)) cells.

    Returns:
        The tag of the single geo volume created.

    Raises:
        ValueError: On non-positive dimensions or counts, or degenerate directions.
    """
    if not (thickness > 0.0 and min(size) > 0.0 and lateral_cell_size > 0.0):
        raise ValueError("thickness, size and lateral_cell_size must be positive")
    if cells_through < 1:
        raise ValueError(f"cells_through must be >= 1, got {cells_through}")
    e3 = _unit(normal, "normal")
    e1 = _in_plane_axis(e3, in_plane_x)
    # size[1] runs along normal x in_plane_x, as documented; e1 x (e3 x e1) = e3.
    axes = np.stack([e1, np.cross(e3, e1), e3])
    half = 0.5 * np.array([size[0], size[1], thickness])
    origin = np.asarray(center, dtype=float)
    points = [
        gmsh.model.geo.addPoint(*(origin + (_corner_signs(k) * half) @ axes)) for k in range(8)
    ]
    cells = (
        max(1, round(size[0] / lateral_cell_size)),
        max(1, round(size[1] / lateral_cell_size)),
        cells_through,
    )
    return [_BlockBuilder().block(points, cells)]


def sphere(*, radius: float, center: Vec3, cells_per_block_edge: int) -> list[int]:
    """Add a block-structured all-hex sphere (an inner cube and six shell blocks).

    The shell blocks run from the cube faces to spherical patches bounded by great-circle
    arcs, so the mesh is conforming and has no degenerate cells at the centre. Its volume
    is below the analytic one because the outer cell faces are bilinear chords of the
    sphere; :func:`hybrid_fx.geometry.mesh.build_mesh` can rescale it.

    Args:
        radius: Sphere radius (cm).
        center: Sphere centre (cm).
        cells_per_block_edge: Cells along every block edge, radial edges included; the
            sphere has 7 * n**3 cells.

    Returns:
        The 7 volume tags (inner cube first).

    Raises:
        ValueError: On a non-positive radius or cell count.
    """
    if not radius > 0.0:
        raise ValueError(f"radius must be positive, got {radius}")
    n = cells_per_block_edge
    if n < 1:
        raise ValueError(f"cells_per_block_edge must be >= 1, got {n}")
    origin = np.asarray(center, dtype=float)
    center_tag = gmsh.model.geo.addPoint(*origin)
    inner = [
        gmsh.model.geo.addPoint(*(origin + SPHERE_CORE_RATIO * radius * _corner_signs(k)))
        for k in range(8)
    ]
    outer = [
        gmsh.model.geo.addPoint(*(origin + radius / math.sqrt(3.0) * _corner_signs(k)))
        for k in range(8)
    ]
    blocks = _BlockBuilder(sphere_center=center_tag, on_sphere=frozenset(outer))
    volumes = [blocks.block(inner, (n, n, n))]
    for axis in range(3):
        for side in (0, 1):
            # Local axes (u, v, outward). Their handedness does not matter: gmsh orients
            # every transfinite hexahedron positively whatever the corner list's handedness.
            u, v = (axis + 1) % 3, (axis + 2) % 3
            corners = []
            for k in range(8):
                i, j, radial = k & 1, (k >> 1) & 1, (k >> 2) & 1
                index = (i << u) | (j << v) | (side << axis)
                corners.append((outer if radial else inner)[index])
            volumes.append(blocks.block(corners, (n, n, n)))
    return volumes
