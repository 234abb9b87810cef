"""Output layer: XDMF/HDF5 particle series, PNG pictures, summary.json, the run log.

Everything a run writes goes through here. Data are gathered to rank 0, ordered by the
rank-independent particle key (so one-rank and two-rank files compare row by row), and
written by rank 0 alone: PyPI's h5py has no MPI-IO. The XDMF file is rewritten after every
frame, so what is on disk is always a complete, readable series of the frames written so far.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

log = logging.getLogger("hybrid_fx")


class OutputError(RuntimeError):
    """The output folder cannot be used (exists and is not empty, not writable)."""


def prepare_folder(comm: MPI.Comm, path: Path, *, overwrite: bool) -> Path:
    """Create the output folder on rank 0, refusing to reuse a non-empty one; collective.

    Raises:
        OutputError: On every rank, if ``path`` exists with files and not ``overwrite``.
    """
    error = None
    if comm.rank == 0:
        try:
            if path.exists() and any(path.iterdir()) and not overwrite:
                raise OutputError(f"output folder {path} exists and is not empty "
                                  "(pass --overwrite to replace its files, or --out another)")
            path.mkdir(parents=True, exist_ok=True)
        except (OutputError, OSError) as err:
            error = str(err)
    error = comm.bcast(error, root=0)
    if error is not None:
        raise OutputError(error)
    return path


def gather_sorted(comm: MPI.Comm, key: npt.NDArray[np.int64],
                  columns: dict[str, npt.NDArray]) -> dict[str, npt.NDArray] | None:
    """Gather per-particle arrays to rank 0, ordered by key; collective.

    Returns:
        On rank 0 the gathered arrays (and ``"key"``), elsewhere None.
    """
    keys = comm.gather(key, root=0)
    gathered = {name: comm.gather(np.ascontiguousarray(a), root=0) for name, a in
                columns.items()}
    if comm.rank != 0:
        return None
    assert keys is not None
    allkeys = np.concatenate(keys)
    order = np.argsort(allkeys, kind="stable")
    out = {name: np.concatenate(parts)[order] for name, parts in gathered.items()
           if parts is not None}
    out["key"] = allkeys[order]
    return out


#: DOLFINx hex vertex k -> XDMF/VTK hexahedron node order.
VTK_HEX = np.array([0, 1, 3, 2, 4, 5, 7, 6])


class ParticleSeries:
    """An XDMF temporal collection of particle point clouds, data in one HDF5 file.

    With ``cells=True`` the series holds hexahedra instead: ``write`` then takes ``corners``
    (n, 8, 3) in DOLFINx order in place of ``position``, and the other fields are cell data.

    Args:
        comm: Communicator of the particles.
        folder: Output folder (must exist).
        name: Base name of the ``.xdmf`` and ``.h5`` files.
        cells: Hexahedra (elements) instead of points (particles).
        resume_until: Go on with the series already in the folder (a restart): keep its
            frames up to this time [us] and append after them. None starts a new series.
    """

    def __init__(self, comm: MPI.Comm, folder: Path, name: str = "particles", *,
                 cells: bool = False, resume_until: float | None = None):
        self.comm = comm
        self.cells = cells
        self.xdmf = folder / f"{name}.xdmf"
        self.h5 = folder / f"{name}.h5"
        self._frames: list[tuple[float, int, dict[str, tuple[int, ...]]]] = []
        if comm.rank == 0:
            import h5py

            if resume_until is None or not self.h5.exists():
                with h5py.File(self.h5, "w"):
                    pass
            else:
                self._frames = self._kept_frames(resume_until)
                self._write_xdmf()

    def _kept_frames(self, until: float) -> list[tuple[float, int, dict[str, tuple[int, ...]]]]:
        """The frames on disk up to ``until`` [us]; later ones (after the checkpoint) go."""
        import h5py

        frames = []
        with h5py.File(self.h5, "a") as f:
            for k in range(len(f)):
                g = f[f"step_{k}"]
                if float(g.attrs["time_us"]) > until * (1 + 1e-12):
                    for j in range(k, len(f)):
                        del f[f"step_{j}"]
                    break
                shapes = {name: ds.shape for name, ds in g.items()}
                frames.append((float(g.attrs["time_us"]), int(shapes["vertex"][0]), shapes))
        return frames

    @property
    def last_time(self) -> float:
        """Time of the last frame written [us] (-inf before the first)."""
        times = self.comm.bcast([f[0] for f in self._frames] if self.comm.rank == 0 else None)
        return times[-1] if times else -np.inf

    def write(self, t: float, key: npt.NDArray[np.int64],
              fields: dict[str, npt.NDArray]) -> None:
        """Append one frame; ``fields`` must hold ``position`` (n, 3); collective."""
        data = gather_sorted(self.comm, key, fields)
        if data is None:
            return
        import h5py

        if self.cells:
            corners = data.pop("corners")
            n = corners.shape[0]
            data["position"] = corners[:, VTK_HEX].reshape(-1, 3)
            data["vertex"] = np.arange(8 * n, dtype=np.int64).reshape(n, 8)
        else:
            n = data["position"].shape[0]
            data["vertex"] = np.arange(n, dtype=np.int64).reshape(n, 1)
        k = len(self._frames)
        with h5py.File(self.h5, "a") as f:
            g = f.create_group(f"step_{k}")
            g.attrs["time_us"] = t
            for name, arr in data.items():
                g.create_dataset(name, data=arr)
        shapes = {name: arr.shape for name, arr in data.items()}
        self._frames.append((t, n, shapes))
        self._write_xdmf()

    def _write_xdmf(self) -> None:
        h5 = self.h5.name
        topo, per, centre = (("Hexahedron", 8, "Cell") if self.cells else
                             ("Polyvertex", 1, "Node"))
        lines = ['<?xml version="1.0" ?>', '<Xdmf Version="3.0">', "  <Domain>",
                 f'    <Grid Name="{self.xdmf.stem}" GridType="Collection" '
                 'CollectionType="Temporal">']
        for k, (t, n, shapes) in enumerate(self._frames):
            lines += [
                f'      <Grid Name="step_{k}" GridType="Uniform">',
                f'        <Time Value="{t:.17g}"/>',
                f'        <Topology TopologyType="{topo}" NumberOfElements="{n}" '
                f'NodesPerElement="{per}">',
                f'          <DataItem Dimensions="{n} {per}" NumberType="Int" Precision="8" '
                f'Format="HDF">{h5}:/step_{k}/vertex</DataItem>',
                "        </Topology>",
                '        <Geometry GeometryType="XYZ">',
                f'          <DataItem Dimensions="{n * per} 3" NumberType="Float" '
                f'Precision="8" Format="HDF">{h5}:/step_{k}/position</DataItem>',
                "        </Geometry>",
            ]
            for name, shape in shapes.items():
                if name in ("position", "vertex"):
                    continue
                kind = "Vector" if len(shape) == 2 else "Scalar"
                dims = " ".join(str(d) for d in shape)
                ntype = "Int" if name in ("key", "material", "body") else "Float"
                lines += [
                    f'        <Attribute Name="{name}" AttributeType="{kind}" '
                    f'Center="{centre}">',
                    f'          <DataItem Dimensions="{dims}" NumberType="{ntype}" '
                    f'Precision="8" Format="HDF">{h5}:/step_{k}/{name}</DataItem>',
                    "        </Attribute>",
                ]
            lines.append("      </Grid>")
        lines += ["    </Grid>", "  </Domain>", "</Xdmf>", ""]
        tmp = self.xdmf.with_suffix(".xdmf.tmp")
        tmp.write_text("\n".join(lines))
        os.replace(tmp, self.xdmf)  # readers never see a half-written file


def write_summary(comm: MPI.Comm, path: Path, summary: dict[str, Any]) -> None:
    """Write ``summary.json`` on rank 0; collective (returns once the file is on disk)."""
    if comm.rank == 0:
        path.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    comm.Barrier()


def particle_picture(path: Path, position: npt.NDArray[np.float64],
                     scalar: npt.NDArray[np.float64], *, label: str,
                     view_normal: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> None:
    """Render particles as points coloured by ``scalar`` to a PNG (off-screen); local.

    Call on one rank with gathered data.
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    cloud = pv.PolyData(np.asarray(position, dtype=float))
    cloud[label] = np.asarray(scalar, dtype=float)
    plotter = pv.Plotter(off_screen=True, window_size=[1200, 900])
    plotter.add_mesh(cloud, scalars=label, point_size=3.0, render_points_as_spheres=False,
                     cmap="viridis")
    plotter.view_vector(view_normal)  # type: ignore[call-arg, arg-type]
    plotter.show_axes()  # type: ignore[call-arg]
    plotter.screenshot(str(path))
    plotter.close()


