"""``hybrid-fx verify --quick``: the errors stay under stated bounds, the order above a floor.

Measured (1 rank, this commit) next to each bound. Runs serially and under mpirun -n 2 (every
problem is collective; rank 0 writes the report).
"""

import json

import pytest
from mpi4py import MPI

from hybrid_fx.verification.report import verify


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    comm = MPI.COMM_WORLD
    folder = tmp_path_factory.mktemp("verify") if comm.rank == 0 else None
    folder = comm.bcast(folder, root=0)
    results = verify(comm, folder, quick=True, command="test", machine="test")
    return folder, results


def _samples(results, name, variant=None):
    ss = results[name]["samples"]
    return [s for s in ss if variant is None or s["variant"] == variant]


def test_report_files_are_written(report):
    folder, results = report
    if MPI.COMM_WORLD.rank != 0:
        return
    text = (folder / "verification.md").read_text()
    for name in results:
        assert (folder / "figures" / f"verification_{name}.png").stat().st_size > 1000
    assert "Elastic wave, uniaxial strain" in text and "| 4 | energy |" in text
    saved = json.loads((folder / "verification.json").read_text())
    assert set(saved["results"]) == set(results)


def test_the_affine_corrected_density_removes_the_kernels_uniaxial_error(report):
    # Planar Al-Al impact at 5 km/s, 0.5 mm cells. The eq 4 kernel reads low under uniaxial
    # strain (DESIGN.md section 5), so its shock runs fast through a lattice that is not
    # compressed enough; the default density is exact there. Measured (1 rank, 2026-12-20,
    # c_l = 0.25): kernel Us +14.2%, lattice density -3.5% (P -0.7%, particle density
    # -0.6%); affine-corrected Us +2.1%, P +0.3%, density -0.2%, lattice density -0.15%.
    # (With c_l = 0.5, 2026-12-17: kernel Us +20.8%, P -14.4%; affine Us +4.8%, P -3.9%.)
    _, results = report
    (kernel,) = _samples(results, "planar_5kms", "kernel")
    (grad,) = _samples(results, "planar_5kms", "affine_corrected")
    assert abs(grad["errors"]["pressure"]) < 0.03
    assert abs(grad["errors"]["density"]) < 0.02
    assert abs(grad["errors"]["lattice_density"]) < 0.02
    assert abs(grad["errors"]["shock_speed"]) < 0.04
    assert kernel["errors"]["shock_speed"] > 0.08  # the method's own error, still there
    assert kernel["errors"]["lattice_density"] < -0.02
    assert abs(grad["errors"]["shock_speed"]) < abs(kernel["errors"]["shock_speed"]) / 3


def test_elastic_wave_speed_and_stress_jump_within_their_bands(report):
    _, results = report
    coarse, fine = _samples(results, "elastic_uniaxial")
    # The arrival is the mean crossing of 30-70% of the plateau (front_arrival); over CFL
    # 0.36-0.44 (2026-12-22) it read +1.5% to +2.8% at 0.7 mm and -1.5% to -2.1% at 0.5 mm
    # (the half level alone: -2.4% to +0.4% at 0.5 mm). The stress jump is the first plane's
    # mean behind the front, which rings without linear viscosity: -1.8% to +0.9% at 0.5 mm,
    # -1.0% to -10.1% at 0.7 mm over the same CFLs, so two such points give no order. The
    # particles alone would carry the bulk wave, sqrt(K / rho): 18% slow.
    assert abs(coarse["errors"]["speed"]) < 0.045
    assert abs(fine["errors"]["speed"]) < 0.035
    assert abs(fine["errors"]["stress_jump"]) < 0.03
    assert abs(coarse["errors"]["stress_jump"]) < 0.13


