"""Trajectory generation: profiles within the limits, lateral motion tied to distance travelled, the
Frenet frame round trip, the cost on trajectories with known kinematics, and the posterior."""

from __future__ import annotations

import numpy as np
import pytest

from core.labels.config import LabelConfig
from core.labels.lane_geometry import lane_geometry
from core.maps.index import MapIndex
from core.sim import demo_map
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import APOLLO_DEFAULT, CostWeights, sub_costs
from core.trajectory.generate import Intention, ObstacleState, candidates, generate
from core.trajectory.intentions import exit_intentions, lane_sequence_intentions, search_lane_sequences
from core.trajectory.profiles import lateral, longitudinal, times
from core.trajectory.reference import polyline_reference, route_to_exit, straight_reference

CFG = GenerationConfig()


@pytest.fixture(scope="module")
def geom():
    return lane_geometry(MapIndex(demo_map()))


def test_longitudinal_profiles_reach_their_end_speed_and_respect_the_limits():
    lon = longitudinal(10.0, 0.5, CFG)
    v = np.diff(lon.s, axis=1) / CFG.step_s
    assert lon.s.shape == (len(CFG.end_times_s) * len(CFG.mean_accels_mps2), CFG.steps + 1)
    assert np.allclose(v[:, -1], lon.end_speed_mps, atol=1e-6)
    feasible_a = np.diff(v[lon.feasible], axis=1) / CFG.step_s
    assert feasible_a.max() <= CFG.max_accel_mps2 + 0.05 and feasible_a.min() >= -CFG.max_decel_mps2 - 0.05
    # Hard braking from a high speed within 1 s breaks the jerk bound: infeasible, not silently kept.
    assert not lon.feasible.all()


def test_a_braking_profile_stops_and_never_reverses():
    lon = longitudinal(2.0, -1.0, CFG)
    assert (np.diff(lon.s, axis=1) >= -1e-9).all()
    assert np.isclose(lon.s[:, -1].min(), lon.s[:, -5].min())  # the slowest one is standing still


def test_a_state_outside_the_limits_keeps_its_least_bad_profile():
    lon = longitudinal(30.0, -20.0, CFG)
    assert lon.feasible.sum() == 1


def test_lateral_profiles_settle_on_the_centre_line_and_a_stopped_car_does_not_slide():
    s_moving = np.array([np.arange(CFG.steps + 1) * CFG.step_s * 10.0])
    lat = lateral(np.array([1.5]), np.array([0.0]), s_moving, 10.0, CFG)
    assert lat.shape == (1, 1, len(CFG.lateral_times_s) + 1, CFG.steps + 1)
    assert np.allclose(lat[0, 0, :-1, -1], 0.0) and np.allclose(lat[0, 0, :, 0], 1.5)
    assert np.allclose(lat[0, 0, -1], 1.5)  # the hold profile
    stopped = lateral(np.array([1.5]), np.array([0.0]), np.zeros((1, CFG.steps + 1)), 0.0, CFG)
    assert np.allclose(stopped, 1.5)


def test_projection_round_trips_through_the_frenet_frame():
    theta = np.linspace(0, np.pi / 2, 40)
    path = polyline_reference(np.stack([30 * np.cos(theta), 30 * np.sin(theta)], 1), 50.0)
    for x, y in [(29.0, 5.0), (20.0, 25.0), (33.0, 10.0)]:
        s, lat, h = path.project(x, y)
        ref, hh = path.at(np.array(s))
        assert np.allclose(ref + lat * np.array([-np.sin(hh), np.cos(hh)]), [x, y], atol=1e-3)


def test_every_candidate_starts_at_the_obstacle(geom):
    state = ObstacleState(-120.0, -1.75, 0.0, 10.0, 0.0)
    routes = search_lane_sequences(geom, [state], LabelConfig())[0]
    cands = candidates(state, lane_sequence_intentions(geom, state, routes, None, CFG), CFG)
    assert np.allclose(cands.xy[:, 0], [state.x, state.y], atol=1e-3)
    assert cands.xy.shape[1] == CFG.steps + 1 and len(cands) == len(routes) * CFG.profiles_per_path


def test_cost_of_trajectories_with_known_kinematics():
    t = np.arange(CFG.steps + 1) * CFG.step_s
    steady = np.stack([10.0 * t, np.zeros_like(t)], 1)
    braking = np.stack([10.0 * t - 0.5 * t**2, np.zeros_like(t)], 1)  # 1 m/s^2, stays positive speed
    r = 20.0
    circle = np.stack([r * np.cos(10.0 * t / r), r * np.sin(10.0 * t / r)], 1)  # v^2/r = 5 m/s^2
    c = sub_costs(np.stack([steady, braking, circle])[:, : CFG.cost_steps + 1], CFG.step_s)
    samples = int(round(CFG.cost_horizon_s / 0.5)) - 1
    assert np.allclose(c[0], 0.0, atol=1e-9)
    assert np.isclose(c[1, 0], samples * 1.0, rtol=1e-6) and np.isclose(c[1, 1], 0.0, atol=1e-9)
    assert np.isclose(c[2, 1], samples * 25.0, rtol=0.02) and c[2, 0] < 0.1


