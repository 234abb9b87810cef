"""Body-centred-cubic particles generalised to any hex mesh (DESIGN.md section 4).

One *corner particle* per mesh vertex and one *centre particle* per cell. Each cell gives
1/16 of its mass to each of its 8 corners and 1/2 to its centre (the exact BCC split).
Reference nearest neighbours: a centre's 8 corners; a corner's cell centres. Each reference
pair keeps its own rest distance r0, so rho = rho0 exactly at rest on any hex mesh.

Particle radius h_p: half the mean rest distance of the particle's reference pairs. On a
regular lattice 2 h_p is then the corner-centre distance, so the eq 5 kernel (support 2 h_p)
is silent at rest (the next lattice neighbour is 2/sqrt(3) = 1.155 times further).

Ownership follows DOLFINx: a rank owns the corner particles of its owned vertices and the
centre particles of its owned cells, in that order. Each particle has a rank-independent
``key`` (the input node index, or a cell offset plus the input cell index), used to find
reference pairs across ranks and to order output.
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
        num_vertices_owned: The first this many particles are corner particles.
        index_map: DOLFINx index map of the particles (owned corners, owned centres;
            ghosts are the ghost vertices), for the distributed state vectors.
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
    num_vertices_owned: int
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


def _particle_index_map(comm: MPI.Comm, vertex_map, n_local: int):
    """Index map over (owned vertices, owned cells) whose ghosts are the ghost vertices."""
    import dolfinx.cpp.common

    offsets = np.array(comm.allgather(n_local), dtype=np.int64)
    p_start = np.concatenate([[0], np.cumsum(offsets)])
    v_start = np.array(comm.allgather(vertex_map.local_range[0]), dtype=np.int64)
    owners = vertex_map.owners.astype(np.int32)
    ghosts = vertex_map.ghosts.astype(np.int64)
    ghost_ids = p_start[owners] + (ghosts - v_start[owners])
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
    # Vertex v -> particle: owned vertices keep their index; ghost vertices follow the
    # owned particles, in the index map's ghost order (the vertex map's ghost order).
    vertex_particle = np.where(c2v < nv_own, c2v, n + (c2v - nv_own))
    cell_particles = np.column_stack([vertex_particle, nv_own + np.arange(nc)]).astype(np.int32)
    return ParticleSet(
        x=np.ascontiguousarray(np.vstack([xv[:nv_own], centre_x])),
        mass=np.concatenate([acc[:, 0], cell_mass / 2.0]),
        rho0=np.concatenate([rho0_cell[v_cell], rho0_cell]),
        h=np.concatenate([0.5 * acc[:, 2] / acc[:, 1], 0.5 * rest.mean(axis=1)]),
        nhat=np.concatenate([acc[:, 1], np.full(nc, 8.0)]),
        kind=np.concatenate([np.full(nv_own, CORNER), np.full(nc, CENTRE)]).astype(np.int32),
        key=np.concatenate([vkey[:nv_own], ckey]),
        ref_keys=ref_keys,
        ref_rest=ref_rest,
        material=np.concatenate([cell_mat[v_cell], cell_mat]).astype(np.int32),
        body=np.concatenate([vbody, cell_body]).astype(np.int32),
        num_vertices_owned=nv_own,
        index_map=_particle_index_map(comm, vmap, n),
        cell_particles=cell_particles,
        cell_x0=corners,
        cell_body=np.asarray(cell_body, dtype=np.int32),
    )
