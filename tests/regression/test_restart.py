"""A run restarted from its checkpoint takes the steps the unbroken run takes (issue 4).

Two blocks colliding at 2 km/s (plastic flow and failure going on): one run of 60 steps
against 40 steps, then a restart to 60. Runs serially and under mpirun (both legs on the
same ranks; tests/mpi/test_rank_agreement.py restarts on another rank count).
"""

import dataclasses
import json

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.checkpoint import CheckpointError, read
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import run
from tests.conftest import plate_scene


def scene(scheme="kdk", viscosity_update="rates", **changes):
    doc = plate_scene(scheme=scheme, viscosity_update=viscosity_update)
    doc["bodies"][1]["velocity"]["speed"] = "2 km/s"
    doc["bodies"][1]["center"] = [0, 0, 0.41]  # faces 0.1 cell apart: failures by step 40
    doc["output"] = {"interval": 0.05}
    doc["resolution"].update(changes)
    return parse_scene(doc)


def folder(tmp_path_factory, name):
    comm = MPI.COMM_WORLD
    path = tmp_path_factory.mktemp(name) if comm.rank == 0 else None
    return comm.bcast(path, root=0)


def frames(path):
    with h5py.File(path / "particles.h5", "r") as f:
        times = [float(f[f"step_{k}"].attrs["time_us"]) for k in range(len(f))]
        last = f[f"step_{len(f) - 1}"]
        return times, last["key"][...], last["position"][...], last["velocity"][...]


@pytest.fixture(scope="module", params=[("kdk", "rates"), ("2a", "rates"), ("kdk", "kick")],
                ids=["kdk", "2a", "kdk-viscosity-in-kicks"])
def legs(tmp_path_factory, request):
    # Kick-drift-kick keeps rates between steps (the checkpoint keeps the state they were
    # evaluated at; with the viscosity in the kicks, that evaluation's pair coefficients
    # too); RK 2a keeps nothing: all must go on as if never stopped.
    comm = MPI.COMM_WORLD
    whole, parts = folder(tmp_path_factory, "whole"), folder(tmp_path_factory, "parts")
    sc = scene(*request.param)
    run(comm, sc, whole, progress=False, max_steps=60)
    first = run(comm, sc, parts, progress=False, max_steps=40)  # failures before step 40
    second = run(comm, sc, parts, restart=True, progress=False, max_steps=60)
    return whole, parts, first, second, request.param


def test_restart_reproduces_the_unbroken_run(legs):
    whole, parts, first, second, _ = legs
    a = json.loads((whole / "summary.json").read_text())
    assert first["status"] == "step limit" and first["steps"] == 40
    assert second["steps"] == a["steps"] == 60 and second["legs"] == 2
    assert second["sim_time_us"] == pytest.approx(a["sim_time_us"], rel=1e-14)
    assert second["failed_elements"] == a["failed_elements"] > 0
    # Failures by body and cause carry through the checkpoint (some before the break).
    assert 0 < first["failed_elements"] <= a["failed_elements"]
    assert second["failed_elements_by_cause"] == a["failed_elements_by_cause"]
    assert sum(sum(c.values()) for c in a["failed_elements_by_cause"].values()) \
        == a["failed_elements"]
    assert second["plastic_work"] == pytest.approx(a["plastic_work"], rel=1e-10)
    assert second["energy_final"] == pytest.approx(a["energy_final"], rel=1e-12)
    assert second["energy_initial"] == a["energy_initial"]  # the error counts from t = 0
    times_a, key_a, x_a, v_a = frames(whole)
    times_b, key_b, x_b, v_b = frames(parts)
    # The broken run's series holds the unbroken one's frames plus the one it stopped at
    # (unless that step landed on an output time).
    # Times to 1e-12 us: with the viscosity in the kicks the legs' clocks may part in the
    # last bit (as their positions do within 1e-12 below).
    stop = round(first["sim_time_us"], 12)
    set_a, set_b = ({round(t, 12) for t in times} for times in (times_a, times_b))
    assert set_b - set_a == ({stop} - set_a)
    assert set_a <= set_b
    assert np.array_equal(key_a, key_b)
    assert np.abs(x_a - x_b).max() < 1e-12  # [cm]; the blocks are 0.4 cm thick
    assert np.abs(v_a - v_b).max() < 1e-10 * np.abs(v_a).max()


def test_restart_refuses_another_scene_or_a_folder_without_checkpoint(legs, tmp_path):
    _, parts, _, _, param = legs
    with pytest.raises(CheckpointError, match="cell_size differ"):
        read(parts, scene(*param, cell_size=0.05))
    with pytest.raises(CheckpointError, match="no checkpoint"):
        read(tmp_path, scene(*param))
    longer = dataclasses.replace(scene(*param), end_time=5.0)  # the end time may change
    assert read(parts, longer).scalars["steps"] == 60


def test_energy_history_carries_through_the_restart(legs):
    whole, parts, first, second, _ = legs
    a = json.loads((whole / "summary.json").read_text())
    history = {round(e["time_us"], 12): e for e in second["energy_history"]}
    # One entry per frame, the earlier leg's kept; the last is the summary's error.
    times_b = frames(parts)[0]
    assert sorted(history) == sorted({round(t, 12) for t in times_b})
    assert history[0.0]["energy_rel_error"] == 0.0 and history[0.0]["steps"] == 0
    last = second["energy_history"][-1]
    assert last["steps"] == 60
    assert last["energy_rel_error"] == pytest.approx(second["energy_rel_error"], rel=1e-12)
    assert last["kinetic"] == pytest.approx(second["kinetic_final"], rel=1e-12)
    for e in a["energy_history"]:  # the unbroken run's frames: the same errors
        b = history[round(e["time_us"], 12)]
        assert b["steps"] == e["steps"]
        assert b["energy_rel_error"] == pytest.approx(e["energy_rel_error"], rel=1e-6,
                                                      abs=1e-13)
    for series in (a["energy_history"], second["energy_history"]):
        for earlier, later in zip(series, series[1:], strict=False):
            assert later["time_us"] > earlier["time_us"]
            assert later["solve_s"] >= earlier["solve_s"] >= 0.0


def test_a_checkpoint_with_its_scalars_in_an_attribute_still_reads(legs, tmp_path):
    # Checkpoints written before the energy history kept the scalars as an HDF5 attribute
    # (attributes stop at 64 KiB; a dataset now holds them).
    import shutil

    _, parts, _, _, param = legs
    old = tmp_path / "old"
    old.mkdir()
    shutil.copy(parts / "checkpoint.h5", old / "checkpoint.h5")
    with h5py.File(old / "checkpoint.h5", "r+") as f:
        text = f["scalars"][()]
        del f["scalars"]
        f.attrs["scalars"] = text
    assert read(old, scene(*param)).scalars == read(parts, scene(*param)).scalars
