"""The verification runner: resume from recorded samples, keep going past a failed one."""

import json

from mpi4py import MPI

from hybrid_fx.verification.report import Study, run_studies, write_report


def fake_problem(calls):
    def run(comm, h, *, scale=1.0):
        calls.append(h)
        if h == 0.3:
            raise RuntimeError("no front found")
        return {"cell_size": h, "particles": int(1 / h**3), "wall_s": h, "errors":
                {"speed": scale * h**2}}
    return run


def test_failed_sample_is_kept_and_a_second_run_resumes_without_rerunning(tmp_path):
    comm = MPI.COMM_WORLD
    folder = comm.bcast(tmp_path if comm.rank == 0 else None, root=0)
    record = folder / "samples.jsonl"
    calls: list[float] = []
    studies = [Study("fake", "Fake", fake_problem(calls), (0.4, 0.3, 0.2, 0.1),
                     variants=(("a", {"scale": 1.0}), ("b", {"scale": 2.0})))]
    first = run_studies(comm, studies, record=record)
    assert len(calls) == 8
    samples = first["fake"]["samples"]
    assert [s["failed"] for s in samples if "failed" in s] == ["no front found"] * 2
    again = run_studies(comm, studies, record=record)
    assert len(calls) == 8  # nothing re-run
    strip = [{k: v for k, v in s.items() if k != "cpu_s"} for s in again["fake"]["samples"]]
    assert strip == [{k: v for k, v in s.items() if k != "cpu_s"} for s in samples]
    if comm.rank == 0:
        md = write_report(folder, again, command="test", machine="test")
        text = md.read_text()
        assert "failed: no front found" in text
        summary = json.loads((folder / "verification.json").read_text())["summary"]
        assert abs(summary["fake"]["b"]["speed"]["order"] - 2.0) < 1e-9  # from 3 good points
