"""Shared fixtures: offline flights of the four cases, run once per session."""

import functools
import os

import pytest

from quad_ftc.core.metrics import scorecard
from quad_ftc.core.runner import run_case
from quad_ftc.core.scenario import load_case, load_controller, load_flight
from quad_ftc.core.vehicle import load_vehicle


@functools.lru_cache(maxsize=None)
def offline_flight(case_name, controller_name):
    """(FlightLog, scorecard) of one offline flight, computed once per test session."""
    vehicle = load_vehicle()
    controller = load_controller(controller_name)
    log, wall_s = run_case(load_case(case_name), controller, load_flight(), vehicle)
    card = scorecard(log, vehicle, case_name, controller.law, wall_s,
                     has_network=controller.law == 'masmc')
    return log, card


@pytest.fixture(scope='session')
def vehicle():
    """Load the default vehicle."""
    return load_vehicle()


_DOMAINS = iter(range(20 + os.getpid() % 30, 90))


@pytest.fixture
def domain_id(monkeypatch):
    """Give the test a ROS_DOMAIN_ID of its own and LOCALHOST discovery (this process too)."""
    domain = next(_DOMAINS)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain
