"""The XDMF/HDF5 series reads back in meshio, h5py and VTK; folders are never reused silently."""

import json

import h5py
import meshio
import numpy as np
import pytest

from hybrid_fx.output import OutputError, prepare_folder
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import run
from tests.conftest import plate_scene


@pytest.fixture
def short_run(comm, shared_tmp):
    doc = plate_scene()
    doc["scene"]["end_time"] = 0.2
    doc["output"] = {"interval": 0.1}
    out = shared_tmp / "run"
    summary = run(comm, parse_scene(doc), out, progress=False)
    return out, summary


def test_summary_has_the_promised_fields(short_run, comm):
    out, summary = short_run
    on_disk = json.loads((out / "summary.json").read_text())
    for key in ("particles", "ranks", "steps", "sim_time_us", "wall_s", "particle_steps_per_s",
                "energy_initial", "energy_final", "energy_rel_error", "momentum_rel_error",
                "mass_rel_error", "active_terms", "halo_particles"):
        assert key in on_disk
    assert on_disk["ranks"] == comm.size
    assert on_disk["sim_time_us"] == pytest.approx(0.2)
    assert on_disk["mass_rel_error"] == 0.0
    assert any("hex shear" in t for t in on_disk["active_terms"])  # aluminium has strength
    assert on_disk["elements"] > 0 and on_disk["failed_elements"] == 0
    assert (out / "particles_final.png").stat().st_size > 10_000


def test_xdmf_series_reads_back(short_run, comm):
    out, summary = short_run
    if comm.rank != 0:
        return
    with meshio.xdmf.TimeSeriesReader(out / "particles.xdmf") as reader:
        points, cells = reader.read_points_cells()
        assert points.shape == (summary["particles"], 3)
        times = []
        for k in range(reader.num_steps):
            t, point_data, _ = reader.read_data(k)
            times.append(t)
            assert point_data["density"].shape == (summary["particles"],)
            assert np.all(point_data["density"] >= 2.7)
    assert times == pytest.approx([0.0, 0.1, 0.2])
    with h5py.File(out / "particles.h5") as f:
        x0, x2 = f["step_0/position"][()], f["step_2/position"][()]
        v2 = f["step_2/velocity"][()]
        assert np.array_equal(np.sort(f["step_0/key"][()]), f["step_0/key"][()])
    assert not np.allclose(x0, x2)  # particles move: geometry is written per frame
    assert v2.shape == (summary["particles"], 3)


def test_vtk_reads_the_temporal_collection(short_run, comm):
    out, summary = short_run
    if comm.rank != 0:
        return
    import pyvista as pv

    reader = pv.get_reader(str(out / "particles.xdmf"))
    assert len(reader.time_values) == 3
    reader.set_active_time_value(reader.time_values[-1])
    grid = reader.read()
    grid = grid if not isinstance(grid, pv.MultiBlock) else grid[0]
    assert grid.n_points == summary["particles"]
    assert "pressure" in grid.point_data


def test_existing_output_folder_is_not_overwritten(comm, shared_tmp):
    folder = shared_tmp / "taken"
    if comm.rank == 0:
        folder.mkdir()
        (folder / "keep.txt").write_text("precious")
    comm.Barrier()
    with pytest.raises(OutputError, match="exists and is not empty"):
        prepare_folder(comm, folder, overwrite=False)
    assert (folder / "keep.txt").read_text() == "precious"


def test_a_scene_without_strength_builds_no_element_terms(comm, shared_tmp):
    # Given a material with no shear modulus, Then no element is built, the log's active
    # terms say so, and the summary counts no elements.
    doc = plate_scene()
    doc["scene"]["end_time"] = 0.05
    doc["materials"] = {"fluid_al": {"base": "aluminium", "shear_modulus": 0.0}}
    for body in doc["bodies"]:
        body["material"] = "fluid_al"
    summary = run(comm, parse_scene(doc), shared_tmp / "hydro", progress=False)
    assert summary["elements"] == 0
    assert not any("shear" in t or "tension" in t for t in summary["active_terms"])


def test_element_series_holds_intact_hexes_with_damage_fields(short_run, comm):
    out, summary = short_run
    if comm.rank != 0:
        return
    with meshio.xdmf.TimeSeriesReader(out / "elements.xdmf") as reader:
        points, cells = reader.read_points_cells()
        assert cells[0].type == "hexahedron"
        n = cells[0].data.shape[0]
        assert n == summary["elements"] - summary["failed_elements"]
        _, _, cell_data = reader.read_data(reader.num_steps - 1)
    for name in ("d", "D", "plastic_strain", "temperature"):
        assert cell_data[name][0].shape[0] == n  # one value per intact hex, last frame too
    # hexes are not inverted: VTK order gives positive volumes for the first frame
    import pyvista as pv

    grid = pv.UnstructuredGrid({pv.CellType.HEXAHEDRON: cells[0].data}, points)
    assert np.all(grid.compute_cell_sizes()["Volume"] > 0)
    assert (out / "elements_final.png").stat().st_size > 5_000
