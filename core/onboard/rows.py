"""A frame's obstacles as model inputs, row for row: what every onboard model reads its inputs from.

One row per obstacle of the frame, in track-id order. Besides the `history` sub-key a frame carries,
when the bundle's models need them: the map scene (lane sequences, exits, scenario, priority), the
`pedestrian` neighbourhood, and per row the frame's agents with the row's index among them, from which
the rasterizer draws a row's semantic map only when a model asks for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.features.table import FeatureTable
from core.models.scene.inputs import SceneRows, concat_scene_rows
from core.onboard.scene import FrameScene


@dataclass(slots=True)
class FrameRows:
    history: FeatureTable
    scene: FrameScene | None = None
    pedestrian: dict[str, np.ndarray] | None = None  # the `pedestrian` sub-key's columns
    agents: np.ndarray | None = None  # (n,) objects: (core.raster.AgentsAtTime, index of the row's agent)
    ego_plan: np.ndarray | None = None  # (n, T + 1, 2) the ego's planned positions at the generator's times
    scene_rows: SceneRows | None = None  # the scene model's selection for each row, among the whole frame

    def __len__(self) -> int:
        return len(self.history)

    def take(self, rows: np.ndarray) -> FrameRows:
        scene = None
        if self.scene is not None:
            s = self.scene
            scene = FrameScene({sub: {k: v[rows] for k, v in cols.items()} for sub, cols in s.features.items()},
                               {k: v[rows] for k, v in s.labels.items()}, s.sequences)
        pedestrian = None if self.pedestrian is None else {k: v[rows] for k, v in self.pedestrian.items()}
        return FrameRows(self.history.take(rows), scene, pedestrian, None if self.agents is None else self.agents[rows],
                         None if self.ego_plan is None else self.ego_plan[rows],
                         None if self.scene_rows is None else self.scene_rows.take(rows))


def stack_rows(frames: list[FrameRows]) -> FrameRows:
    """Many frames' rows as one batch (replay evaluates every window of a log at once)."""
    tables = [f.history for f in frames]
    names = tables[0].columns
    history = FeatureTable("onboard", np.concatenate([t.obstacle_ids for t in tables]),
                           np.concatenate([t.timestamps_ns for t in tables]),
                           {k: np.concatenate([t.columns[k] for t in tables]) for k in names})
    pedestrian = None
    if all(f.pedestrian is not None for f in frames):
        pedestrian = {k: np.concatenate([f.pedestrian[k] for f in frames]) for k in frames[0].pedestrian}
    agents = None
    if all(f.agents is not None for f in frames):
        agents = np.concatenate([f.agents for f in frames])
    ego_plan = None
    if any(f.ego_plan is not None for f in frames):
        # Frames without a plan hold NaN: the collision term is zero there, as without one.
        shape = next(f.ego_plan.shape[1:] for f in frames if f.ego_plan is not None)
        ego_plan = np.concatenate([f.ego_plan if f.ego_plan is not None else np.full((len(f), *shape), np.nan)
                                   for f in frames])
    scene_rows = None
    if all(f.scene_rows is not None for f in frames):
        scene_rows = concat_scene_rows([f.scene_rows for f in frames])
    # A frame without obstacles has no scene (and no rows to align with one).
    scenes = [f.scene for f in frames if f.scene is not None]
    if not scenes:
        return FrameRows(history, None, pedestrian, agents, ego_plan, scene_rows)
    labels = {k: np.concatenate([sc.labels[k] for sc in scenes]) for k in scenes[0].labels}
    sequences: list = []
    if "lane_sequence_candidates" in labels:  # a full scene (core.onboard.scene.frame_scene)
        # Candidate ids index each frame's own sequence list: shift them onto the concatenated one.
        shifted = []
        for sc in scenes:
            ids = sc.labels["lane_sequence_candidates"]
            shifted.append(np.where(ids >= 0, ids + len(sequences), -1))
            sequences += sc.sequences
        labels["lane_sequence_candidates"] = np.concatenate(shifted)
    features = {sub: {k: np.concatenate([sc.features[sub][k] for sc in scenes]) for k in cols}
                for sub, cols in scenes[0].features.items()}
    return FrameRows(history, FrameScene(features, labels, sequences), pedestrian, agents, ego_plan, scene_rows)
