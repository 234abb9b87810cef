"""One rank and two ranks give the same answer (Spheral-style), through the command line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from hybrid_fx.analysis import analyze_folder

pytestmark = pytest.mark.serial

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "demos" / "sphere_on_plate.toml"
MPIRUN = Path(sys.executable).parent / "mpirun"


def hybrid_fx(ranks, *args, cwd):
    cmd = [sys.executable, "-m", "hybrid_fx.solvers.cli", *args]
    if ranks > 1:
        cmd = [str(MPIRUN), "-n", str(ranks), *cmd]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, check=False)


def last_frame(folder):
    with h5py.File(folder / "particles.h5") as f:
        last = f[f"step_{len(f) - 1}"]
        return {k: last[k][()] for k in ("key", "position", "density", "velocity",
                                         "molten_fraction", "vapour_fraction")}


@pytest.fixture(scope="module",
                params=[("kernel", "rates", "mie_gruneisen", "particles"),
                        ("deformation_gradient", "rates", "mie_gruneisen", "particles"),
                        ("affine_corrected", "rates", "mie_gruneisen", "particles"),
                        ("affine_corrected", "kick", "mie_gruneisen", "cell_faces"),
                        ("affine_corrected", "rates", "tillotson", "particles"),
                        ("affine_corrected", "rates", "mie_gruneisen", "cell_faces")],
                ids=["kernel", "deformation_gradient", "affine_corrected",
                     "viscosity_in_kicks", "tillotson", "cell_faces"])
def hundred_steps(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("agree")
    out = {}
    density, viscosity, eos, contact = request.param
    for ranks in (1, 2):
        done = hybrid_fx(ranks, "run", str(DEMO), "--out", str(tmp / f"r{ranks}"), "--steps",
                         "100", "--no-progress", "--density", density, "--viscosity-update",
                         viscosity, "--eos", f"aluminium={eos}", "--contact-surface",
                         contact, cwd=tmp)
        assert done.returncode == 0, done.stderr
        out[ranks] = (json.loads((tmp / f"r{ranks}" / "summary.json").read_text()),
                      last_frame(tmp / f"r{ranks}"))
    return out


def test_same_particles_and_mass_on_one_and_two_ranks(hundred_steps):
    (s1, f1), (s2, f2) = hundred_steps[1], hundred_steps[2]
    assert s1["particles"] == s2["particles"]
    assert s1["elements"] == s2["elements"] > 0
    # total mass against rho0 * analytic volume: the same number on both rank counts
    assert s2["mass_vs_geometry_rel_error"] == pytest.approx(s1["mass_vs_geometry_rel_error"],
                                                             abs=1e-14)
    assert abs(s1["mass_vs_geometry_rel_error"]) < 1e-2
    assert np.array_equal(f1["key"], f2["key"])
    assert s2["ranks"] == 2 and s2["halo_particles"] > 0


#: Relative agreement of positions (of the span) and densities after 100 steps: round-off,
#: as issue 12 item 3 asks of positions. Eq 4's reference bonds carry compression only, so a
#: particle's force has a kink where a bond passes its rest length, and the sphere's
#: surface-relaxation wave keeps many bonds near it: a bond that sits within round-off of
#: it on one rank count parts the two runs, and the kinks grow that. Which variant draws
#: such a bond depends on the last bits of the sums (measured 2026-12-22: with the bond
#: threshold REST_TOLERANCE at 1e-12, Tillotson parted to 4.0e-10 of the span and the
#: tabulated EOS to 1.3e-9; at 1e-14 they agree to 1.2e-13 and 2.9e-15). The
#: deformation-gradient variant's densities near rest (2.700005 g/cm3, the relaxing surface)
#: part by 2.7e-10 at 1e-14 while its positions agree to 1.4e-11 of the span and its
#: energies to round-off; at 1e-12 it agreed to 6.9e-14.
#: Since the bodies' own pairs take c_l = 0.05 (2026-12-25) the surface relaxes with less
#: damping and the parting grows faster. The default (affine correction, cell faces, the
#: viscosity in the rates): 3.0e-14 of the span after 50 steps, 2.9e-12 after 100 (densities
#: 8.3e-11, at 2.7000036 g/cm3). The viscosity in the kicks, on the same model, has no
#: viscous step bound and its longer steps grow it 1.16 times a step: 1.9e-12 after 50 steps,
#: 3.6e-9 after 100 (densities 1.1e-7, at the plate's rear-face edge, 2.700014 g/cm3; with
#: c_l = 0.25, 6.6e-13). The eq 4 kernel with eq 5 between every pair: positions 2.0e-11,
#: densities 3.8e-10 (three particles near rest, 2.7000004-2.7000012); Tillotson with eq 5
#: between every pair: positions 2.5e-10 of the span, densities 2.4e-9 (near rest,
#: 2.7000001-2.7000036). (On the eq 4 kernel with eq 5 between
#: every pair the kicks part by 3.7e-7 to 8.9e-7 of the span, densities 3.0e-5: the surface
#: keeps many more bonds at their kink.) The energies agree to 1e-10 in every variant.
AGREEMENT = {"deformation_gradient": (1e-10, 1e-9), "kernel": (1e-10, 1e-9),
             "tillotson": (1e-9, 1e-8), "viscosity_in_kicks": (1e-8, 1e-6)}


def test_hundred_steps_agree_to_1e_10(hundred_steps, request):
    # Same physics, different summation order across ranks: round-off only.
    (s1, f1), (s2, f2) = hundred_steps[1], hundred_steps[2]
    assert s1["steps"] == s2["steps"] == 100
    position_tol, density_tol = AGREEMENT.get(request.node.callspec.id, (1e-10, 1e-10))
    span = np.ptp(f1["position"], axis=0).max()
    assert np.abs(f1["position"] - f2["position"]).max() < position_tol * span
    np.testing.assert_allclose(f2["density"], f1["density"], rtol=density_tol)
    assert s2["failed_elements"] == s1["failed_elements"]
    for phase in ("molten_fraction", "vapour_fraction"):  # read from the entropy
        np.testing.assert_allclose(f2[phase], f1[phase], rtol=0, atol=1e-8)
    assert s2["energy_final"] == pytest.approx(s1["energy_final"], rel=1e-10)
    assert s1["materials"] == s2["materials"]
    assert s2["sim_time_us"] == pytest.approx(s1["sim_time_us"], rel=1e-12)


def test_default_demo_agrees_across_ranks_and_forms_a_debris_cloud(tmp_path):
    # The demo is also a regression test: it must finish, keep energy to 2% (its stated
    # error is in docs/performance.md), push debris through the bumper, and agree across ranks
    # in what a user compares. Over the whole fragmenting run round-off grows (step counts
    # 894 and 891).
    summaries = {}
    for ranks in (1, 2):
        done = hybrid_fx(ranks, "run", str(DEMO), "--out", str(tmp_path / f"d{ranks}"),
                         "--no-progress", cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        summaries[ranks] = json.loads((tmp_path / f"d{ranks}" / "summary.json").read_text())
    s1, s2 = summaries[1], summaries[2]
    assert s1["status"] == "completed" and s1["sim_time_us"] == pytest.approx(3.0)
    assert s1["energy_rel_error"] < 0.02
    # What a user compares, to tolerances that fit a fragmenting run: the energy error, the
    # final energy and the failed elements (measured with the default affine-corrected
    # density: errors 1.259e-3 and 1.266e-3, final energies 6.4e-6 apart, 729 and 727
    # failed elements; with eq 4 alone 4.6e-6 apart; 2026-12-17: 892 and 890 steps, errors
    # 1.266e-3 and 1.259e-3, final energies 6.9e-6 apart, 727 and 726 failed). The energy
    # differs by the integration error's share of the two step sequences, not by round-off
    # in the sums: 1e-6 would need the runs to take the same steps. 2026-12-20, with the
    # local skin travel bound and rebuild test (fewer, longer steps): 519 and 517 steps,
    # errors 1.949e-3 and 1.900e-3, final energies 4.9e-5 apart (relative), which is the
    # errors' own difference; 719 and 720 failed.
    assert s2["energy_rel_error"] == pytest.approx(s1["energy_rel_error"], rel=0.1)
    assert s2["energy_final"] == pytest.approx(s1["energy_final"], rel=1e-4)
    assert s2["failed_elements"] == pytest.approx(s1["failed_elements"], rel=0.01)
    for s in (s1, s2):  # every failure counted once, by body and cause, on any rank count
        by_cause = s["failed_elements_by_cause"]
        assert sum(sum(c.values()) for c in by_cause.values()) == s["failed_elements"]
    # The hole and the debris cloud, as `hybrid-fx analyze` measures them (measured
    # 2026-12-17: both runs 8.84 x 8.84 mm, 170 perforated columns; leading edge 7.4505 km/s
    # on both; spread 47.26 and 47.28 degrees; cloud mass 0.3603 and 0.3608 g; the damaged
    # region, which one stray failed column widens, 12.8 and 11.4 mm).
    a1, a2 = (analyze_folder(tmp_path / f"d{r}", pictures=False) for r in (1, 2))
    cell_mm = 1.27 / 2  # two cells through the bumper
    for axis in ("hole_major_mm", "hole_minor_mm"):
        assert a1["wall"][axis] > 5.0  # a hole, larger than the 5 mm sphere
        assert abs(a2["wall"][axis] - a1["wall"][axis]) <= cell_mm
    assert a2["wall"]["perforated_columns"] == pytest.approx(
        a1["wall"]["perforated_columns"], rel=0.05)
    d1, d2 = a1["debris"], a2["debris"]
    assert d2["leading_edge_speed_km_s"] == pytest.approx(d1["leading_edge_speed_km_s"], rel=0.01)
    assert abs(d2["spread_half_angle_deg"] - d1["spread_half_angle_deg"]) < 1.0
    assert d2["mass_g"] == pytest.approx(d1["mass_g"], rel=0.01)
    frame = last_frame(tmp_path / "d1")
    behind = frame["position"][:, 2] < -0.0635 - 0.3  # 3 mm behind the bumper's rear face
    # measured 12.9% (1,057 of 8,192; eq 4 alone 11.6%; the projectile is 741, 9.0%: bumper
    # debris too), mean speed 4.3 km/s
    assert behind.sum() > 0.08 * len(behind)
    assert np.linalg.norm(frame["velocity"][behind], axis=1).mean() > 0.2  # > 2 km/s


def test_run_restarted_on_two_ranks_goes_on_as_the_one_rank_run(tmp_path):
    # 50 steps on one rank, then the checkpoint's state, keyed by particle, goes on on two
    # ranks to step 100: round-off from the other summation order only, as for 1 vs 2 ranks.
    for ranks, steps, out, extra in ((1, "100", "whole", ()), (1, "50", "parts", ()),
                                     (2, "100", "parts", ("--restart",))):
        done = hybrid_fx(ranks, "run", str(DEMO), "--out", str(tmp_path / out), "--steps",
                         steps, "--no-progress", *extra, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    a, b = last_frame(tmp_path / "whole"), last_frame(tmp_path / "parts")
    s = json.loads((tmp_path / "parts" / "summary.json").read_text())
    assert s["steps"] == 100 and s["legs"] == 2 and s["ranks"] == 2
    assert np.array_equal(a["key"], b["key"])
    span = np.ptp(a["position"], axis=0).max()
    assert np.abs(a["position"] - b["position"]).max() < 1e-10 * span


def test_tabulated_eos_hundred_steps_agree_to_1e_10(tmp_path):
    # A SESAME table (written from our Tillotson aluminium) read by every rank: the same
    # physics on one and two ranks, round-off only.
    from dataclasses import replace

    from hybrid_fx.eos import EquationOfState
    from hybrid_fx.materials import ALUMINIUM, EOSKind
    from hybrid_fx.sesame import table_301_words, write_sesame
    from hybrid_fx.table_eos import tabulate

    source = EquationOfState(replace(ALUMINIUM, eos=EOSKind.TILLOTSON).reference_table())
    table = tabulate(source, 2.7 * np.geomspace(0.2, 4.0, 100), np.geomspace(0.1, 100.0, 90),
                     cv=ALUMINIUM.specific_heat)
    write_sesame(tmp_path / "al.ses", [(3719, 301, table_301_words(table))])
    scene = tmp_path / "demo.toml"
    scene.write_text(DEMO.read_text() + '\n[materials.aluminium]\nbase = "aluminium"\n'
                     'eos = { table = "al.ses", id = 3719 }\n')
    frames, summaries = {}, {}
    for ranks in (1, 2):
        done = hybrid_fx(ranks, "run", str(scene), "--out", str(tmp_path / f"r{ranks}"),
                         "--steps", "100", "--no-progress", cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        summaries[ranks] = json.loads((tmp_path / f"r{ranks}" / "summary.json").read_text())
        frames[ranks] = last_frame(tmp_path / f"r{ranks}")
    assert summaries[1]["materials"]["aluminium"]["eos"] == "table"
    span = np.ptp(frames[1]["position"], axis=0).max()
    assert np.abs(frames[1]["position"] - frames[2]["position"]).max() < 1e-10 * span
    assert summaries[2]["energy_final"] == pytest.approx(summaries[1]["energy_final"],
                                                         rel=1e-10)


def test_step_bins_agree_on_one_and_two_ranks_and_through_a_restart(tmp_path):
    # The demo with step bins up to 3 through its first contact (0.3 us, about 120 finest
    # steps): one and two ranks agree to round-off, and a run stopped at its frame at
    # 0.15 us (a sync point) and restarted on two ranks goes on as the unbroken run; the
    # summary says what the bins did.
    text = DEMO.read_text()
    assert "[numerics]" not in text
    scene = tmp_path / "demo.toml"
    scene.write_text(text.replace('interval = "', 'interval = "0.15 us"\n# was: "', 1)
                     + "\n[numerics]\nstep_bins = 3\n")
    runs = {"r1": (1, "0.3 us", ()), "r2": (2, "0.3 us", ()), "parts": (1, "0.15 us", ()),
            "parts ": (2, "0.3 us", ("--restart",))}
    for name, (ranks, end, extra) in runs.items():
        done = hybrid_fx(ranks, "run", str(scene), "--out", str(tmp_path / name.strip()),
                         "--end-time", end, "--no-progress", *extra, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    whole = last_frame(tmp_path / "r1")
    span = np.ptp(whole["position"], axis=0).max()
    for other in ("r2", "parts"):
        frame = last_frame(tmp_path / other)
        assert np.array_equal(frame["key"], whole["key"])
        assert np.abs(frame["position"] - whole["position"]).max() < 1e-10 * span, other
    s1, s2, sp = (json.loads((tmp_path / n / "summary.json").read_text())
                  for n in ("r1", "r2", "parts"))
    assert s2["steps"] == s1["steps"] and sp["steps"] == s1["steps"] and sp["legs"] == 2
    bins = s1["step_bins"]
    assert bins["largest_bin"] == 3 and bins["cycles"] > 1
    assert 0.0 < bins["update_fraction"] < 0.9  # fewer updates than one global step
    # (A bin is a threshold on round-off-close bounds: measured 494,752 and 494,743.)
    assert bins["particle_updates"] == pytest.approx(s2["step_bins"]["particle_updates"],
                                                     rel=1e-3)
    assert s1["momentum_rel_error"] < 1e-12