def element_picture(path: Path, corners: npt.NDArray[np.float64],
                    scalar: npt.NDArray[np.float64], *, label: str,
                    view_normal: tuple[float, float, float] = (0.4, -1.0, 0.9),
                    view_up: tuple[float, float, float] | None = None,
                    parallel: bool = False) -> None:
    """Render hexahedra (n, 8, 3, DOLFINx order) coloured by a cell scalar to a PNG; local.

    Like the report's element plots (Figures 1c-4c): only the elements passed are drawn.
    ``view_normal`` points from the scene to the camera; ``view_up`` (default: VTK's choice)
    is the picture's upward direction; ``parallel`` uses a parallel (orthographic) projection.
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    n = corners.shape[0]
    points = np.asarray(corners, dtype=float)[:, VTK_HEX].reshape(-1, 3)
    conn = np.arange(8 * n).reshape(n, 8)
    grid = pv.UnstructuredGrid({pv.CellType.HEXAHEDRON: conn}, points)
    grid.cell_data[label] = np.asarray(scalar, dtype=float)
    plotter = pv.Plotter(off_screen=True, window_size=[1200, 900])
    plotter.add_mesh(grid, scalars=label, cmap="plasma", show_edges=False)
    plotter.view_vector(view_normal, viewup=view_up)  # type: ignore[call-arg, arg-type]
    if parallel:
        plotter.enable_parallel_projection()  # type: ignore[call-arg]
    plotter.show_axes()  # type: ignore[call-arg]
    plotter.screenshot(str(path))
    plotter.close()


def configure_logging(comm: MPI.Comm, *, verbose: bool = False) -> None:
    """Rank 0 logs at INFO; other ranks only warnings and errors, prefixed by their rank."""
    level = logging.INFO if comm.rank == 0 else logging.WARNING
    if verbose:
        level = logging.DEBUG if comm.rank == 0 else logging.INFO
    prefix = "" if comm.rank == 0 else f"[rank {comm.rank}] "
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter(f"{prefix}%(message)s"))
    root = logging.getLogger("hybrid_fx")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False
