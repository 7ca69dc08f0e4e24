"""The robust laws' bounded adaptation (docs/model.md §15, R1-R5).

Neutral parameters fly the paper's eq. 17 / 28 bit for bit; sigma-modification has the fixed
point Gamma* = (|s| - delta) / sigma; projection holds Gamma_hat and W inside their bounds;
the dead zone freezes both laws while |s| < delta; a px4_sitl hover keeps Gamma_hat under
the bound its parameters give.
"""

from dataclasses import replace
import math

import numpy as np
import pytest

from quad_ftc.core.control.attitude import Masmc, MasmcRobust, Nasmc, NasmcRobust, SmcParams
from quad_ftc.core.model.vehicle import load_vehicle
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.runner import run_case
from quad_ftc.core.sim.scenario import case_from_mapping, load_controller, load_flight
from quad_ftc.core.sim.world import load_world

INERTIA = (7.5e-3, 7.5e-3, 1.3e-2)
ZERO = (0.0, 0.0, 0.0)
DT_S = 0.002


def _paper_step(params, gamma, weights, angles, rates):
    """Step the paper's eq. 12-17, 23-28 as they stood before the robust rows (roll axis).

    The same operations in the same order: the robust law with neutral values must give
    these floats exactly.
    """
    e, e_dot = angles[0], rates[0]
    s = e_dot + params.c[0] * e
    estimate = 0.0
    weight_rate = DT_S * params.alpha1[0] * s
    for k, (c, b) in enumerate(zip(params.rbf_centres, params.rbf_widths)):
        v = math.exp(-((e - c) * (e - c) + (e_dot - c) * (e_dot - c)) * (1.0 / (2.0 * b * b)))
        estimate += weights[k] * v
        weights[k] += weight_rate * v
    accel = -params.c[0] * e_dot - estimate - gamma * max(-1.0, min(1.0, s)) \
        - params.beta[0] * s
    return accel * INERTIA[0], gamma + DT_S * params.alpha2[0] * abs(s)


@pytest.mark.parametrize('paper, robust', [(Nasmc, NasmcRobust), (Masmc, MasmcRobust)])
def test_neutral_robust_parameters_are_the_paper_law_to_the_bit(paper, robust):
    rng = np.random.default_rng(23)
    laws = [paper(SmcParams(), INERTIA, DT_S), robust(SmcParams(), INERTIA, DT_S)]
    gamma, weights = 0.0, [0.0] * len(SmcParams.rbf_centres)
    for _ in range(400):
        angles, rates = tuple(rng.normal(0.0, 0.05, 3)), tuple(rng.normal(0.0, 0.3, 3))
        torques = [law.step(angles, rates, ZERO, ZERO, ZERO, ZERO).copy() for law in laws]
        assert np.array_equal(torques[0], torques[1])
        assert np.array_equal(laws[0].telemetry, laws[1].telemetry)
        assert np.array_equal(laws[0].weights, laws[1].weights)
        if paper is Masmc:
            roll, gamma = _paper_step(SmcParams(), gamma, weights, angles, rates)
            assert torques[0][0] == roll and laws[0].switching_gain[0] == gamma
            assert laws[0].weights[0].tolist() == weights
    assert laws[0].switching_gain.max() > 1.0   # the flight did adapt


def _hold(law, s, steps):
    """Step ``law`` with a constant surface s (e = 0, e' = s on every axis)."""
    for _ in range(steps):
        law.step(ZERO, (s, s, s), ZERO, ZERO, ZERO, ZERO)


def test_sigma_modification_settles_at_its_fixed_point():
    # Gamma' = alpha2 (|s| - delta - sigma Gamma): Gamma* = (|s| - delta) / sigma, reached
    # with time constant 1 / (alpha2 sigma) = 0.67 s; 4000 steps = 8 s, 12 time constants.
    sigma, delta, s = 0.01, 0.02, 0.3
    law = NasmcRobust(SmcParams(switching_leakage_sigma=(sigma,) * 3,
                                adaptation_dead_zone_rad_s=(delta,) * 3), INERTIA, DT_S)
    _hold(law, s, 4000)
    assert law.switching_gain == pytest.approx([(s - delta) / sigma] * 3, rel=1e-5)
    _hold(law, -s, 500)   # |s|: the same fixed point whatever the sign
    assert law.switching_gain == pytest.approx([(s - delta) / sigma] * 3, rel=1e-5)


