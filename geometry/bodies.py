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

# Half side of a solid cylinder's square core over its radius (O-grid cross-section). At 0.4
# the core cells of a 5 mm Taylor rod at 1 mm cells were 2/3 of the shell's and the rod's axis
# read a spurious tension just past the spall stress (65 of 2420 elements failed at 200 m/s);
# 0.55 balances core and shell cells and none fails (docs/elements.md).
CYLINDER_CORE_RATIO = 0.55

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
        self,
        *,
        sphere_center: int | None = None,
        on_sphere: frozenset[int] = frozenset(),
        grading: dict[tuple[int, int], float] | None = None,
    ):
        self._sphere_center = sphere_center
        self._on_sphere = on_sphere
        # (p, q) -> r: the cells of the curve between points p and q grow by the factor r
        # per cell from p towards q (a geometric progression).
        self._grading = grading or {}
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
            if key in self._grading:
                gmsh.model.geo.mesh.setTransfiniteCurve(tag, nodes, "Progression",
                                                        self._grading[key])
            elif key[::-1] in self._grading:
                gmsh.model.geo.mesh.setTransfiniteCurve(tag, nodes, "Progression",
                                                        1.0 / self._grading[key[::-1]])
            else:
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


def frame(axis: Sequence[float], in_plane_x: Sequence[float] | None = None, *,
          what: str = "axis") -> npt.NDArray[np.float64]:
    """A right-handed orthonormal frame (rows e1, e3 x e1, e3) whose third axis is ``axis``.

    e1 is ``in_plane_x`` orthogonalised against the axis, or without one the coordinate axis
    least aligned with it.

    Raises:
        ValueError: On a zero axis (named ``what`` in the message) or an in_plane_x parallel
            to it.
    """
    e3 = _unit(axis, what)
    e1 = _in_plane_axis(e3, in_plane_x)
    return np.stack([e1, np.cross(e3, e1), e3])


def check_cylinder(radius: float, length: float, cell_size: float, inner_radius: float) -> None:
    """Raise ValueError unless the sizes [cm] make a cylinder (or tube) that can be meshed."""
    if not (radius > 0.0 and length > 0.0 and cell_size > 0.0):
        raise ValueError("radius, length and cell_size must be positive")
    if not 0.0 <= inner_radius < radius:
        raise ValueError(f"inner_radius {inner_radius} must be in [0, radius {radius})")


# Growth factor per cell of the graded lateral cells outside a plate's fine region.
PLATE_GROWTH = 1.1


def graded_cells(length: float, first: float, growth: float = PLATE_GROWTH) -> int:
    """Number of cells, at least one, of a geometric progression that fills a length.

    The cells start at about ``first`` [cm] and grow by ``growth`` per cell over ``length``
    [cm].
    """
    if growth == 1.0:
        return max(1, round(length / first))
    return max(1, math.ceil(math.log(1.0 + length * (growth - 1.0) / first) / math.log(growth)))


