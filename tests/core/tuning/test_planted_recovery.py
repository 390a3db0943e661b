"""Planted-weight recovery: drivers choose by a known θ* plus noise; the Siamese tuner must find θ*
again (cosine >= 0.95) and rank the truth first among the candidates in >= 90 % of held-out data."""

import numpy as np
import pytest

from core.sim.planted import PlantedConfig, planted_drivers, planted_geometry
from core.trajectory.config import GenerationConfig
from core.trajectory.cost import CostWeights
from core.tuning.config import AutoTuneConfig
from core.tuning.dataset import Datum, tuning_data
from core.tuning.siamese import rank_first, tune

GEN = GenerationConfig()
CFG = AutoTuneConfig()


def _planted(star: CostWeights, seed: int, drivers: int = 200):
    data = planted_drivers(star, seed, PlantedConfig(drivers=drivers), GEN, planted_geometry())
    datums = [Datum(d.state, d.intentions, d.truth_xy, i % 5, d.ego_plan) for i, d in enumerate(data)]
    td = tuning_data(datums, GEN, CFG)
    return td.take(np.flatnonzero(td.group > 0)), td.take(np.flatnonzero(td.group == 0))


@pytest.mark.parametrize("star", [CostWeights(0.6, 0.3, 0.1), CostWeights(0.15, 0.7, 0.15)], ids=["comfort", "curves"])
def test_planted_weights_are_recovered(star: CostWeights) -> None:
    train, held = _planted(star, seed=7)
    tuned = tune(train, held, CFG)
    truth = star.as_array() / star.as_array().sum()
    cosine = tuned.direction @ truth / np.linalg.norm(tuned.direction) / np.linalg.norm(truth)
    assert cosine >= 0.95, (tuned.direction, truth)
    assert rank_first(held, tuned.direction) >= 0.90
    assert tuned.temperature > 0


def test_uniform_weights_do_worse_than_tuned_on_a_distinct_style() -> None:
    train, held = _planted(CostWeights(0.15, 0.7, 0.15), seed=8)
    tuned = tune(train, held, CFG)
    assert rank_first(held, tuned.direction) > rank_first(held, np.array([1.0, 0.0, 0.0])) + 0.05


def test_dropped_ground_truths_are_counted_by_reason() -> None:
    data = planted_drivers(CostWeights(1.0, 0.0, 0.0), 3, PlantedConfig(drivers=60, ego_share=1.0), GEN)
    td = tuning_data([Datum(d.state, d.intentions, d.truth_xy, 0, d.ego_plan) for d in data], GEN, CFG)
    # With no weight on collision some drivers run up to the ego: those truths are unsafe, not choices.
    assert td.dropped.get("unsafe: near the ego's plan", 0) > 0
    assert len(td) + sum(td.dropped.values()) == 60


def test_the_positive_is_never_its_own_negative():
    data = planted_drivers(CostWeights(0.6, 0.3, 0.1), 4, PlantedConfig(drivers=40), GEN)
    td = tuning_data([Datum(d.state, d.intentions, d.truth_xy, 0, d.ego_plan) for d in data], GEN, CFG)
    same = np.all(np.isclose(td.negatives, td.truth[:, None, :]), axis=2) & td.mask
    assert not same.any()
