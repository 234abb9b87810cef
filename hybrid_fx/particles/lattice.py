"""Body-centred-cubic particles generalised to any hex mesh (DESIGN.md section 4).

One *corner particle* per mesh vertex and one *centre particle* per cell. Each cell gives
1/16 of its mass to each of its 8 corners and 1/2 to its centre (the exact BCC split).
Reference nearest neighbours: a centre's 8 corners; a corner's cell centres. Each reference
pair keeps its own rest distance r0, so rho = rho0 exactly at rest on any hex mesh.

Particle radius h_p: half the mean rest distance of the particle's reference pairs. On a
regular lattice 2 h_p is then the corner-centre distance, so the eq 5 kernel (support 2 h_p)
is silent at rest (the next lattice neighbour is 2/sqrt(3) = 1.155 times further).

Ownership follows DOLFINx: a rank owns the corner particles of its owned vertices and the
centre particles of its owned cells. Each particle has a rank-independent ``key`` (the input
node index, or a cell offset plus the input cell index), used to find reference pairs across
ranks and to order output.

A rank's particles are numbered in Morton (Z-curve) order of their reference positions, so
that neighbours in space are neighbours in memory: a centre sits beside its corners rather
than half the array away (the pair and bond passes read both ends of every pair; on the
bench lattice the mesh's own order, corners then centres, put a pair's ends a median of
n/2 apart).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

if TYPE_CHECKING:
    from dolfinx.common import IndexMap

CORNER, CENTRE = 0, 1


@dataclass
class ParticleSet:
    """Owned particles of one rank (local arrays; all of length ``size_local``).

    Attributes:
        x: Reference positions (n, 3) [cm].
        mass: [g].
        rho0: Reference density [g/cm3].
        h: Particle radius h_p [cm].
        nhat: Number of reference nearest neighbours.
        kind: CORNER or CENTRE.
        key: Rank-independent id (int64).
        ref_keys: (n, 8) keys of a centre's corners (-1 for corner particles).
        ref_rest: (n, 8) rest distances to those corners [cm] (0 for corners).
        material: Index into the scene's material list.
        body: Index of the body in the scene.
        index_map: DOLFINx index map of the particles (the owned particles in their local
            order; ghosts are the ghost vertices' corner particles), for the distributed
            state vectors.
        cell_particles: (num_cells, 9) local particle indices of each owned cell's 8
            corners (DOLFINx vertex order; ghosts numbered after the owned particles, as in
            ``index_map``) and its centre.
        cell_x0: (num_cells, 8, 3) reference corner positions [cm].
        cell_body: (num_cells,) body index of each owned cell.
    """

    x: npt.NDArray[np.float64]
    mass: npt.NDArray[np.float64]
    rho0: npt.NDArray[np.float64]
    h: npt.NDArray[np.float64]
    nhat: npt.NDArray[np.float64]
    kind: npt.NDArray[np.int32]
    key: npt.NDArray[np.int64]
    ref_keys: npt.NDArray[np.int64]
    ref_rest: npt.NDArray[np.float64]
    material: npt.NDArray[np.int32]
    body: npt.NDArray[np.int32]
    index_map: IndexMap
    cell_particles: npt.NDArray[np.int32]
    cell_x0: npt.NDArray[np.float64]
    cell_body: npt.NDArray[np.int32]

    @property
    def size_local(self) -> int:
        """Number of owned particles."""
        return int(self.mass.shape[0])


def _reverse_add(vertex_map, values: np.ndarray) -> np.ndarray:
    """Sum per-vertex contributions (owned + ghost rows) onto owners; collective."""
    import dolfinx.la

    bs = 1 if values.ndim == 1 else values.shape[1]
    vec = dolfinx.la.vector(vertex_map, bs=bs)
    vec.array[:] = values.ravel()
    vec.scatter_reverse(dolfinx.la.InsertMode.add)
    n = vertex_map.size_local
    out = vec.array[: n * bs].copy()
    return out if bs == 1 else out.reshape(n, bs)


#: Bits per axis of the Morton code: three of them fill an unsigned 64-bit integer.
_MORTON_BITS = 21


def _spread_bits(q: npt.NDArray[np.uint64]) -> npt.NDArray[np.uint64]:
    """Bit b of each q (b < 21) moved to bit 3b."""
    q = q & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF),
                        (8, 0x100F00F00F00F00F), (4, 0x10C30C30C30C30C3),
                        (2, 0x1249249249249249)):
        q = (q | (q << np.uint64(shift))) & np.uint64(mask)
    return q


def morton_order(x: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """The permutation that sorts points (n, 3) [cm] along the Z-order curve of their box; local.

    Points are quantised on a 2^21 grid over the longest side of their bounding box; ties
    keep their given order.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    lo = x.min(axis=0)
    span = float((x.max(axis=0) - lo).max())
    scale = (2**_MORTON_BITS - 1) / span if span > 0.0 else 0.0
    q = np.floor((x - lo) * scale).astype(np.uint64)
    code = ((_spread_bits(q[:, 0]) << np.uint64(2)) | (_spread_bits(q[:, 1]) << np.uint64(1))
            | _spread_bits(q[:, 2]))
    return np.argsort(code, kind="stable")


def _particle_index_map(comm: MPI.Comm, vertex_map, vertex_particle: npt.NDArray[np.int64],
                        n_local: int):
    """Index map over the owned particles whose ghosts are the ghost vertices' particles.

    Args:
        comm: The mesh's communicator.
        vertex_map: The mesh's vertex index map.
        vertex_particle: Local particle index of each owned vertex's corner particle.
        n_local: Number of owned particles.
    """
    import dolfinx.cpp.common
    import dolfinx.la

    offsets = np.array(comm.allgather(n_local), dtype=np.int64)
    start = int(np.concatenate([[0], np.cumsum(offsets)])[comm.rank])
    # Each owner tells the ranks that ghost its vertices where their corner particle went.
    vec = dolfinx.la.vector(vertex_map, bs=1, dtype=np.int64)
    vec.array[: vertex_map.size_local] = start + vertex_particle
    vec.scatter_forward()
    ghost_ids = np.array(vec.array[vertex_map.size_local:], dtype=np.int64)
    owners = vertex_map.owners.astype(np.int32)
    return dolfinx.cpp.common.IndexMap(comm, n_local, ghost_ids, owners, 0)


def build_particles(
    comm: MPI.Comm, mesh, cell_body: npt.NDArray[np.int32], *,
    body_material: npt.NDArray[np.int32], material_density: npt.NDArray[np.float64],
) -> ParticleSet:
    """Place corner and centre particles on a hex mesh; collective on comm.

    Args:
        comm: The mesh's communicator.
        mesh: A DOLFINx hexahedral mesh.
        cell_body: Body index of each owned cell.
        body_material: Material index of each body.
        material_density: Reference density of each material [g/cm3].

    Returns:
        This rank's owned particles.
    """
    from hybrid_fx.geometry.mesh import cell_corners, hex_volumes

    tdim = mesh.topology.dim
    mesh.topology.create_connectivity(tdim, 0)
    vmap = mesh.topology.index_map(0)
    cmap = mesh.topology.index_map(tdim)
    nv_own, nv_all, nc = vmap.size_local, vmap.size_local + vmap.num_ghosts, cmap.size_local
    c2v_all = mesh.topology.connectivity(tdim, 0).array.reshape(-1, 8)
    c2v = c2v_all[:nc]

    # Vertex coordinates and keys through the geometry (degree-1: one node per vertex, in
    # the same local order as the cell's vertices). Ghost cells, where the mesh has them,
    # cover every ghost vertex.
    v2node = np.empty(nv_all, dtype=np.int64)
    v2node[c2v_all.ravel()] = mesh.geometry.dofmaps[0][: c2v_all.shape[0]].ravel()
    input_index = np.asarray(mesh.geometry.input_global_indices, dtype=np.int64)
    xv = mesh.geometry.x[v2node]
    vkey = input_index[v2node]
    centre_offset = comm.allreduce(int(input_index.max(initial=-1)) + 1, op=MPI.MAX)
    ckey = centre_offset + np.asarray(mesh.topology.original_cell_index[:nc], dtype=np.int64)

    corners = cell_corners(mesh)  # (nc, 8, 3)
    centre_x = corners.mean(axis=1)
    rest = np.linalg.norm(corners - centre_x[:, None, :], axis=2)  # (nc, 8)
    cell_mat = body_material[cell_body]
    rho0_cell = material_density[cell_mat]
    cell_mass = rho0_cell * hex_volumes(corners)

    # Accumulate corner data from every cell touching a vertex, then sum onto owners.
    acc = np.zeros((nv_all, 3))
    np.add.at(acc[:, 0], c2v.ravel(), np.repeat(cell_mass / 16.0, 8))
    np.add.at(acc[:, 1], c2v.ravel(), 1.0)
    np.add.at(acc[:, 2], c2v.ravel(), rest.ravel())
    acc = _reverse_add(vmap, acc)
    v_cell = np.full(nv_all, -1, dtype=np.int64)
    v_cell[c2v.ravel()] = np.repeat(np.arange(nc), 8)
    v_cell = v_cell[:nv_own]
    if np.any(v_cell < 0):
        raise RuntimeError("an owned vertex belongs to no owned cell")

    n = nv_own + nc
    ref_keys = np.full((n, 8), -1, dtype=np.int64)
    ref_keys[nv_own:] = vkey[c2v]
    ref_rest = np.zeros((n, 8))
    ref_rest[nv_own:] = rest
    vbody = cell_body[v_cell]
    x = np.vstack([xv[:nv_own], centre_x])
    # Local numbering: Morton order of the reference positions (mesh order: vertices, cells).
    order = morton_order(x)
    new_index = np.empty(n, dtype=np.int64)
    new_index[order] = np.arange(n)
    # Vertex v -> particle: owned vertices through the new numbering; ghost vertices follow
    # the owned particles, in the index map's ghost order (the vertex map's ghost order).
    vertex_particle = np.where(c2v < nv_own, new_index[np.minimum(c2v, nv_own - 1)],
                               n + (c2v - nv_own))
    cell_particles = np.column_stack([vertex_particle, new_index[nv_own:]]).astype(np.int32)
    return ParticleSet(
        x=np.ascontiguousarray(x[order]),
        mass=np.concatenate([acc[:, 0], cell_mass / 2.0])[order],
        rho0=np.concatenate([rho0_cell[v_cell], rho0_cell])[order],
        h=np.concatenate([0.5 * acc[:, 2] / acc[:, 1], 0.5 * rest.mean(axis=1)])[order],
        nhat=np.concatenate([acc[:, 1], np.full(nc, 8.0)])[order],
        kind=np.concatenate([np.full(nv_own, CORNER), np.full(nc, CENTRE)]
                            ).astype(np.int32)[order],
        key=np.concatenate([vkey[:nv_own], ckey])[order],
        ref_keys=ref_keys[order],
        ref_rest=ref_rest[order],
        material=np.concatenate([cell_mat[v_cell], cell_mat]).astype(np.int32)[order],
        body=np.concatenate([vbody, cell_body]).astype(np.int32)[order],
        index_map=_particle_index_map(comm, vmap, new_index[:nv_own], n),
        cell_particles=cell_particles,
        cell_x0=corners,
        cell_body=np.asarray(cell_body, dtype=np.int32),
    )
