"""Studies with a fake runner: grid expansion, validation, resumption, CSVs, the bisection."""

import csv
import json
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import pytest

from hybrid_fx.solvers.study import (
    Outcome,
    Settings,
    StudyError,
    dumps_toml,
    load_study,
    run_study,
    subprocess_runner,
)

SCENE = """
[scene]
name = "plate"
end_time = "3 us"
[resolution]
cells_through_thinnest = 2
[[bodies]]
name = "bumper"
type = "plate"
material = "aluminium"
thickness = "1.27 mm"
size = ["2.4 cm", "2.4 cm"]
center = [0, 0, 0]
[[bodies]]
name = "projectile"
type = "sphere"
material = "aluminium"
diameter = "0.5 cm"
center = [0, 0, "1.2 cm"]
velocity = { speed = "7 km/s", direction = [0, 0, -1] }
"""

LIMIT = 0.237  # cm: the fake wall is perforated by a sphere larger than this


class FakeRunner:
    """Perforated iff the sphere is larger than LIMIT; counts calls; can fail some runs."""

    def __init__(self, fail_speed=None):
        self.calls = []
        self.fail_speed = fail_speed
        self.lock = threading.Lock()

    def __call__(self, folder, settings, overwrite):
        scene = tomllib.loads((folder / "scene.toml").read_text())
        ball = scene["bodies"][1]
        d = float(ball["diameter"].split()[0]) * (0.1 if ball["diameter"].endswith("mm") else 1)
        with self.lock:
            self.calls.append((folder, overwrite))
        summary = {"status": "completed", "particles": 100, "steps": 10, "wall_s": 0.5,
                   "energy_rel_error": 1e-3}
        if ball["velocity"]["speed"] == self.fail_speed:
            return Outcome(3, {**summary, "status": "diverged"}, None, "run")
        analysis = {"wall": {"perforated": d > LIMIT, "hole_major_mm": max(0.0, d - LIMIT)},
                    "layers": [{"name": "bumper", "perforated": d > LIMIT}],
                    "debris": {"leading_edge_speed_km_s": 6.5}}
        return Outcome(0, summary, analysis)


def write(tmp_path, study, scene=SCENE):
    (tmp_path / "base.toml").write_text(scene)
    path = tmp_path / "study.toml"
    path.write_text(f'[study]\nscene = "base.toml"\nout = "{tmp_path / "out"}"\n' + study)
    return path


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


GRID = """
[grid]
"bodies[1].velocity.speed" = ["5 km/s", "7 km/s"]
"bodies[0].thickness" = ["0.1 cm", "0.2 cm"]
"""


def test_grid_runs_every_combination_once_and_resumes(tmp_path):
    runner = FakeRunner()
    out = run_study(write(tmp_path, GRID), jobs=2, runner=runner)
    names = sorted(p.parent.name for p in out.glob("*/scene.toml"))
    assert names == ["speed=5km_s,thickness=0.1cm", "speed=5km_s,thickness=0.2cm",
                     "speed=7km_s,thickness=0.1cm", "speed=7km_s,thickness=0.2cm"]
    assert len(runner.calls) == 4 and not any(o for _, o in runner.calls)
    written = tomllib.loads((out / names[3] / "scene.toml").read_text())
    assert written["bodies"][1]["velocity"]["speed"] == "7 km/s"
    assert written["bodies"][0]["thickness"] == "0.2 cm"
    table = rows(out / "results.csv")
    assert [r["variant"] for r in table] == sorted(names)  # grid order: first key slowest
    first = table[0]
    assert first["bodies[1].velocity.speed"] == "5 km/s"
    assert float(first["bodies[1].velocity.speed [cm/us]"]) == pytest.approx(0.5)
    assert float(first["bodies[0].thickness [cm]"]) == pytest.approx(0.1)
    assert first["wall.perforated"] == "true" and first["layers.0.name"] == "bumper"
    assert first["debris.leading_edge_speed_km_s"] == "6.5"
    assert first["status"] == "completed" and first["steps"] == "10"
    run_study(write(tmp_path, GRID), runner=runner)  # everything done: nothing reruns
    assert len(runner.calls) == 4 and len(rows(out / "results.csv")) == 4