def test_projection_holds_gamma_hat_and_the_weights_inside_their_bounds():
    gamma_max, w_max = 5.0, 0.5
    law = MasmcRobust(SmcParams(switching_gain_max=(gamma_max,) * 3,
                                network_weight_max=(w_max,) * 3), INERTIA, DT_S)
    # Unbounded, 0.5 s of s = 0.4 would give Gamma = 0.5 * 150 * 0.4 = 30, W_k up to 10.
    _hold(law, 0.4, 250)
    assert np.all(law.switching_gain == gamma_max)
    assert np.abs(law.weights).max() == w_max
    _hold(law, -0.4, 250)   # a negative s drives the weights to the other bound
    assert law.weights.min() == -w_max


def test_inside_the_dead_zone_neither_law_adapts():
    delta = 0.05
    law = MasmcRobust(SmcParams(adaptation_dead_zone_rad_s=(delta,) * 3,
                                switching_gain_initial=(2.0,) * 3), INERTIA, DT_S)
    for s in (0.049, -0.049, 0.0, 0.03):
        _hold(law, s, 50)
    assert law.switching_gain.tolist() == [2.0] * 3 and not law.weights.any()
    _hold(law, 0.08, 1)   # outside: eq. 17 on |s| - delta
    assert law.switching_gain == pytest.approx([2.0 + DT_S * 150.0 * (0.08 - delta)] * 3)


@pytest.mark.parametrize('law', ['nasmc_robust', 'masmc_robust'])
def test_a_px4_sitl_hover_keeps_gamma_hat_under_its_parameters_bound(law):
    # sigma-modification bounds Gamma by the largest (|s| - delta) / sigma it saw
    # (Gamma_{k+1} is a convex combination of Gamma_k and (|s_k| - delta) / sigma); noise
    # alone (the s floor about 0.02-0.05 rad/s) keeps it under Gamma_max.
    controller = load_controller(law)
    params = controller.params
    vehicle, flight, world = load_vehicle(), load_flight(), load_world('px4_sitl')
    hover = case_from_mapping({
        'name': 'hover', 'duration_s': 60.0,
        'reference': {'kind': 'waypoints', 'waypoints': [[0.0, 0.0, 0.0, 1.0]]},
        'initial_state': {'position_m': [0.0, 0.0, 1.0]}, 'faults': []}, '<hover>')
    for seed in (1, 2):
        log, wall_s = run_case(hover, controller, flight, vehicle, world=world, entropy=(seed,))
        card = scorecard(log, vehicle, 'hover', law, wall_s,
                         has_network=controller.uses_network)
        assert card['outcome'] == 'no_fault' and log.t_s[-1] == pytest.approx(60.0, abs=0.01)
        excess = np.maximum(np.abs(log.surface) - np.array(params.adaptation_dead_zone_rad_s),
                            0.0)
        bound = excess.max(axis=0) / np.array(params.switching_leakage_sigma)
        assert np.all(log.switching_gain <= bound * (1.0 + 1e-9))
        # The plateau is R2's, not the projection's: Gamma_hat low-passes |s_D| / sigma with
        # time constant 1 / (alpha2 sigma) (1.7-3.3 s), so over the last 20 s their means
        # agree (to the noise of a 20 s mean) and stay under Gamma_max.
        n = len(log.t_s)
        tail = slice(2 * n // 3, n)
        plateau = log.switching_gain[tail].mean(axis=0)
        assert plateau == pytest.approx(excess[tail].mean(axis=0) /
                                        np.array(params.switching_leakage_sigma), rel=0.2)
        assert np.all(log.switching_gain < np.array(params.switching_gain_max))
        # Not a ramp: the last 20 s reach no higher than 1.5x the first 30 s's.
        assert log.switching_gain[tail].max() < 1.5 * log.switching_gain[:n // 2].max()


def test_the_paper_law_refuses_robust_terms():
    with pytest.raises(ValueError, match="paper's law"):
        Masmc(replace(SmcParams(), switching_leakage_sigma=(0.01,) * 3), INERTIA, DT_S)
