"""Elastic wave speeds of the hybrid model: uniaxial strain and a slender bar (issue 3).

A velocity step inside one aluminium body (the upper half set moving at 20 m/s towards the
lower half: a Riemann problem with no gap to close) launches an elastic compression wave; its
speed is the distance between two planes over the difference of the times at which their mean
particle velocity passes half the plateau (V/4). Linear viscosity off: the pulse is elastic and
the quadratic term is negligible at this amplitude; with c_l = 0.5 the front spreads over more
than the plane spacing at these resolutions.
"""

import numpy as np
import pytest
from mpi4py import MPI

from hybrid_fx.materials import ALUMINIUM
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import set_up

V = 0.002  # 20 m/s, elastic: the uniaxial yield point is ~120 m/s here
K, G, RHO = ALUMINIUM.bulk_modulus, ALUMINIUM.shear_modulus, ALUMINIUM.density


def front_speed(*, cell, thickness, size, planes, column, c_expected):
    comm = MPI.COMM_WORLD
    doc = {"scene": {"end_time": 1.0}, "resolution": {"cell_size": cell},
           "numerics": {"viscosity_linear": 0.0},
           "bodies": [{"type": "plate", "material": "aluminium", "thickness": thickness,
                       "size": [size, size], "center": [0, 0, 0]}]}
    sim = set_up(comm, parse_scene(doc))
    integ, ps = sim.integrator, sim.model.particles
    y = integ.state()
    upper = ps.x[:, 2] > 0.0
    y[upper, 5] = -V * ps.mass[upper]
    integ.x.getArray()[:] = y.ravel()
    near = [(np.abs(ps.x[:, 2] - p) < 0.3 * cell) & (np.abs(ps.x[:, 0]) < column)
            & (np.abs(ps.x[:, 1]) < column) for p in planes]
    times, means = [], [[], []]
    while integ.time < (abs(planes[1]) + 0.15) / c_expected:
        integ.step()
        v = -integ.state()[:, 5] / ps.mass
        times.append(integ.time)
        for k, sel in enumerate(near):
            total = comm.allreduce(float(v[sel].sum()))
            count = comm.allreduce(int(sel.sum()))
            means[k].append(total / count)
    t = np.array(times)
    arrivals = []
    for m in means:
        m = np.array(m)
        k = int(np.argmax(m > V / 4))
        assert k > 0, "the wave never reached the plane"
        arrivals.append(t[k - 1] + (V / 4 - m[k - 1]) * (t[k] - t[k - 1]) / (m[k] - m[k - 1]))
    return (planes[0] - planes[1]) / (arrivals[1] - arrivals[0])


def test_uniaxial_strain_wave_travels_at_the_longitudinal_speed():
    # 0.5 mm cells, 1.6 cm wide: the central column (|x|, |y| < 1.5 mm) stays in uniaxial
    # strain until the lateral release arrives, after the wave has passed both planes.
    expected = np.sqrt((K + 4 / 3 * G) / RHO)  # 6.51 km/s; particles alone give sqrt(K/rho)
    c = front_speed(cell=0.05, thickness=1.2, size=1.6, planes=(-0.15, -0.45), column=0.15,
                    c_expected=expected)
    assert c == pytest.approx(expected, rel=0.03)


def test_slender_bar_wave_travels_at_sqrt_e_over_rho():
    # A 2 mm square bar, 5 cm long, 0.5 mm cells; planes 8 and 23 mm from the step, far enough
    # (4+ diameters) for the bar wave to form. Measured -1.25%.
    young = 9 * K * G / (3 * K + G)
    expected = np.sqrt(young / RHO)  # 5.20 km/s
    c = front_speed(cell=0.05, thickness=5.0, size=0.2, planes=(-0.8, -2.3), column=1.0,
                    c_expected=expected)
    assert c == pytest.approx(expected, rel=0.03)