def test_interrupted_variant_reruns_with_overwrite(tmp_path):
    runner = FakeRunner()
    out = run_study(write(tmp_path, GRID), runner=runner)
    half = out / "speed=7km_s,thickness=0.2cm" / "run"
    (half / "analysis.json").unlink()
    run_study(write(tmp_path, GRID), runner=runner)
    assert runner.calls[4:] == [(half.parent, True)]
    assert json.loads((half / "analysis.json").read_text())["wall"]["perforated"]


def test_failed_run_is_recorded_and_the_study_goes_on(tmp_path):
    out = run_study(write(tmp_path, GRID), runner=FakeRunner(fail_speed="7 km/s"))
    status = {r["variant"]: r["status"] for r in rows(out / "results.csv")}
    assert status["speed=5km_s,thickness=0.1cm"] == "completed"
    assert status["speed=7km_s,thickness=0.1cm"] == "diverged (exit 3)"


def test_cases_and_labels_that_need_more_of_the_path(tmp_path):
    study = write(tmp_path, """
[[cases]]
"bodies[1].diameter" = "0.3 cm"
[[cases]]
"bodies[1].diameter" = "0.4 cm"
"bodies[1].name" = "ball"
"scene.name" = "other"
""")
    names = [v.name for v in load_study(study).variants]
    assert names == ["diameter=0.3cm", "diameter=0.4cm,bodies1.name=ball,scene.name=other"]


@pytest.mark.parametrize("study, message", [
    ('[grid]\n"bodies[2].diameter" = ["1 cm"]',
     "grid.'bodies[2].diameter': expected a path in the base scene (no 2 in 'bodies')"),
    ('[grid]\n"bodies[1].colour" = ["red"]', "no 'colour'"),
    ('[grid]\n"bodies[1].diameter" = "1 cm"', "expected a non-empty list"),
    ('[grid]\n"bodies[1].diameter" = ["0.3 cm", "0.3cm"]', "a folder name other than"),
    ('[grid]\n"bodies[1].diameter" = ["0.3 cm", "-1 cm"]', "bodies[1].diameter: expected a "
     "positive length"),
    ('[grid]\n"bodies[1].diameter" = ["0.3 cm", "3 cm"]', "does not overlap"),
    ('[grid]\n"bodies[1].diameter" = ["0.3 cm"]\n[[cases]]\n"scene.name" = "x"', "exactly one"),
    ('colour = 1\n[grid]\n"scene.name" = ["x"]', "study.colour: expected one of the known"),
    ('jobs = 0\n[grid]\n"scene.name" = ["x"]', "study.jobs: expected an integer >= 1"),
    ('resolution = 0\n[grid]\n"scene.name" = ["x"]', "study.resolution: expected an integer"),
    ('end_time = "-1 us"\n[grid]\n"scene.name" = ["x"]', "scene.end_time: expected a positive"),
    ('[ballistic_limit]\nvelocity = "bodies[1].velocity.speed"\nvelocities = ["3 km/s"]\n'
     'size = "bodies[1].diameter"\nlo = "0.5 cm"\nhi = "0.1 cm"\niterations = 2',
     "ballistic_limit.hi: expected a size above lo"),
    ('[ballistic_limit]\nvelocity = "bodies[1].speed"\nvelocities = ["3 km/s"]\n'
     'size = "bodies[1].diameter"\nlo = "0.1 cm"\nhi = "0.5 cm"\niterations = 2',
     "ballistic_limit.velocity: expected a path in the base scene (no 'speed' in 'bodies[1]')"),
    ('[ballistic_limit]\nvelocity = "bodies[1].velocity.speed"\nvelocities = ["3 km"]\n'
     'size = "bodies[1].diameter"\nlo = "0.1 cm"\nhi = "0.5 cm"\niterations = 2',
     "ballistic_limit.velocities[0]: expected a velocity"),
])
def test_bad_study_is_rejected_before_anything_runs(tmp_path, study, message):
    runner = FakeRunner()
    with pytest.raises(StudyError, match="study.toml") as err:
        run_study(write(tmp_path, study), runner=runner)
    assert message in str(err.value)
    assert runner.calls == [] and not (tmp_path / "out").exists()


def test_jobs_flag_wins_and_is_checked(tmp_path):
    study = write(tmp_path, GRID)
    assert load_study(study).jobs == 1 and load_study(study, jobs=3).jobs == 3
    with pytest.raises(StudyError, match="--jobs"):
        load_study(study, jobs=0)