def test_collision_counts_only_where_the_ego_plan_is_near():
    t = np.arange(CFG.cost_steps + 1) * CFG.step_s
    traj = np.stack([10.0 * t, np.zeros_like(t)], 1)
    far = traj + [0.0, 50.0]
    on_top = traj.copy()
    assert sub_costs(traj, CFG.step_s, far)[2] < 1e-9
    assert np.isclose(sub_costs(traj, CFG.step_s, on_top)[2], len(t[::5]) - 1)
    half = np.where(t[:, None] < 2.0, on_top, np.nan)
    assert 0 < sub_costs(traj, CFG.step_s, half)[2] < sub_costs(traj, CFG.step_s, on_top)[2]


def test_posterior_is_normalised_and_prefers_the_likely_and_cheap(geom):
    ahead = straight_reference(0.0, 0.0, 0.0, 500.0)
    side = polyline_reference(np.array([[0.0, 3.5], [500.0, 3.5]]), 100.0)
    state = ObstacleState(0.0, 0.0, 0.0, 10.0, 0.0)
    g = generate(state, [Intention(ahead, 0.8, "ahead"), Intention(side, 0.2, "side")], APOLLO_DEFAULT, CFG)
    assert np.isclose(g.probability.sum(), 1.0) and np.isclose(g.top_probability.sum(), 1.0)
    assert g.candidates.intention[g.top[0]] == 0
    assert np.allclose(g.best[:, 1], 0.0, atol=1e-6)  # stays in lane at constant speed: zero cost
    assert np.isclose(g.best[-1, 0], 80.0, atol=0.5)
    # With all the prior on the side lane, the best trajectory changes lane.
    g2 = generate(state, [Intention(ahead, 0.0, "ahead"), Intention(side, 1.0, "side")], APOLLO_DEFAULT, CFG)
    assert np.isclose(g2.best[-1, 1], 3.5, atol=0.1)


def test_heavier_acceleration_weight_prefers_gentler_speed_changes():
    path = straight_reference(0.0, 0.0, 0.0, 500.0)
    state = ObstacleState(0.0, 0.0, 0.0, 10.0, -2.0)
    soft = generate(state, [Intention(path, 1.0, "a")], CostWeights(1.0, 0.0, 0.0), CFG)
    assert soft.candidates.sub_costs[soft.top[0], 0] == soft.candidates.sub_costs[soft.candidates.feasible, 0].min()


def test_exit_intentions_follow_routes_through_the_junction(geom):
    lane = geom.code["S_in_0"]
    exits = [geom.code[e] for e in ("N_out_0", "W_out_0") if e in geom.code]
    slots = np.full(12, -1)
    slots[0], slots[3] = exits[0], exits[1] if len(exits) > 1 else -1
    route = route_to_exit(geom, lane, exits[0])
    assert route is not None and route[0] == lane and route[-1] == exits[0]
    state = ObstacleState(*geom.points[lane][-3], 0.0, 8.0)
    intents = exit_intentions(geom, state, lane, slots, None, CFG)
    assert [i.name for i in intents][0] == "exit sector 0"
    assert np.isclose(sum(i.prior for i in intents), 1.0)


def test_times_cover_the_horizon():
    assert np.isclose(times(CFG)[-1], CFG.horizon_s)


def test_a_waiting_car_with_a_measured_deceleration_can_still_move_off():
    lon = longitudinal(0.0, -2.0, CFG)
    assert (np.diff(lon.s, axis=1) >= -1e-9).all()
    moving_off = lon.end_speed_mps > 0
    assert moving_off.any() and (lon.s[moving_off, -1] > 1.0).all()
    assert np.allclose(lon.s[~moving_off], 0.0)


def test_copies_are_kept_once_so_the_top_k_are_distinct_trajectories():
    path = straight_reference(0.0, 0.0, 0.0, 500.0)
    g = generate(ObstacleState(0.0, 0.0, 0.0, 10.0, 0.0), [Intention(path, 1.0, "a")], APOLLO_DEFAULT, CFG)
    top = g.candidates.xy[g.top]
    gaps = [np.abs(top[i] - top[j]).max() for i in range(len(top)) for j in range(i)]
    assert min(gaps) > 0.01


@pytest.mark.parametrize("override", [{"step_s": 0.3}, {"cost_horizon_s": 4.2}])
def test_grids_the_cost_cannot_read_are_refused_when_the_job_is_created(override):
    from core.errors import ConfigError

    with pytest.raises(ConfigError):
        GenerationConfig(**override)