def test_uniform_compression_reads_the_eos_exactly(report):
    _, results = report
    assert {s["variant"] for s in _samples(results, "compression")} == {
        "kernel", "affine_corrected"}
    for s in _samples(results, "compression"):
        # measured 2e-15 (density), 9e-14 (pressure), 3e-15 (temperature), both densities
        assert max(abs(v) for v in s["errors"].values()) < 1e-11


def test_closed_system_keeps_momentum_and_kdk_beats_rk2_on_energy_and_cost(report):
    _, results = report
    for s in _samples(results, "closed_system"):
        assert abs(s["errors"]["momentum"]) < 1e-12  # measured 7e-15
    kdk = _samples(results, "closed_system", "kdk")
    rk2 = _samples(results, "closed_system", "2a")
    rk4 = _samples(results, "closed_system", "4")
    # measured (h = 0.1, 0.07 cm; 2026-12-22, the wave bound's closing weight 3): kdk 5.8e-3,
    # 6.7e-3 in 126, 168 steps of one evaluation; RK 2a 4.5e-3, 6.6e-3 in 209, 281 steps of
    # two; RK 4 9.8e-4, 8.5e-4 in 208, 280 steps of four. With the weight 2: kdk 4.7e-3,
    # 5.5e-3 in 124, 166 steps; RK 2a 5.6e-3, 7.4e-3 in 196, 265. Two more steps turned kdk's
    # lower error into a higher one: this problem's error follows where the few contact
    # steps fall, not only their length. So the schemes are compared as issue 11 asks, on
    # error at equal cost: for second-order schemes error x evaluations^2 (kdk 92 and 189,
    # RK 2a 784 and 2,075), and kdk must win by 2x.
    assert max(abs(s["errors"]["energy"]) for s in kdk + rk2) < 1e-2
    assert max(abs(s["errors"]["energy"]) for s in rk4) < 2.5e-3
    for k, r2, r4 in zip(kdk, rk2, rk4, strict=True):
        assert (abs(k["errors"]["energy"]) * k["steps"] ** 2
                < 0.5 * abs(r2["errors"]["energy"]) * (2 * r2["steps"]) ** 2)
        assert k["steps"] < 1.2 * r2["steps"]  # so under 0.6 of its evaluations
        assert abs(r4["errors"]["energy"]) < abs(r2["errors"]["energy"]) / 3


def test_the_shot_reports_its_temperatures_against_rankine_hugoniot(report):
    # Issue 12's contact-heating target on the sphere-on-plate shot: the shocked particles'
    # 99th percentile within 2x the Rankine-Hugoniot temperature. Measured (1 rank,
    # 2026-12-19, 1 mm cells, 5,782 particles, 428 steps): median 2.51 kK, 90th 10.1 kK, 99th
    # 34.2 kK, max 63.5 kK against 3.13 kK: the 99th is 10.9x, the target is not met.
    _, results = report
    (s,) = _samples(results, "shot_temperature")
    t = s["temperatures_kK"]
    assert 3.0 < s["rankine_hugoniot_kK"] < 3.3  # up = 3.35 km/s: "about 3.2 kK" (issue 12)
    assert s["shocked_particles"] > 1000
    # The bulk of the shocked material is near its Hugoniot state (measured 0.80 of it); only
    # the tail is hot. (Replaces an ordering of percentiles, which could not fail.)
    assert 0.5 < t["median"] / s["rankine_hugoniot_kK"] < 1.5
    assert s["errors"]["p99_temperature"] == pytest.approx(t["p99"] / s["rankine_hugoniot_kK"] - 1)
    # The hot tail with each pair's heat shared by mass (2026-12-22, 1 and 2 ranks alike):
    # 99th percentile 19.7 kK (6.28x), max 22.5 kK (7.19x); with the halves it had been
    # 28.2 kK (9.01x) and 42.9 kK (13.7x), the sphere's light surface corners overheated.
    rh = s["rankine_hugoniot_kK"]
    assert t["p99"] / rh < 7.5 and t["max"] / rh < 9.0
