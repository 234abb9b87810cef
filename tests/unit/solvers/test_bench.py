"""The bench's shot scene and its (ranks, threads) combinations; the timings are not tested."""

import pytest

from hybrid_fx.scene import load_scene
from hybrid_fx.solvers import bench


def test_shot_scene_is_piekutowskis_shot(tmp_path):
    scene = load_scene(bench.shot_scene_file(tmp_path, cell_size="0.7 mm", end_time="2 us"))
    gap = 2 * 0.07 + 0.025  # two cells and 0.25 mm [cm]
    # the end time counts from contact: the flight over the gap is added
    assert scene.end_time == pytest.approx(2.0 + gap / 0.67)
    assert scene.cell_size == pytest.approx(0.07)
    plate, sphere = scene.bodies
    assert plate.thickness == pytest.approx(0.2)  # 2.0 mm [cm]
    assert 2 * sphere.radius == pytest.approx(0.953)  # 9.53 mm
    assert sphere.velocity.speed == pytest.approx(0.67)  # 6.7 km/s [cm/us]
    assert sphere.center[2] - sphere.radius - plate.thickness / 2 == pytest.approx(gap)
    assert plate.size == pytest.approx((3.0, 3.0))


def test_combinations_fit_the_cores(monkeypatch):
    import hybrid_fx.threads

    monkeypatch.setattr(hybrid_fx.threads, "available_cores", lambda: 2)
    assert bench._combinations([1, 2], [1, 2]) == [(1, 1), (1, 2), (2, 1)]


def test_the_fastest_run_is_reported_with_the_spread():
    runs = [{"particle_steps_per_s": v, "wall_s": 1.0 / v} for v in (3.0, 5.0, 4.0)]
    row = bench.fastest(runs)
    assert row["particle_steps_per_s"] == 5.0 and row["wall_s"] == 0.2
    assert row["repeats"] == 3 and row["particle_steps_per_s_runs"] == [3.0, 5.0, 4.0]


def test_bench_refuses_zero_repeats(capsys):
    from hybrid_fx.solvers import cli

    assert cli.main(["bench", "--repeats", "0", "--no-shot"]) == 2
    assert "--repeats" in capsys.readouterr().err


def test_bench_refuses_an_unknown_viscosity_update(capsys):
    from hybrid_fx.solvers import cli

    assert cli.main(["bench", "--only-shot", "--shot-viscosity-update", "implicit"]) == 2
    err = capsys.readouterr().err
    assert "--shot-viscosity-update" in err and "'implicit'" in err and "kick" in err
