"""All-hex gmsh bodies distributed as DOLFINx meshes, and the hexahedron measures.

Runs serially and under ``mpirun -n 2``: every mesh is built collectively on COMM_WORLD,
owned quantities are summed with allreduce before any assertion, and no rank count is
assumed.
"""

import functools
import itertools
import math

import dolfinx_solver  # noqa: F401  # isort: skip - must load MPI before the dolfinx bindings

import gmsh
import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.geometry.bodies import plate, sphere
from hybrid_fx.geometry.mesh import (
    DOLFINX_FROM_GMSH_HEX,
    build_mesh,
    cell_corners,
    hex_volumes,
    min_scaled_jacobian,
)

COMM = MPI.COMM_WORLD
UNIT_CUBE = np.array([[(k >> d) & 1 for d in range(3)] for k in range(8)], dtype=float)


def _global_volume(mesh, cells=None):
    corners = cell_corners(mesh)
    if cells is not None:
        corners = corners[cells]
    return COMM.allreduce(float(hex_volumes(corners).sum()))


def _global_min_sj(mesh):
    return COMM.allreduce(min_scaled_jacobian(cell_corners(mesh)), op=MPI.MIN)


def _global_extent(mesh, direction):
    s = mesh.geometry.x @ np.asarray(direction, dtype=float)
    lo = COMM.allreduce(float(s.min()), op=MPI.MIN)
    hi = COMM.allreduce(float(s.max()), op=MPI.MAX)
    return lo, hi


def _num_cells(mesh):
    return mesh.topology.index_map(3).size_global


def _owned_cells_with_tag(mesh, tags, value):
    num_owned = mesh.topology.index_map(3).size_local
    cells = tags.indices[tags.values == value]
    return cells[cells < num_owned]


# ---------------------------------------------------------------- plate


PLATE = dict(thickness=0.127, size=(2.0, 3.0), cells_through=3, lateral_cell_size=0.25)
PLATE_CELLS = 3 * 8 * 12  # round(2 / 0.25) x round(3 / 0.25) x cells_through
TILT = math.radians(30.0)
TILTED_NORMAL = (0.0, math.sin(TILT), math.cos(TILT))


@pytest.fixture(scope="module")
def flat_plate():
    builder = functools.partial(
        plate, center=(0.5, -1.0, 2.0), normal=(0.0, 0.0, 1.0), in_plane_x=None, **PLATE
    )
    return build_mesh(COMM, [builder])


def test_plate_has_structured_cell_count_and_exact_volume(flat_plate):
    # Given a 0.127 x 2 x 3 plate with 3 cells through and 0.25 lateral cells
    mesh, tags = flat_plate
    # When its owned hexahedra volumes are summed over all ranks
    volume = _global_volume(mesh)
    # Then it has 3 * 8 * 12 hexahedra, all tagged as body 0, filling the slab exactly
    tagged = COMM.allreduce(len(_owned_cells_with_tag(mesh, tags, 1)))
    assert mesh.topology.cell_name() == "hexahedron"
    assert _num_cells(mesh) == PLATE_CELLS
    assert tagged == PLATE_CELLS
    assert volume == pytest.approx(0.127 * 2.0 * 3.0, rel=1e-12)


def test_plate_cells_are_right_handed_boxes(flat_plate):
    # Given the flat plate, whose cells are rectangular boxes
    mesh, _ = flat_plate
    # When the scaled Jacobian is taken with the DOLFINx corner order
    sj = _global_min_sj(mesh)
    # Then every corner is a right-handed right angle (a wrong vertex order or an inverted
    # cell would give 0 or -1)
    assert sj == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("in_plane_x", [None, (1.0, 0.0, 0.0)])
def test_tilted_plate_spans_its_thickness_along_the_normal(in_plane_x):
    # Given a plate whose normal is tilted 30 degrees from z about x
    center = (0.1, 0.2, -0.3)
    builder = functools.partial(
        plate, center=center, normal=TILTED_NORMAL, in_plane_x=in_plane_x, **PLATE
    )
    # When it is meshed
    mesh, _ = build_mesh(COMM, [builder])
    # Then its extent along the normal is the thickness, centred on the centre
    lo, hi = _global_extent(mesh, TILTED_NORMAL)
    volume = _global_volume(mesh)
    x_lo, x_hi = _global_extent(mesh, (1.0, 0.0, 0.0))
    y_axis = np.cross(TILTED_NORMAL, (1.0, 0.0, 0.0))
    y_lo, y_hi = _global_extent(mesh, y_axis)
    assert hi - lo == pytest.approx(0.127, rel=1e-12)
    assert 0.5 * (hi + lo) == pytest.approx(np.dot(center, TILTED_NORMAL), abs=1e-12)
    assert volume == pytest.approx(0.127 * 2.0 * 3.0, rel=1e-12)
    if in_plane_x is not None:
        # and size[0] lies along in_plane_x, size[1] along normal x in_plane_x
        assert x_hi - x_lo == pytest.approx(2.0, rel=1e-12)
        assert y_hi - y_lo == pytest.approx(3.0, rel=1e-12)


# ---------------------------------------------------------------- sphere


RADIUS = 0.25
SPHERE_CENTER = (0.1, -0.2, 0.3)
SPHERE_VOLUME = 4.0 / 3.0 * math.pi * RADIUS**3


def _sphere_builder(n, returned=None):
    def build():
        volumes = sphere(radius=RADIUS, center=SPHERE_CENTER, cells_per_block_edge=n)
        if returned is not None:
            returned.extend(volumes)
        return volumes

    return build


@pytest.fixture(scope="module")
def scaled_sphere():
    returned = []
    mesh, tags = build_mesh(COMM, [_sphere_builder(4, returned)], scale_to_volume=[SPHERE_VOLUME])
    # The builder only runs on rank 0.
    return mesh, tags, COMM.bcast(len(returned), root=0)


def test_scaled_sphere_has_the_analytic_volume(scaled_sphere):
    # Given a radius 0.25 sphere with 4 cells per block edge, scaled to 4/3 pi r^3
    mesh, _, num_volumes = scaled_sphere
    # When its hexahedra volumes are summed
    volume = _global_volume(mesh)
    # Then they add up to the analytic volume, from 7 blocks of 4^3 cells
    assert num_volumes == 7
    assert _num_cells(mesh) == 7 * 4**3
    assert volume == pytest.approx(SPHERE_VOLUME, rel=1e-10)


def test_scaled_sphere_is_scaled_about_its_centre(scaled_sphere):
    # Given the scaled sphere, whose nodes are symmetric about the (off-origin) centre
    mesh, _, _ = scaled_sphere
    owned = mesh.geometry.x[: mesh.geometry.index_map().size_local]
    # When the owned nodes are averaged over all ranks and their distance to it measured
    total = COMM.allreduce(owned.sum(axis=0))
    count = COMM.allreduce(len(owned))
    local_far = np.linalg.norm(mesh.geometry.x - SPHERE_CENTER, axis=1).max()
    farthest = COMM.allreduce(float(local_far), op=MPI.MAX)
    # Then the centre has not moved and the slightly inflated surface stays near the radius
    np.testing.assert_allclose(total / count, SPHERE_CENTER, atol=1e-12)
    assert RADIUS < farthest <= 1.05 * RADIUS


def test_scaled_sphere_cells_are_well_shaped(scaled_sphere):
    # Given the scaled sphere
    mesh, _, _ = scaled_sphere
    # When its worst corner is measured
    sj = _global_min_sj(mesh)
    # Then it is the cube-corner / radial-edge angle, 1 / sqrt(3) ~ 0.577
    assert sj > 0.3
    assert sj == pytest.approx(1.0 / math.sqrt(3.0), abs=1e-6)


@pytest.mark.parametrize("n", [6, 8])
def test_unscaled_sphere_is_less_than_five_percent_short(n):
    # Given an unscaled sphere with n cells per block edge
    mesh, _ = build_mesh(COMM, [_sphere_builder(n)])
    # When its volume is compared with the analytic one
    deficit = 1.0 - _global_volume(mesh) / SPHERE_VOLUME
    # Then the bilinear chords of the sphere make it short, but by less than 5 %
    lo, hi = _global_extent(mesh, (1.0, 0.0, 0.0))
    assert 0.0 < deficit < 0.05
    # (the surface nodes themselves lie on the sphere, so the x extent is the diameter)
    assert hi - lo == pytest.approx(2.0 * RADIUS, rel=1e-12)


