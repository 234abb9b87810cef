"""`hybrid-fx study` with real runs on a tiny scene: a 2-value grid and a ballistic-limit search.

One run of the tiny scene (0.6 x 0.6 x 0.05 cm plate, 144 elements) takes about 4 s, its
analysis about 2 s; the whole module about 45 s on two cores.
"""

import csv
import subprocess
import sys

import pytest

pytestmark = pytest.mark.serial  # spawns its own runs; one rank only

# Measured (cell 0.05 cm, 0.5 us, 2026-12-25): at 2 km/s 0.05 and 0.1 cm spheres leave the
# plate intact and a 0.15 cm sphere perforates it; at 3 km/s all three perforate it (with
# c_l = 0.25 on the bodies' own pairs, before 2026-12-25, the 0.05 cm sphere did not).
SCENE = """
[scene]
name = "tiny"
end_time = "0.5 us"
[output]
interval = "0.25 us"
[resolution]
cell_size = 0.05
[[bodies]]
name = "bumper"
type = "plate"
material = "aluminium"
thickness = "0.05 cm"
size = ["0.6 cm", "0.6 cm"]
center = [0, 0, 0]
normal = [0, 0, 1]
[[bodies]]
name = "projectile"
type = "sphere"
material = "aluminium"
diameter = "0.1 cm"
center = [0, 0, "0.16 cm"]
velocity = { speed = "3 km/s", direction = [0, 0, -1] }
"""


def study(tmp_path, name, body):
    (tmp_path / "tiny.toml").write_text(SCENE)
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[study]\nscene = "tiny.toml"\nout = "{name}"\n{body}')
    done = subprocess.run([sys.executable, "-m", "hybrid_fx.solvers.cli", "study", str(path)],
                          cwd=tmp_path, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return tmp_path / name


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_grid_runs_analyses_and_resumes(tmp_path):
    body = 'jobs = 2\n[grid]\n"bodies[1].velocity.speed" = ["2 km/s", "3 km/s"]\n'
    out = study(tmp_path, "grid", body)
    table = rows(out / "results.csv")
    assert [r["variant"] for r in table] == ["speed=2km_s", "speed=3km_s"]
    assert all(r["status"] == "completed" and r["exit_code"] == "0" for r in table)
    assert all(r["wall.perforated"] in ("true", "false") for r in table)
    assert float(table[1]["bodies[1].velocity.speed [cm/us]"]) == pytest.approx(0.3)
    logs = {p: p.stat().st_mtime_ns for p in out.glob("*/log.txt")}
    assert len(logs) == 2
    study(tmp_path, "grid", body)  # all done: nothing reruns, the CSV is rewritten the same
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/log.txt")} == logs
    assert rows(out / "results.csv") == table


def test_ballistic_limit_bracket_is_consistent(tmp_path):
    out = study(tmp_path, "limit", """
[ballistic_limit]
velocity = "bodies[1].velocity.speed"
velocities = ["2 km/s"]
size = "bodies[1].diameter"
lo = "0.05 cm"
hi = "0.15 cm"
iterations = 2
""")
    (row,) = rows(out / "ballistic_limit.csv")
    assert row["note"] == "" and row["runs"] == "4"
    lo, hi = float(row["d_lo_cm"]), float(row["d_hi_cm"])
    assert 0.05 <= lo < hi <= 0.15 and hi - lo == pytest.approx(0.025)
    runs = {r["bodies[1].diameter"]: r for r in rows(out / "results.csv")}
    assert runs[f"{hi:.6g} cm"]["wall.perforated"] == "true"
    assert runs[f"{lo:.6g} cm"]["wall.perforated"] == "false"
    assert (out / "ballistic_limit.png").stat().st_size > 1000


def test_convergence_study_with_real_runs(tmp_path):
    # Three resolutions of the tiny scene. Known behaviours: the frame's time is the same at
    # every resolution ("exact"); the wall's element count grows as the cells shrink and is
    # not fitted ("mesh count"); every quantity gets one of the statuses.
    import json

    out = study(tmp_path, "convergence",
                '[convergence]\ncell_size = ["0.5 mm", "0.35 mm", "0.25 mm"]\n')
    result = json.loads((out / "convergence.json").read_text())
    assert [r["status"] for r in result["resolutions"]] == ["completed"] * 3
    assert [r["cell_size_cm"] for r in result["resolutions"]] == pytest.approx(
        [0.05, 0.035, 0.025])
    q = result["quantities"]
    assert q["time_us"]["status"] == "exact" and q["time_us"]["extrapolated"] == 0.5
    elements = q["wall.elements"]
    assert elements["status"] == "mesh count" and "extrapolated" not in elements
    assert elements["values"][0] < elements["values"][1] < elements["values"][2]
    statuses = {"converged", "exact", "oscillating", "stalled", "diverging", "mesh count",
                "order out of range", "extrapolation out of range", "too few values",
                "same at every resolution",
                "same at the finest two", "changes at the finest"}
    assert {v["status"] for v in q.values()} <= statuses
    assert {"wall.hole_major_mm", "wall.perforated", "wall.perforated_area_mm2"} <= set(q)
    assert (out / "convergence" / "wall.hole_major_mm.png").stat().st_size > 1000
    assert len(rows(out / "convergence.csv")) == len(q)
