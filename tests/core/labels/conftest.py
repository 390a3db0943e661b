"""Shared scenes for the label tests: simulated logs of the demo area with their ground truth, annotated
once per test session (a few seconds), and the NGSIM Lankershim area where the shared data exists."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from core.labels import Annotation, LabelConfig, annotate_with_features
from core.maps.index import MapIndex
from core.maps.model import LaneGraph
from core.sim import demo_map, simulate_with_truth
from core.sim.scenario import ScenarioConfig, SimResult

# Two seeds with 30 vehicles and 3 parked ones give every label class, lane changes both ways included.
SEEDS = (3, 4)
CONFIG = LabelConfig()


@dataclass
class Scene:
    sim: SimResult
    annotation: Annotation
    start_ns: int

    def step_of(self, rows: np.ndarray) -> np.ndarray:
        """Simulation step of label rows (step k is at k * 0.1 s after the first frame)."""
        return np.round((self.annotation.labels.timestamps_ns[rows] - self.start_ns) / 1e8).astype(np.int64)


@pytest.fixture(scope="session")
def demo() -> tuple[LaneGraph, MapIndex]:
    graph = demo_map()
    return graph, MapIndex(graph)


@pytest.fixture(scope="session")
def scenes(demo) -> list[Scene]:
    graph, index = demo
    out = []
    for seed in SEEDS:
        sim = simulate_with_truth(seed, n_vehicles=30, config=ScenarioConfig(parked_vehicles=3))
        ann = annotate_with_features(sim.log.metadata.road_test_id, sim.log, graph, index, CONFIG)
        out.append(Scene(sim, ann, sim.log.frames[0].timestamp_ns))
    return out