# ---------------------------------------------------------------- several bodies


def test_plate_and_sphere_are_tagged_per_body():
    # Given a 0.2 x 1 x 1 plate and a sphere above it, the sphere scaled to its volume
    slab = functools.partial(
        plate,
        thickness=0.2,
        size=(1.0, 1.0),
        center=(0.0, 0.0, 0.0),
        normal=(0.0, 0.0, 1.0),
        in_plane_x=(1.0, 0.0, 0.0),
        cells_through=2,
        lateral_cell_size=0.25,
    )
    # When both are meshed together
    mesh, tags = build_mesh(COMM, [slab, _sphere_builder(4)], scale_to_volume=[None, SPHERE_VOLUME])
    # Then cells carry tag 1 (plate) or 2 (sphere) with each body's cells and volume
    plate_cells = _owned_cells_with_tag(mesh, tags, 1)
    sphere_cells = _owned_cells_with_tag(mesh, tags, 2)
    counts = COMM.allreduce(np.array([len(plate_cells), len(sphere_cells)]))
    plate_volume = _global_volume(mesh, plate_cells)
    sphere_volume = _global_volume(mesh, sphere_cells)
    values = set().union(*COMM.allgather(set(np.unique(tags.values).tolist())))
    assert values == {1, 2}
    assert counts.tolist() == [2 * 4 * 4, 7 * 4**3]
    assert _num_cells(mesh) == counts.sum()
    assert plate_volume == pytest.approx(0.2, rel=1e-12)
    assert sphere_volume == pytest.approx(SPHERE_VOLUME, rel=1e-10)


def _tetrahedral_box():
    # An extrusion without layers is meshed unstructured: triangles, then tetrahedra.
    point = gmsh.model.geo.addPoint(0.0, 0.0, 5.0)
    line = gmsh.model.geo.extrude([(0, point)], 1.0, 0.0, 0.0)[1]
    surface = gmsh.model.geo.extrude([line], 0.0, 1.0, 0.0)[1]
    volume = gmsh.model.geo.extrude([surface], 0.0, 0.0, 1.0)[1]
    return [volume[1]]


def test_non_hex_body_is_rejected_on_every_rank():
    # Given a plate and a body that gmsh meshes with tetrahedra
    slab = functools.partial(
        plate, center=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), in_plane_x=None, **PLATE
    )
    # When they are meshed, then every rank raises a ValueError naming body 1
    with pytest.raises(ValueError, match="body 1"):
        build_mesh(COMM, [slab, _tetrahedral_box])
    # and the gmsh session was closed, so the next build can start one
    assert not gmsh.isInitialized()


def test_scale_to_volume_must_match_the_bodies():
    # Given one builder but two target volumes, when meshing, then it is refused
    with pytest.raises(ValueError, match="2 scale_to_volume entries for 1 bodies"):
        build_mesh(COMM, [_sphere_builder(2)], scale_to_volume=[1.0, 2.0])


# ---------------------------------------------------------------- hexahedron measures


def test_affine_hex_volume_is_the_determinant():
    # Given the unit cube stretched by (2, 3, 4), sheared and moved
    a = np.array([[1.0, 0.4, -0.3], [0.0, 1.0, 0.7], [0.2, 0.0, 1.0]]) @ np.diag([2.0, 3.0, 4.0])
    x = UNIT_CUBE @ a.T + np.array([1.0, -2.0, 3.0])
    mirrored = x * np.array([-1.0, 1.0, 1.0])
    # When its volume is taken
    volumes = hex_volumes(np.stack([x, mirrored]))
    # Then it is det A, with the sign flipped for the mirror image (inverted cell)
    det = np.linalg.det(a)
    assert det > 0.0
    np.testing.assert_allclose(volumes, [det, -det], rtol=1e-13)