def plate(
    *,
    thickness: float,
    size: tuple[float, float],
    center: Vec3,
    normal: Vec3,
    in_plane_x: Vec3 | None,
    cells_through: int,
    lateral_cell_size: float,
    fine_region: tuple[float, float, float, float] | None = None,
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
        fine_region: None for uniform cells; else (u0, u1, v0, v1) [cm] about the centre
            along the two in-plane axes: the rectangle keeps ``lateral_cell_size`` and the
            cells outside it grow by :data:`PLATE_GROWTH` per cell towards the edges (the
            plate is then 3 x 3 blocks).

    Returns:
        The tags of the geo volumes created.

    Raises:
        ValueError: On non-positive dimensions or counts, degenerate directions, or a fine
            region outside the plate.
    """
    if not (thickness > 0.0 and min(size) > 0.0 and lateral_cell_size > 0.0):
        raise ValueError("thickness, size and lateral_cell_size must be positive")
    if cells_through < 1:
        raise ValueError(f"cells_through must be >= 1, got {cells_through}")
    # size[1] runs along normal x in_plane_x, as documented; e1 x (e3 x e1) = e3.
    axes = frame(normal, in_plane_x, what="normal")
    h = lateral_cell_size
    if fine_region is None:
        breaks = [np.array([-size[0] / 2, size[0] / 2]), np.array([-size[1] / 2, size[1] / 2])]
    else:
        breaks = [np.array([-size[0] / 2, fine_region[0], fine_region[1], size[0] / 2]),
                  np.array([-size[1] / 2, fine_region[2], fine_region[3], size[1] / 2])]
        if any(np.any(np.diff(b) <= 0.0) for b in breaks):
            raise ValueError(f"fine_region {fine_region} must lie strictly inside the plate "
                             f"of size {size}")
    origin = np.asarray(center, dtype=float)
    grid: dict[tuple[int, int, int], int] = {}
    for i, u in enumerate(breaks[0]):
        for j, v in enumerate(breaks[1]):
            for k, w in enumerate((-thickness / 2, thickness / 2)):
                grid[i, j, k] = gmsh.model.geo.addPoint(
                    *(origin + np.array([u, v, w]) @ axes))
    nseg = len(breaks[0]) - 1
    grading: dict[tuple[int, int], float] = {}
    cells: list[list[int]] = [[], []]
    for d in range(2):
        for s in range(nseg):
            length = float(breaks[d][s + 1] - breaks[d][s])
            if nseg == 1 or s == 1:
                cells[d].append(max(1, round(length / h)))
                continue
            cells[d].append(graded_cells(length, h))
            inner, outer = (s + 1, s) if s == 0 else (s, s + 1)
            for a in range(len(breaks[1 - d])):
                for k in range(2):
                    idx_in = (inner, a, k) if d == 0 else (a, inner, k)
                    idx_out = (outer, a, k) if d == 0 else (a, outer, k)
                    grading[grid[idx_in], grid[idx_out]] = PLATE_GROWTH
    builder = _BlockBuilder(grading=grading)
    volumes = []
    for i in range(nseg):
        for j in range(nseg):
            corners = [grid[i + (c & 1), j + ((c >> 1) & 1), (c >> 2) & 1] for c in range(8)]
            volumes.append(builder.block(corners, (cells[0][i], cells[1][j], cells_through)))
    return volumes


def _cross_section(
    center: npt.NDArray[np.float64], e1: npt.NDArray[np.float64], e2: npt.NDArray[np.float64],
    radius: float, inner_radius: float, around: int, radial: int,
) -> list[int]:
    """Transfinite quadrilateral surfaces of a disc (O-grid) or an annulus, for extrusion.

    The disc is a square core of half side ``CYLINDER_CORE_RATIO * R`` plus four shell quads
    whose outer edges are quarter arcs; the annulus is four quarter-annulus quads.
    ``around`` cells per quarter, ``radial`` cells across the shell or the tube wall.
    """
    c = gmsh.model.geo.addPoint(*center)
    dirs = [np.cos(a) * e1 + np.sin(a) * e2 for a in np.pi / 4 + np.pi / 2 * np.arange(4)]
    outer = [gmsh.model.geo.addPoint(*(center + radius * v)) for v in dirs]
    if inner_radius > 0:
        inner = [gmsh.model.geo.addPoint(*(center + inner_radius * v)) for v in dirs]
    else:
        core = CYLINDER_CORE_RATIO * radius * math.sqrt(2.0)  # the core's corner radius
        inner = [gmsh.model.geo.addPoint(*(center + core * v)) for v in dirs]
    lines: dict[tuple[int, int], int] = {}

    def curve(p: int, q: int, nodes: int, arc: bool) -> int:
        key = (min(p, q), max(p, q))
        if key not in lines:
            tag = (gmsh.model.geo.addCircleArc(key[0], c, key[1]) if arc else
                   gmsh.model.geo.addLine(*key))
            gmsh.model.geo.mesh.setTransfiniteCurve(tag, nodes)
            lines[key] = tag
        return lines[key] if p == key[0] else -lines[key]

    def quad(corners: list[int], arcs: tuple[bool, bool, bool, bool], nodes: tuple[int, int]
             ) -> int:
        loop = gmsh.model.geo.addCurveLoop(
            [curve(corners[k], corners[(k + 1) % 4], nodes[k % 2], arcs[k]) for k in range(4)])
        tag = gmsh.model.geo.addPlaneSurface([loop])
        gmsh.model.geo.mesh.setTransfiniteSurface(tag, cornerTags=corners)
        gmsh.model.geo.mesh.setRecombine(2, tag)
        return tag

    surfaces = []
    if inner_radius == 0:
        surfaces.append(quad(inner, (False,) * 4, (around + 1, around + 1)))
    for k in range(4):
        n = (k + 1) % 4
        surfaces.append(quad([inner[k], inner[n], outer[n], outer[k]],
                             (inner_radius > 0, False, True, False),
                             (around + 1, radial + 1)))
    return surfaces


def cylinder(
    *, radius: float, length: float, center: Vec3, axis: Vec3, cell_size: float,
    inner_radius: float = 0.0,
) -> list[int]:
    """Add an all-hex solid cylinder (O-grid) or tube (``inner_radius > 0``).

    The cross-section is meshed with transfinite quadrilaterals and extruded along the axis
    with recombined layers, which gives hexahedra only. The faceted outer surface makes the
    volume a little small; :func:`hybrid_fx.geometry.mesh.build_mesh` can rescale it.

    Args:
        radius: Outer radius (cm).
        length: Along the axis (cm).
        center: Centre of the axis segment (cm).
        axis: Axis direction; need not be normalised.
        cell_size: Target cell edge (cm).
        inner_radius: Bore radius (cm), 0 for a solid cylinder.

    Returns:
        The volume tags.

    Raises:
        ValueError: On non-positive sizes or a bore not inside the radius.
    """
    check_cylinder(radius, length, cell_size, inner_radius)
    e1, e2, a = frame(axis)
    # Cells per quarter: a tube's outer arc (pi R / 2) sets them; a solid cylinder's balance
    # its core edge (0.8 R) against its outer arc, about 1.2 R, so neither is far off size.
    arc = 0.5 * math.pi * radius if inner_radius > 0 else 1.2 * radius
    around = max(2, round(arc / cell_size))
    wall = radius - inner_radius if inner_radius > 0 else radius * (1.0 - CYLINDER_CORE_RATIO)
    radial = max(1, round(wall / cell_size))
    base = np.asarray(center, dtype=float) - 0.5 * length * a
    surfaces = _cross_section(base, e1, e2, radius, inner_radius, around, radial)
    shift = length * a
    out = gmsh.model.geo.extrude([(2, s) for s in surfaces], *shift,
                                 numElements=[max(1, round(length / cell_size))],
                                 recombine=True)
    return [tag for dim, tag in out if dim == 3]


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
