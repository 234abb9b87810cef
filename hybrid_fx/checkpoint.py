"""Checkpoints: what a run needs to go on from its last frame, keyed by particle key.

``checkpoint.h5`` in the output folder is rewritten with every frame (atomically: a reader
never sees half a file). It holds the blocked state of every particle and the internal
state of every carried element, ordered by the rank-independent keys, so a run can go on
on any number of ranks; and the scalars of the run so far (time, steps, the starting energy
the error is measured against, the pending step bounds). ``hybrid-fx run --restart`` reads
it (:func:`read`, on every rank, before any collective call).

A checkpoint belongs to one scene: :func:`fingerprint` records every field that shapes the
run except the end time (which a restart may extend), and :func:`read` names the fields that
differ.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mpi4py import MPI

from hybrid_fx.output import gather_sorted
from hybrid_fx.scene import Scene

FILE = "checkpoint.h5"


class CheckpointError(ValueError):
    """No usable checkpoint in the folder (missing, unreadable, or of another scene)."""


def fingerprint(scene: Scene) -> dict[str, str]:
    """The scene's fields that shape a run (all but the file name and the end time), as text."""
    return {f.name: repr(getattr(scene, f.name)) for f in dataclasses.fields(scene)
            if f.name not in ("file", "end_time")}


@dataclass
class Checkpoint:
    """A checkpoint as read back (global arrays, sorted by key).

    Attributes:
        path: The file read.
        scalars: Time [us], steps, the start totals and the run's other scalars.
        key: Particle keys (n,).
        y: Blocked particle states (n, 7).
        evaluated: The state a kick-drift-kick run last evaluated at (n, 7), or None.
        element_key: Centre-particle keys of the carried elements (m,).
        elements: Their internal state arrays, by name (m, ...).
    """

    path: Path
    scalars: dict[str, Any]
    key: npt.NDArray[np.int64]
    y: npt.NDArray[np.float64]
    evaluated: npt.NDArray[np.float64] | None
    element_key: npt.NDArray[np.int64]
    elements: dict[str, npt.NDArray[np.float64]]

    def _at(self, key: npt.NDArray[np.int64]) -> npt.NDArray[np.intp]:
        at = np.searchsorted(self.key, key)
        if key.size and (at.max() >= self.key.size or np.any(self.key[at] != key)):
            raise CheckpointError(f"{self.path}: the checkpoint lacks particles of this mesh")
        return at

    def rows(self, key: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """The states of the particles with these keys (all must be present)."""
        return self.y[self._at(key)]

    def evaluated_rows(self, key: npt.NDArray[np.int64]) -> npt.NDArray[np.float64] | None:
        """The evaluated states of the particles with these keys, or None if none kept."""
        return None if self.evaluated is None else self.evaluated[self._at(key)]


def write(comm: MPI.Comm, folder: Path, *, scene: Scene, key: npt.NDArray[np.int64],
          y: npt.NDArray[np.float64], evaluated: npt.NDArray[np.float64] | None = None,
          elements: tuple[npt.NDArray[np.int64], dict[str, npt.NDArray]] | None,
          scalars: dict[str, Any]) -> None:
    """Gather and write the checkpoint on rank 0; collective.

    Args:
        comm: Communicator of the particles.
        folder: The run's output folder.
        scene: The scene (its fingerprint is stored).
        key: Owned particle keys.
        y: Owned blocked states (n, 7).
        evaluated: Owned states a kick-drift-kick run last evaluated at (n, 7), or None.
        elements: (centre keys, state arrays) of the owned carried elements, or None.
        scalars: JSON-serialisable run scalars (global values).
    """
    columns = {"y": y} if evaluated is None else {"y": y, "evaluated": evaluated}
    particles = gather_sorted(comm, key, columns)
    cells = gather_sorted(comm, elements[0], elements[1]) if elements is not None else None
    if comm.rank != 0:
        comm.Barrier()
        return
    import h5py

    assert particles is not None
    tmp = folder / (FILE + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["fingerprint"] = json.dumps(fingerprint(scene))
        # A dataset, not an attribute: attributes stop at 64 KiB, and the scalars hold the
        # energy history, one entry per frame.
        f.create_dataset("scalars", data=json.dumps(scalars))
        f.create_dataset("particles/key", data=particles["key"])
        f.create_dataset("particles/y", data=particles["y"])
        if "evaluated" in particles:
            f.create_dataset("particles/evaluated", data=particles["evaluated"])
        if cells is not None:
            for name, arr in cells.items():
                f.create_dataset(f"elements/{name}", data=arr)
    os.replace(tmp, folder / FILE)
    comm.Barrier()


def read(folder: Path, scene: Scene) -> Checkpoint:
    """Read the checkpoint of ``folder`` for ``scene``; local (every rank reads the file).

    Raises:
        CheckpointError: If there is none, it cannot be read, or it belongs to a scene that
            differs in any field but the end time (the message names the fields).
    """
    path = folder / FILE
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint to restart from (a run writes one with "
                              "every frame; was this folder written by 'hybrid-fx run'?)")
    import h5py

    try:
        with h5py.File(path, "r") as f:
            stored = json.loads(f.attrs["fingerprint"])
            scalars = json.loads(f["scalars"][()] if "scalars" in f else f.attrs["scalars"])
            key = np.asarray(f["particles/key"][...], dtype=np.int64)
            y = np.asarray(f["particles/y"][...], dtype=np.float64)
            evaluated = (np.asarray(f["particles/evaluated"][...], dtype=np.float64)
                         if "particles/evaluated" in f else None)
            cells: dict[str, npt.NDArray] = (
                {name: np.asarray(ds[...]) for name, ds in f["elements"].items()}
                if "elements" in f else {"key": np.zeros(0, dtype=np.int64)})
    except (OSError, KeyError, ValueError) as err:
        raise CheckpointError(f"{path}: cannot be read ({err})") from None
    now = fingerprint(scene)
    differ = sorted(k for k in set(stored) | set(now) if stored.get(k) != now.get(k))
    if differ:
        raise CheckpointError(f"{path}: written for another scene: {', '.join(differ)} "
                              "differ (a restart may change only the end time)")
    element_key = np.asarray(cells.pop("key"), dtype=np.int64)
    for name in ("bounds", "bound_counts"):
        if name not in scalars:
            raise CheckpointError(f"{path}: written by an older hybrid-fx (no {name!r}); "
                                  "run the scene again from its start")
    return Checkpoint(path, scalars, key, y, evaluated, element_key, cells)
