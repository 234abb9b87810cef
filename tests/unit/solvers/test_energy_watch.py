"""The verification problems step with the run's energy alarm (solvers.run.energy_watch)."""

import pytest
from mpi4py import MPI

from hybrid_fx.diagnostics import NumericalBlowUp
from hybrid_fx.scene import parse_scene
from hybrid_fx.solvers.run import ALARM_STEPS, energy_watch, set_up
from tests.conftest import plate_scene


def blocks(alarm):
    doc = plate_scene(energy_alarm=alarm)
    doc["bodies"][1]["velocity"]["speed"] = "3 km/s"
    return set_up(MPI.COMM_WORLD, parse_scene(doc))


def test_a_drift_beyond_the_alarm_stops_the_stepping_with_a_diagnosis():
    # Given the two-block collision with an alarm far below its real drift (about 1e-3),
    # When it steps past ALARM_STEPS with the watch, Then it stops there, naming the drift.
    sim = blocks(1e-9)
    watch = energy_watch(sim)
    with pytest.raises(NumericalBlowUp, match=r"total energy drifted by .*energy_alarm = 1e-09"):
        for _ in range(ALARM_STEPS + 1):
            watch(sim.integrator.step())
    assert sim.integrator.steps == ALARM_STEPS


def test_within_the_alarm_or_with_it_off_the_stepping_goes_on():
    for alarm in (0.25, 0.0):
        sim = blocks(alarm)
        watch = energy_watch(sim)
        for _ in range(ALARM_STEPS + 1):
            watch(sim.integrator.step())
        assert sim.integrator.steps == ALARM_STEPS + 1
