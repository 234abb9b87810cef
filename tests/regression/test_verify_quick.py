"""``hybrid-fx verify --quick``: the errors stay under stated bounds, the order above a floor.

Measured (1 rank, this commit) next to each bound. Runs serially and under mpirun -n 2 (every
problem is collective; rank 0 writes the report).
"""

import json

import pytest
from mpi4py import MPI

from hybrid_fx.verification.convergence import observed_order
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


def test_deformation_gradient_density_removes_the_kernels_uniaxial_error(report):
    # Planar Al-Al impact at 5 km/s, 0.5 mm cells. The eq 4 kernel reads low under uniaxial
    # strain (DESIGN.md section 5), so the shocked pressure is low; rho0 / det F is exact
    # there. Measured (1 rank): kernel P -13.6%, particle density -4.0%, Us +21%;
    # deformation gradient P -3.0%, density -1.7%, lattice density -1.4%, Us +4.8%.
    _, results = report
    (kernel,) = _samples(results, "planar_5kms", "kernel")
    (grad,) = _samples(results, "planar_5kms", "deformation_gradient")
    assert abs(grad["errors"]["pressure"]) < 0.05
    assert abs(grad["errors"]["density"]) < 0.03
    assert abs(grad["errors"]["lattice_density"]) < 0.03
    assert abs(grad["errors"]["shock_speed"]) < 0.08
    assert kernel["errors"]["pressure"] < -0.08  # the method's own error, still there
    assert abs(grad["errors"]["pressure"]) < abs(kernel["errors"]["pressure"]) / 3


def test_elastic_wave_speed_and_stress_jump_converge(report):
    _, results = report
    coarse, fine = _samples(results, "elastic_uniaxial")
    # measured: speed +4.9% at 0.7 mm, +0.3% at 0.5 mm; stress jump -3.8%, +0.5%
    assert abs(fine["errors"]["speed"]) < 0.02
    assert abs(fine["errors"]["stress_jump"]) < 0.03
    order = observed_order([coarse["cell_size"], fine["cell_size"]],
                           [coarse["errors"]["speed"], fine["errors"]["speed"]])
    assert order > 1.0  # measured 8.3 (two points; the floor allows for their noise)


def test_uniform_compression_reads_the_eos_exactly(report):
    _, results = report
    assert {s["variant"] for s in _samples(results, "compression")} == {
        "kernel", "deformation_gradient"}
    for s in _samples(results, "compression"):
        # measured 2e-15 (density), 9e-14 (pressure), 3e-15 (temperature), both densities
        assert max(abs(v) for v in s["errors"].values()) < 1e-11


def test_closed_system_keeps_momentum_and_rk4_beats_rk2_on_energy(report):
    _, results = report
    for s in _samples(results, "closed_system"):
        assert abs(s["errors"]["momentum"]) < 1e-12  # measured 7e-15
    rk2 = [abs(s["errors"]["energy"]) for s in _samples(results, "closed_system", "2a")]
    rk4 = [abs(s["errors"]["energy"]) for s in _samples(results, "closed_system", "4")]
    assert max(rk2) < 1e-2  # measured 5.5e-3, 6.3e-3
    assert max(rk4) < 2.5e-3  # measured 1.2e-3, 1.1e-3
    assert all(b < a / 3 for a, b in zip(rk2, rk4, strict=True))  # measured 4.7x, 5.7x
