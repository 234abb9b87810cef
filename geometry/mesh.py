"""From gmsh bodies to one distributed DOLFINx hexahedral mesh, and hexahedron measures.

Vertex order convention of every array of hexahedron corners here, shape (n_cells, 8, 3):
DOLFINx/basix order, vertex k at reference point (k & 1, (k >> 1) & 1, (k >> 2) & 1). gmsh
numbers the same corners 0, 1, 3, 2, 4, 5, 7, 6 (counter-clockwise faces), so gmsh data is
permuted with :data:`DOLFINX_FROM_GMSH_HEX` before any measure is taken.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import dolfinx_solver  # noqa: F401  # isort: skip - must load MPI before the dolfinx bindings

import dolfinx
import dolfinx.io.gmsh
import gmsh
import numpy as np
import numpy.typing as npt
from mpi4py import MPI

# DOLFINx vertex k of a hexahedron is gmsh node DOLFINX_FROM_GMSH_HEX[k] (the permutation is
# its own inverse: it swaps the last two corners of each quadrilateral face).
DOLFINX_FROM_GMSH_HEX = (0, 1, 3, 2, 4, 5, 7, 6)

_GMSH_HEX8 = 5

# 2-point Gauss-Legendre rule per direction on [0, 1]^3: det J of a trilinear hexahedron has
# degree 2 in each reference coordinate and x det J degree 3, so both integrate exactly.
_GAUSS_1D = 0.5 + np.array([-0.5, 0.5]) / np.sqrt(3.0)
_GAUSS_POINTS = np.array([[a, b, c] for c in _GAUSS_1D for b in _GAUSS_1D for a in _GAUSS_1D])
_GAUSS_WEIGHT = 1.0 / 8.0


def _shape_functions(xi: npt.NDArray[np.float64]) -> tuple[npt.NDArray, npt.NDArray]:
    """Trilinear shape functions (n_points, 8) and their gradients (n_points, 8, 3)."""
    bits = np.array([[(k >> d) & 1 for d in range(3)] for k in range(8)], dtype=float)
    # Per direction, the factor is xi where the vertex bit is 1 and (1 - xi) where it is 0.
    factors = np.where(bits[None], xi[:, None, :], 1.0 - xi[:, None, :])
    dfactors = np.where(bits[None], 1.0, -1.0) * np.ones_like(factors)
    values = factors.prod(axis=2)
    grads = np.empty(factors.shape)
    for d in range(3):
        others = [e for e in range(3) if e != d]
        grads[..., d] = dfactors[..., d] * factors[..., others[0]] * factors[..., others[1]]
    return values, grads


_N_GAUSS, _DN_GAUSS = _shape_functions(_GAUSS_POINTS)
# Shared tables: read-only, so that no caller can alter them for everyone else.
for _table in (_GAUSS_POINTS, _N_GAUSS, _DN_GAUSS):
    _table.setflags(write=False)
del _table


def _checked_corners(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    corners = np.asarray(x, dtype=float)
    if corners.ndim != 3 or corners.shape[1:] != (8, 3):
        raise ValueError(f"expected hexahedron corners of shape (n, 8, 3), got {corners.shape}")
    return corners


def _triple_product(
    a: npt.NDArray[np.float64], b: npt.NDArray[np.float64], c: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """Determinant of the columns a, b, c (last axis); faster than batched np.linalg.det."""
    return np.einsum("...i,...i->...", a, np.cross(b, c))


def _jacobian_determinants(corners: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Jacobian determinants at the Gauss points, shape (n_cells, 8)."""
    # tensordot is a single BLAS product; the equivalent einsum is ~10x slower here.
    jac = np.tensordot(corners, _DN_GAUSS, axes=([1], [1])).transpose(0, 2, 3, 1)
    # jac[c, g, d] is the column dx/dxi_d at Gauss point g.
    return _triple_product(jac[:, :, 0], jac[:, :, 1], jac[:, :, 2])


