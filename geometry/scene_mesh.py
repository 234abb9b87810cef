"""From a validated scene to one distributed DOLFINx mesh with a body index per cell."""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.geometry import lattice
from hybrid_fx.geometry.bodies import cylinder, plate, sphere
from hybrid_fx.geometry.mesh import build_mesh
from hybrid_fx.scene import Scene
from hybrid_fx.shapes import Cylinder, Plate, Sphere, analytic_volume


def sphere_cells_per_block_edge(radius: float, cell_size: float) -> int:
    """Cells per block edge of the block-structured sphere for a target cell size.

    The coarsest cells are the shell blocks' outer faces, a quarter great circle (pi r / 2)
    split into n cells; n is chosen so that they are about ``cell_size``.
    """
    return max(2, round(0.5 * math.pi * radius / cell_size))


def scene_mesh(comm: MPI.Comm, scene: Scene):
    """Mesh every body of the scene; collective on comm.

    Returns:
        (mesh, cell_body): the DOLFINx mesh and each owned cell's body index.
    """
    builders: list[Callable[[], list[int]]] = []
    volumes: list[float | None] = []
    axes: list[tuple[float, float, float] | None] = []
    h = scene.cell_size
    for body in scene.bodies:
        if isinstance(body, Plate):
            cells = max(1, round(body.thickness / h))
            builders.append(partial(plate, thickness=body.thickness, size=body.size,
                                    center=body.center, normal=body.normal,
                                    in_plane_x=body.in_plane_x, cells_through=cells,
                                    lateral_cell_size=h, fine_region=body.fine_region))
            volumes.append(None)
        elif isinstance(body, Cylinder):
            shape = dict(radius=body.radius, length=body.length, center=body.center,
                         axis=body.axis, cell_size=h, inner_radius=body.inner_radius)
            builders.append(lattice.cylinder(**shape) if scene.curved_bodies == "lattice"
                            else partial(cylinder, **shape))
            # Chords or steps of the circular edges: scale to the analytic volume (mass).
            volumes.append(analytic_volume(body))
            axes.append(body.axis)
            continue
        else:
            assert isinstance(body, Sphere)
            if scene.curved_bodies == "lattice":
                builders.append(lattice.sphere(radius=body.radius, center=body.center,
                                               direction=body.velocity.direction,
                                               cell_size=h))
            else:
                builders.append(partial(sphere, radius=body.radius, center=body.center,
                                        cells_per_block_edge=sphere_cells_per_block_edge(
                                            body.radius, h)))
            # The faceted or stepped sphere is a few percent off: scale it to the analytic
            # volume so that its mass is rho0 * 4/3 pi r^3.
            volumes.append(analytic_volume(body))
        axes.append(None)
    mesh, tags = build_mesh(comm, builders, scale_to_volume=volumes, scale_axes=axes)
    nc = mesh.topology.index_map(mesh.topology.dim).size_local
    cell_body: npt.NDArray[np.int32] = np.zeros(nc, dtype=np.int32)
    order = np.argsort(tags.indices)
    idx, val = tags.indices[order], tags.values[order]
    owned = idx < nc
    cell_body[idx[owned]] = val[owned] - 1
    if not np.array_equal(np.sort(idx[owned]), np.arange(nc)):
        raise RuntimeError("some owned cells carry no body tag")
    return mesh, cell_body


__all__ = ["analytic_volume", "scene_mesh", "sphere_cells_per_block_edge"]