BALLISTIC = """
[ballistic_limit]
velocity = "bodies[1].velocity.speed"
velocities = ["3 km/s", "6 km/s"]
size = "bodies[1].diameter"
lo = "0.05 cm"
hi = "{hi}"
iterations = 6
"""


def test_ballistic_limit_bisects_to_within_the_bracket_and_resumes(tmp_path):
    runner = FakeRunner()
    out = run_study(write(tmp_path, BALLISTIC.format(hi="5 mm")), jobs=2, runner=runner)
    table = rows(out / "ballistic_limit.csv")
    assert [r["velocity"] for r in table] == ["3 km/s", "6 km/s"]
    for r in table:
        lo, hi = float(r["d_lo_cm"]), float(r["d_hi_cm"])
        assert lo <= LIMIT < hi and hi - lo == pytest.approx(0.45 / 2**6, rel=1e-4)
        assert float(r["d_limit_cm"]) == pytest.approx((lo + hi) / 2)
        assert float(r["error_cm"]) == pytest.approx((hi - lo) / 2)
        assert r["runs"] == "8" and r["note"] == ""
    assert float(table[1]["velocity_km_s"]) == pytest.approx(6.0)
    assert (out / "ballistic_limit.png").stat().st_size > 1000
    assert (out / "v=3km_s" / "d=0.05cm" / "scene.toml").exists()
    assert len(runner.calls) == 16 and len(rows(out / "results.csv")) == 16
    run_study(write(tmp_path, BALLISTIC.format(hi="5 mm")), runner=runner)
    assert len(runner.calls) == 16  # resumed: every run of the bisection was done


@pytest.mark.parametrize("lo, hi, fail, note, runs", [
    ("0.05 cm", "0.2 cm", None, "not bracketed: hi does not perforate", "2"),
    ("0.3 cm", "0.5 cm", None, "not bracketed: lo perforates", "1"),
    ("0.05 cm", "0.5 cm", "3 km/s", "not bracketed: the run at lo failed", "1"),
])
def test_unbracketed_speed_is_recorded_not_raised(tmp_path, lo, hi, fail, note, runs):
    text = BALLISTIC.replace('"0.05 cm"', f'"{lo}"').format(hi=hi)
    out = run_study(write(tmp_path, text), runner=FakeRunner(fail_speed=fail))
    first, second = rows(out / "ballistic_limit.csv")
    assert first["note"] == note and first["runs"] == runs and first["d_limit_cm"] == ""
    assert (second["note"] == "") == (fail is not None)  # 6 km/s is bracketed there
    assert (out / "ballistic_limit.png").exists()


def test_subprocess_runner_command_lines(tmp_path, monkeypatch):
    commands = []

    def fake_run(cmd, **kwargs):
        commands.append(cmd)
        stdout = json.dumps({"wall": {"perforated": True}}) if "analyze" in cmd else None
        return subprocess.CompletedProcess(cmd, 0, stdout=stdout)

    monkeypatch.setattr(subprocess, "run", fake_run)
    outcome = subprocess_runner(tmp_path, Settings(ranks=2, resolution=3, end_time="1 us"),
                                True)
    assert outcome.returncode == 0 and outcome.analysis == {"wall": {"perforated": True}}
    run, analyze = commands
    assert run[0].endswith("mpirun") and run[1:3] == ["-n", "2"]
    assert run[3:7] == [sys.executable, "-m", "hybrid_fx.solvers.cli", "run"]
    assert {"--overwrite", "--no-progress"} <= set(run)
    assert run[run.index("--resolution") + 1] == "3" and run[run.index("--end-time") + 1] == "1 us"
    assert run[run.index("--out") + 1] == str(tmp_path / "run")
    assert analyze[-2:] == ["analyze", str(tmp_path / "run")]
    assert "$ " in (tmp_path / "log.txt").read_text()