def hex_volumes(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Exact volumes of trilinear hexahedra.

    Args:
        x: Corner coordinates, shape (n_cells, 8, 3), in DOLFINx vertex order.

    Returns:
        Signed volumes, shape (n_cells,): positive for cells whose reference axes map to a
        right-handed frame, negative for inverted ones.
    """
    return _GAUSS_WEIGHT * _jacobian_determinants(_checked_corners(x)).sum(axis=1)


def _hex_first_moments(corners: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Exact integrals of the position over each hexahedron, shape (n_cells, 3)."""
    position = np.tensordot(corners, _N_GAUSS, axes=([1], [1]))  # (cell, x, gauss)
    return _GAUSS_WEIGHT * (position * _jacobian_determinants(corners)[:, None, :]).sum(axis=2)


def min_scaled_jacobian(x: npt.ArrayLike) -> float:
    """Minimum scaled Jacobian over all cells and their 8 corners.

    At each corner, the three edges leaving it are oriented along the reference axes (so
    they form the Jacobian columns there) and normalised; their determinant is 1 for a
    rectangular corner, falls towards 0 as the corner flattens and is negative when the
    cell is inverted.

    Args:
        x: Corner coordinates, shape (n_cells, 8, 3), in DOLFINx vertex order.

    Returns:
        The minimum, or +inf for no cells (so a parallel MIN reduction can use it as is).
    """
    corners = _checked_corners(x)
    if corners.shape[0] == 0:
        return float("inf")
    worst = np.inf
    for k in range(8):
        edges = []
        for d in range(3):
            # The neighbour differs in bit d; a corner on the far side (bit set) sees it
            # backwards along the reference axis, hence the sign.
            sign = -1.0 if (k >> d) & 1 else 1.0
            edge = sign * (corners[:, k ^ (1 << d)] - corners[:, k])
            edges.append(edge / np.linalg.norm(edge, axis=1, keepdims=True))
        worst = min(worst, float(_triple_product(*edges).min()))
    return worst


def cell_corners(mesh: dolfinx.mesh.Mesh) -> npt.NDArray[np.float64]:
    """Corner coordinates of the cells this rank owns.

    Args:
        mesh: A DOLFINx mesh of degree-1 hexahedra.

    Returns:
        Array of shape (num_owned_cells, 8, 3) in DOLFINx vertex order; for a degree-1
        hexahedron the geometry dofmap lists the nodes in reference vertex order.

    Raises:
        ValueError: If the mesh is not made of degree-1 hexahedra.
    """
    cmap = mesh.geometry.cmaps[0]
    if mesh.topology.cell_type != dolfinx.mesh.CellType.hexahedron or cmap.degree != 1:
        raise ValueError("cell_corners needs a mesh of degree-1 hexahedra")
    num_owned = mesh.topology.index_map(mesh.topology.dim).size_local
    dofs = mesh.geometry.dofmaps[0][:num_owned]
    return np.array(mesh.geometry.x[dofs], dtype=float)


def _gmsh_hex_corners(volumes: Sequence[int]) -> npt.NDArray[np.float64]:
    """Corners (n, 8, 3), DOLFINx order, of the hexahedra of the given gmsh volumes."""
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    position = np.zeros((int(node_tags.max()) + 1, 3))
    position[node_tags] = coords.reshape(-1, 3)
    blocks = [
        gmsh.model.mesh.getElementsByType(_GMSH_HEX8, tag=v)[1].reshape(-1, 8) for v in volumes
    ]
    connectivity = np.concatenate(blocks)[:, DOLFINX_FROM_GMSH_HEX]
    return position[connectivity]


def _closure(volumes: Sequence[int]) -> list[tuple[int, int]]:
    """The volumes and every surface, curve and point bounding them, as gmsh dimTags."""
    entities = [(3, v) for v in volumes]
    layer = list(entities)
    while layer and layer[0][0] > 0:
        layer = sorted(set(gmsh.model.getBoundary(layer, combined=False, oriented=False)))
        entities += layer
    return entities


def _scale_body(volumes: Sequence[int], target: float, axis: Sequence[float] | None) -> None:
    """Scale one body's mesh nodes about its centroid so its hexahedra fill target.

    With an axis, only the distances from the axis through the centroid are scaled (a
    cylinder's faceted rim is then corrected without changing its length).
    """
    corners = _gmsh_hex_corners(volumes)
    volume = float(hex_volumes(corners).sum())
    if not volume > 0.0:
        raise ValueError(f"cannot scale a body of meshed volume {volume} to {target}")
    centroid = _hex_first_moments(corners).sum(axis=0) / volume
    if axis is None:
        m = np.eye(3) * (target / volume) ** (1.0 / 3.0)
    else:
        a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        along = np.outer(a, a)
        m = along + (target / volume) ** 0.5 * (np.eye(3) - along)
    shift = centroid - m @ centroid
    matrix = [*m[0], shift[0], *m[1], shift[1], *m[2], shift[2]]
    # affineTransform only moves the nodes classified on the listed entities, hence the
    # closure: otherwise the body's boundary nodes would stay behind.
    gmsh.model.mesh.affineTransform([float(v) for v in matrix], dimTags=_closure(volumes))


def _mesh_bodies(
    builders: Sequence[Callable[[], list[int]]], targets: Sequence[float | None],
    axes: Sequence[Sequence[float] | None],
) -> None:
    """Rank-0 part of build_mesh: build, tag, mesh, check and rescale the bodies."""
    # Geo bodies first; discrete ones (already meshed, e.g. lattice bodies) are added after
    # the geo mesh exists, so that their node and element tags follow gmsh's own.
    discrete = [bool(getattr(builder, "discrete", False)) for builder in builders]
    bodies: list[list[int]] = [[] if d else list(builder())
                               for builder, d in zip(builders, discrete, strict=True)]
    gmsh.model.geo.synchronize()
    seen: set[int] = set()

    def tag(k: int) -> None:
        volumes = bodies[k]
        if not volumes or seen.intersection(volumes):
            raise ValueError(f"body {k} has no volumes or shares them with another body")
        seen.update(volumes)
        gmsh.model.addPhysicalGroup(3, volumes, tag=k + 1, name=f"body_{k}")

    for k in range(len(builders)):
        if not discrete[k]:
            tag(k)
    gmsh.model.mesh.generate(3)
    for k, builder in enumerate(builders):
        if discrete[k]:
            bodies[k] = list(builder())
            tag(k)
    if any(discrete):
        # DOLFINx reads the nodes as tags 1..n without gaps; gmsh's own meshing may leave
        # some, after which the discrete nodes were numbered.
        gmsh.model.mesh.renumberNodes()
        gmsh.model.mesh.renumberElements()
    stray = {tag for _, tag in gmsh.model.getEntities(3)} - seen
    if stray:
        raise ValueError(f"volumes {sorted(stray)} belong to no body")
    for k, volumes in enumerate(bodies):
        for v in volumes:
            types = [int(t) for t in gmsh.model.mesh.getElementTypes(3, v)]
            if types != [_GMSH_HEX8]:
                names = [gmsh.model.mesh.getElementProperties(t)[0] for t in types]
                raise ValueError(
                    f"body {k} ({builders[k]!r}): volume {v} must be meshed with 8-node "
                    f"hexahedra only, got {names or 'no elements'}"
                )
    for volumes, target, axis in zip(bodies, targets, axes, strict=True):
        if target is not None:
            _scale_body(volumes, target, axis)


def _raise_on_all_ranks(comm: MPI.Comm, error: Exception | None) -> None:
    """Re-raise rank 0's error everywhere, so that no rank is left waiting in a collective."""
    summary = comm.bcast(
        None if error is None else (isinstance(error, ValueError), f"{error}"), root=0
    )
    if summary is None:
        return
    is_value_error, message = summary
    if isinstance(error, ValueError | RuntimeError):
        raise error
    if error is not None:
        # gmsh raises bare Exception; give every rank the same, documented type.
        raise RuntimeError(f"gmsh failed: {message}") from error
    raise (ValueError if is_value_error else RuntimeError)(f"on rank 0: {message}")


def build_mesh(
    comm: MPI.Comm,
    builders: list[Callable[[], list[int]]],
    *,
    scale_to_volume: list[float | None] | None = None,
    scale_axes: list[Sequence[float] | None] | None = None,
) -> tuple[dolfinx.mesh.Mesh, dolfinx.mesh.MeshTags]:
    """Mesh the bodies with gmsh on rank 0 and distribute them as one DOLFINx mesh.

    Collective on comm. Rank 0 owns a gmsh session for the duration of the call, so gmsh
    must not be initialised there already; the other ranks do not touch gmsh.

    Args:
        comm: Communicator the mesh is distributed over.
        builders: Callables that each add one body to the current gmsh model with the geo
            kernel and return its volume tags (e.g. functools.partial of
            :func:`hybrid_fx.geometry.bodies.plate`), or, with a true attribute
            ``discrete``, add an already meshed discrete volume after the geo bodies are
            meshed (:class:`hybrid_fx.geometry.lattice.LatticeBody`). Body k is builders[k].
        scale_to_volume: Per body, None or the volume (cm^3) its hexahedra must sum to;
            the body's nodes are scaled about its centroid to match, e.g. to give a
            faceted sphere its analytic volume and hence its analytic mass.
        scale_axes: Per body, None (scale uniformly) or an axis: scale only across it, so
            that a cylinder keeps its length.

    Returns:
        The mesh and its cell tags, whose value for a cell is its body index + 1.

    Raises:
        ValueError: On every rank, if scale_to_volume does not match builders or a target
            is not positive, or a body has no volumes, shares volumes or is not all-hex.
        RuntimeError: On every rank, if gmsh fails on rank 0 or is already initialised.
    """
    targets = [None] * len(builders) if scale_to_volume is None else list(scale_to_volume)
    if len(targets) != len(builders):
        raise ValueError(f"{len(targets)} scale_to_volume entries for {len(builders)} bodies")
    if any(t is not None and not t > 0.0 for t in targets):
        raise ValueError(f"scale_to_volume entries must be positive or None, got {targets}")
    owns_gmsh = False
    try:
        error: Exception | None = None
        if comm.rank == 0:
            try:
                if gmsh.isInitialized():
                    raise RuntimeError("gmsh is already initialised; build_mesh owns the session")
                # No config files and no SIGINT handler: the result must not depend on the
                # user's gmshrc, and the caller keeps its own signal handling.
                gmsh.initialize(readConfigFiles=False, interruptible=False)
                owns_gmsh = True
                gmsh.option.setNumber("General.Terminal", 0)
                gmsh.model.add("hybrid_fx")
                _mesh_bodies(builders, targets,
                             scale_axes if scale_axes is not None else [None] * len(targets))
            except Exception as exc:  # forwarded to every rank just below
                error = exc
        _raise_on_all_ranks(comm, error)
        mesh_data = dolfinx.io.gmsh.model_to_mesh(gmsh.model, comm, 0, gdim=3)
    finally:
        if owns_gmsh:
            gmsh.finalize()
    assert mesh_data.cell_tags is not None  # one physical volume group per body
    return mesh_data.mesh, mesh_data.cell_tags
