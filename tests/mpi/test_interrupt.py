"""An interrupted run (SIGINT, SIGTERM) stops at a step boundary and keeps its output."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[2]
MPIRUN = Path(sys.executable).parent / "mpirun"


@pytest.mark.parametrize("ranks, sig", [(1, signal.SIGINT), (1, signal.SIGTERM),
                                        (2, signal.SIGINT)])
def test_signal_writes_the_last_frame_and_the_summary_and_exits_130(tmp_path, ranks, sig):
    # Given the default demo running, When it gets the signal once stepping has begun,
    # Then it stops within a few steps with exit code 130, status "interrupted", a final
    # frame at the time it reached (before the end time) and no non-finite value.
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hybrid_fx.solvers.cli", "run",
           str(ROOT / "demos" / "sphere_on_plate.toml"), "--out", str(out), "--no-progress"]
    if ranks > 1:
        cmd = [str(MPIRUN), "-n", str(ranks), *cmd]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 300
    while not (out / "particles.xdmf").exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)  # stepping, past the first frame
    proc.send_signal(sig)
    log, _ = proc.communicate(timeout=300)
    assert proc.returncode == 130, log
    assert "run interrupted at t =" in log
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0.0 < summary["sim_time_us"] < 3.0
    with h5py.File(out / "particles.h5") as f:
        assert len(f) >= 2
        last = f[f"step_{len(f) - 1}"]
        assert all(np.isfinite(last[k][()]).all() for k in ("position", "velocity"))


def test_interrupted_run_goes_on_with_restart_to_its_end(tmp_path):
    # Given the default demo interrupted with SIGINT (to 0.4 us, so the test is short),
    # When it is run again with --restart, Then it goes on from the interrupted frame and
    # completes: status "completed", two legs, the end time reached, the frames before the
    # interruption kept and later frames appended.
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hybrid_fx.solvers.cli", "run",
           str(ROOT / "demos" / "sphere_on_plate.toml"), "--out", str(out), "--no-progress",
           "--end-time", "0.4 us"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 300
    while not (out / "checkpoint.h5").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    log, _ = proc.communicate(timeout=300)
    stopped = json.loads((out / "summary.json").read_text())
    if stopped["status"] == "completed":
        pytest.skip("the run finished before the signal came")
    assert proc.returncode == 130, log
    with h5py.File(out / "particles.h5") as f:
        before = [float(f[k].attrs["time_us"]) for k in sorted(f, key=lambda k: int(k[5:]))]
    done = subprocess.run([*cmd, "--restart"], cwd=tmp_path, capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["legs"] == 2
    assert summary["sim_time_us"] == pytest.approx(0.4)
    assert summary["steps"] > stopped["steps"]
    with h5py.File(out / "particles.h5") as f:
        after = [float(f[k].attrs["time_us"]) for k in sorted(f, key=lambda k: int(k[5:]))]
    assert after[:len(before)] == before and after[-1] == pytest.approx(0.4)