def test_subprocess_runner_gives_each_rank_its_share_of_the_cores(tmp_path, monkeypatch):
    envs = []

    def fake_run(cmd, **kwargs):
        envs.append(kwargs.get("env"))
        return subprocess.CompletedProcess(cmd, 0, stdout="{}")

    monkeypatch.setattr(subprocess, "run", fake_run)
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    subprocess_runner(tmp_path, Settings(ranks=2), True, cores=8)
    assert envs[0]["NUMBA_NUM_THREADS"] == "4"  # 8 cores, 2 ranks
    subprocess_runner(tmp_path, Settings(ranks=4), True, cores=2)
    assert envs[-2]["NUMBA_NUM_THREADS"] == "1"  # never below one
    monkeypatch.setenv("NUMBA_NUM_THREADS", "3")  # the user's setting wins
    subprocess_runner(tmp_path, Settings(ranks=2), True, cores=8)
    assert envs[-2]["NUMBA_NUM_THREADS"] == "3"


def test_subprocess_runner_goes_on_from_the_checkpoint_of_a_stopped_run(tmp_path, monkeypatch):
    from hybrid_fx.checkpoint import FILE
    from hybrid_fx.solvers.study import CHECKPOINT

    assert CHECKPOINT == FILE
    commands = []

    def fake_run(cmd, **kwargs):
        commands.append(cmd)
        return subprocess.CompletedProcess(cmd, 0, stdout="{}")

    monkeypatch.setattr(subprocess, "run", fake_run)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / FILE).write_bytes(b"")
    for summary, flag in ((None, "--restart"), ({"status": "interrupted"}, "--restart"),
                          ({"status": "diverged"}, "--overwrite")):
        if summary is not None:
            (run_dir / "summary.json").write_text(json.dumps(summary))
        subprocess_runner(tmp_path, Settings(), True)
        run = commands[-2]
        assert flag in run and ({"--restart", "--overwrite"} - {flag}).isdisjoint(run)


def test_toml_writer_round_trips_scene_values():
    data = {"scene": {"name": "a b", "end_time": 3.0, "flag": True},
            "bodies": [{"center": [0, 0, "0.4 cm"], "velocity": {"speed": 0.7, "d": [1e-20]}},
                       {"nested": [[1, 2], ["x\"y"]], "µ": "5 µm"}],
            "numerics": {"cfl": 0.3, "inner": {"deep": 1}}}
    assert tomllib.loads(dumps_toml(data)) == data


def test_default_out_is_named_after_the_study(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "base.toml").write_text(SCENE)
    (tmp_path / "s.toml").write_text('[study]\nscene = "base.toml"\n[grid]\n"scene.name" = ["x"]')
    assert load_study(Path("s.toml")).out == Path("out") / "s"
    assert load_study(Path("s.toml"), out="elsewhere").out == Path("elsewhere")


class SpallRunner(FakeRunner):
    """As FakeRunner, and the wall also fails by detached rear spall above 0.15 cm."""

    def __call__(self, folder, settings, overwrite):
        out = super().__call__(folder, settings, overwrite)
        ball = tomllib.loads((folder / "scene.toml").read_text())["bodies"][1]
        d = float(ball["diameter"].split()[0])
        wall = out.analysis["wall"]
        wall["failed"] = wall["perforated"] or d > 0.15
        return out


@pytest.mark.parametrize("criterion, limit", [("", LIMIT), ('criterion = "perforation"\n', LIMIT),
                                              ('criterion = "failure"\n', 0.15)])
def test_ballistic_limit_searches_on_perforation_or_on_failure(tmp_path, criterion, limit):
    out = run_study(write(tmp_path, BALLISTIC.format(hi="0.5 cm") + criterion),
                    runner=SpallRunner())
    found = rows(out / "ballistic_limit.csv")
    for r in found:
        assert abs(float(r["d_limit_cm"]) - limit) <= float(r["error_cm"])


def test_an_unknown_criterion_is_refused(tmp_path):
    with pytest.raises(StudyError, match="ballistic_limit.criterion"):
        load_study(write(tmp_path, BALLISTIC.format(hi="0.5 cm") + 'criterion = "spall"\n'))


STUDIES = Path(__file__).resolve().parents[2] / "demos" / "studies"


@pytest.mark.parametrize("path", sorted(p for p in STUDIES.glob("*.toml")
                                        if "[study]" in p.read_text()), ids=lambda p: p.name)
def test_every_demo_study_file_is_valid(path, tmp_path):
    # Built and checked as `hybrid-fx study` would before running anything (nothing runs).
    study = load_study(path, out=tmp_path / "out")
    assert study.variants or study.limit is not None
