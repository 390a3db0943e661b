"""Generating for many obstacles at once gives, obstacle for obstacle, what generating for each alone
gives; building positions only at the sampled steps ranks the same candidates with the same costs, and
rebuilds the same trajectories. Checked on a simulated frame's vehicles, ego plan included."""

from __future__ import annotations

import numpy as np
import pytest

from core.features.history import HistoryConfig, current_history
from core.labels.config import LabelConfig
from core.labels.lane_geometry import lane_geometry
from core.logs.tracks import Track, tracks_from_log
from core.maps.index import MapIndex
from core.onboard.scene import frame_scene
from core.sim import demo_map, simulate
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import APOLLO_DEFAULT
from core.trajectory.ego_plan import plan_positions
from core.trajectory.generate import candidates, candidates_batch, posterior
from core.trajectory.intentions import row_intentions
from core.trajectory.profiles import longitudinal, longitudinal_batch
from core.trajectory.state import states_from_history

CFG = GenerationConfig()
FIELDS = ("timestamps_ns", "x", "y", "heading", "vx", "vy", "length", "width")


@pytest.fixture(scope="module")
def frames():
    geom = lane_geometry(MapIndex(demo_map()))
    log = simulate(9, duration_s=6.0, n_vehicles=14, n_pedestrians=0)
    tracks = tracks_from_log(log)
    out = []
    for frame in log.frames[25::12]:
        t = frame.timestamp_ns
        upto = {}
        for tid, tr in tracks.items():
            k = int(np.searchsorted(tr.timestamps_ns, t, side="right"))
            if k and tr.timestamps_ns[k - 1] == t:
                upto[tid] = Track(tid, tr.type, *(np.asarray(getattr(tr, f))[:k] for f in FIELDS))
        hist = current_history("rt", upto, HistoryConfig()).columns
        last = {tid: Track(tid, tr.type, *(np.asarray(getattr(tr, f))[-1:] for f in FIELDS))
                for tid, tr in upto.items()}
        scene = frame_scene(last, geom, LabelConfig())
        states = states_from_history(hist, CFG.step_s, CFG)
        intents = [row_intentions(geom, st, {k: v[i] for k, v in scene.labels.items()}, scene.sequences, CFG,
                                  None, None) for i, st in enumerate(states)]
        plans = list(plan_positions(log, np.full(len(states), t), CFG.step_s, CFG.steps))
        plans[0] = None  # one obstacle without a plan in every frame
        out.append((states, intents, plans))
    return out


def test_batched_profiles_equal_single_ones():
    v0, a0 = np.array([0.0, 3.0, 12.0, 33.0, 50.0]), np.array([-3.0, -6.0, 0.5, -2.0, 1.0])
    batch = longitudinal_batch(v0, a0, CFG)
    for i in range(len(v0)):
        one = longitudinal(v0[i], a0[i], CFG)
        assert np.array_equal(one.s, batch.s[i]) and np.array_equal(one.feasible, batch.feasible[i])


def test_a_batch_equals_each_obstacle_alone(frames):
    n = 0
    for states, intents, plans in frames:
        batch = candidates_batch(states, intents, CFG, plans)
        for state, its, plan, got in zip(states, intents, plans, batch, strict=True):
            alone = candidates(state, its, CFG, plan)
            assert np.array_equal(got.xy, alone.xy) and np.array_equal(got.feasible, alone.feasible)
            assert np.array_equal(got.sub_costs, alone.sub_costs) and np.array_equal(got.intention, alone.intention)
            n += 1
    assert n >= 30
    # The ego's plan reached the collision term of the obstacles that have one.
    states, intents, plans = frames[0]
    assert any(c.sub_costs[:, 2].max() > 0 for c in candidates_batch(states, intents, CFG, plans))


def test_sampled_steps_rank_the_same_candidates_and_rebuild_the_same_trajectories(frames):
    for states, intents, plans in frames:
        full = candidates_batch(states, intents, CFG, plans)
        sampled = candidates_batch(states, intents, CFG, plans, full=False)
        for a, b in zip(full, sampled, strict=True):
            assert b.xy.shape[1] < a.xy.shape[1] / 5
            assert np.array_equal(a.feasible, b.feasible) and np.array_equal(a.sub_costs, b.sub_costs)
            pa, pb = posterior(a, APOLLO_DEFAULT, CFG.top_k), posterior(b, APOLLO_DEFAULT, CFG.top_k)
            assert np.array_equal(pa.top, pb.top) and np.array_equal(pa.best, pb.best)
            for i in (0, len(a) // 3, len(a) - 1):
                assert np.array_equal(a.xy[i], b.trajectory(i))