def test_frustum_volume_matches_the_pyramid_formula():
    # Given a hexahedron with planar faces: a frustum of a square pyramid, base 1 x 1 at z = 0,
    # top 0.5 x 0.5 at z = 1 (not an affine image of a cube)
    x = UNIT_CUBE.copy()
    x[4:, :2] *= 0.5
    # When its trilinear volume is taken
    volume = hex_volumes(x[None])[0]
    # Then it is the frustum's h / 3 (A1 + A2 + sqrt(A1 A2))
    assert volume == pytest.approx((1.0 + 0.25 + 0.5) / 3.0, rel=1e-13)


def _trilinear(corners, xi):
    weights = np.ones((len(xi), 8))
    for k, d in itertools.product(range(8), range(3)):
        weights[:, k] *= xi[:, d] if (k >> d) & 1 else 1.0 - xi[:, d]
    return weights @ corners


def _kuhn_tet_volume(corners, m):
    # Piecewise-linear interpolation of the trilinear map on an m^3 grid, each sub-cube split
    # into the 6 Kuhn tetrahedra around its 0-7 diagonal (conforming between sub-cubes).
    g = np.linspace(0.0, 1.0, m + 1)
    xi = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    p = _trilinear(corners, xi).reshape(m + 1, m + 1, m + 1, 3)

    def vertex(k):
        i, j, h = k & 1, (k >> 1) & 1, (k >> 2) & 1
        return p[i : i + m, j : j + m, h : h + m]

    total = 0.0
    for perm in itertools.permutations((1, 2, 4)):
        a, b = perm[0], perm[0] | perm[1]
        edges = np.stack([vertex(a) - vertex(0), vertex(b) - vertex(0), vertex(7) - vertex(0)])
        parity = np.linalg.det(np.eye(3)[[int(math.log2(q)) for q in perm]])
        total += parity * np.linalg.det(np.moveaxis(edges, 0, -2)).sum() / 6.0
    return total


def test_twisted_hex_volume_matches_a_fine_tetrahedral_integration():
    # Given a hexahedron with warped faces: top face turned 30 degrees and lifted unevenly
    x = UNIT_CUBE.copy()
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    x[4:, :2] = (x[4:, :2] - 0.5) @ np.array([[c, s], [-s, c]]) + 0.5
    x[4:, 2] += np.array([0.0, 0.3, -0.2, 0.1])
    x[1] += (0.3, 0.0, 0.1)
    # When compared with tetrahedral integrations at two resolutions, Richardson-extrapolated
    coarse, fine = _kuhn_tet_volume(x, 16), _kuhn_tet_volume(x, 32)
    reference = (4.0 * fine - coarse) / 3.0
    volume = hex_volumes(x[None])[0]
    # Then the Gauss volume agrees (and the case is not one an affine formula would pass)
    assert volume == pytest.approx(reference, rel=1e-11)
    assert abs(volume - abs(np.linalg.det(x[[1, 2, 4]] - x[0]))) > 1e-2


def test_gmsh_corner_order_is_not_dolfinx_order():
    # Given the unit cube listed in gmsh order (counter-clockwise faces)
    gmsh_order = UNIT_CUBE[list(DOLFINX_FROM_GMSH_HEX)]
    # When measured as if it were DOLFINx order, and after permuting it back
    wrong = hex_volumes(gmsh_order[None])[0]
    right = hex_volumes(gmsh_order[list(DOLFINX_FROM_GMSH_HEX)][None])[0]
    # Then only the permuted cube is the unit cube
    assert right == pytest.approx(1.0, rel=1e-14)
    assert abs(wrong - 1.0) > 0.5
    assert min_scaled_jacobian(gmsh_order[None]) < 0.5


def test_scaled_jacobian_of_a_sheared_cube():
    # Given the unit cube sheared by x += s y, and no cells at all
    s = 0.75
    sheared = UNIT_CUBE @ np.array([[1.0, s, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).T
    # When the scaled Jacobian is taken, then it is 1 / sqrt(1 + s^2) and +inf for no cells
    assert min_scaled_jacobian(UNIT_CUBE[None]) == pytest.approx(1.0, abs=1e-14)
    assert min_scaled_jacobian(sheared[None]) == pytest.approx(1.0 / math.sqrt(1.0 + s**2))
    assert min_scaled_jacobian(np.empty((0, 8, 3))) == math.inf
