"""LabelConfig: every threshold of the label families, in one validated dataclass (docs/annotation.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.checks import number


@dataclass(frozen=True, slots=True)
class LabelConfig:
    step_s: float = 0.1  # the label grid; logs are expected at about this rate (see docs/annotation.md)
    max_gap_s: float = 0.25  # a track missing longer than this has no future across the gap
    horizon_s: float = 3.0  # behaviour and lane-sequence labels look this far ahead

    # Lane assignment: the nearest lane with heading agreement, as MapIndex.nearest_lanes.
    lane_search_radius_m: float = 5.0
    lane_max_heading_diff_rad: float = math.pi / 4
    lane_valid_margin_m: float = 0.5  # valid while |lateral| <= half the lane width + this
    lane_matches: int = 3  # nearest lanes kept per sample, to test membership of overlapping lanes
    fork_tolerance_m: float = 0.3  # a lane whose centreline is this close to the assigned one is current too

    # Behaviour.
    stationary_max_displacement_m: float = 1.0  # never farther than this from the start of the window
    turn_threshold_rad: float = math.radians(30.0)  # net heading change over the horizon

    # Lane sequences.
    sequence_reach_accel_mps2: float = 2.0  # candidates cover v * T + a T^2 / 2 + margin ahead
    sequence_reach_margin_m: float = 10.0
    sequence_bucket_m: float = 10.0  # samples on one lane share candidates per bucket of s and reach
    max_candidates: int = 16
    lane_change_finish_fraction: float = 0.25  # of the target lane's width, from its centreline
    disambiguation_s: float = 10.0  # how far past the horizon a shared prefix may be resolved

    # Junctions.
    junction_approach_m: float = 20.0  # obstacles this close to a junction polygon are approaching it
    exit_search_s: float = 10.0  # Apollo searches the exit up to 10 s ahead

    # Priority.
    caution_range_m: float = 60.0  # Apollo's caution distance
    caution_max: int = 6  # Apollo keeps at most 6 caution obstacles per frame, the nearest
    caution_cv_horizon_s: float = 3.0  # constant-velocity path of the obstacle tested against the plan
    caution_path_margin_m: float = 0.5  # added to the half widths of the ego and the obstacle
    ego_junction_lookahead_m: float = 30.0  # the ego is entering a junction its plan reaches this soon
    pose_max_gap_s: float = 0.15  # an ego pose this close in time stands for the frame's
    plan_max_age_s: float = 1.0  # the latest plan at most this old is the frame's plan
    ego_cv_path_s: float = 8.0  # without a plan, the ego's constant-velocity path this long stands in
    # Logs carry no ego dimensions; these are the demo ego's (a mid-size car).
    ego_length_m: float = 4.9
    ego_width_m: float = 1.9

    # Vector features.
    lane_feature_points: int = 10
    lane_feature_spacing_m: float = 4.0
    curvature_window_m: float = 3.0  # curvature is the heading change over this arclength

    def __post_init__(self) -> None:
        s = "labels"
        number(s, "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number(s, "max_gap_s", self.max_gap_s, 0.0, 10.0)
        number(s, "horizon_s", self.horizon_s, self.step_s, 10.0)
        number(s, "lane_search_radius_m", self.lane_search_radius_m, 0.0, 50.0, open_lo=True)
        number(s, "lane_max_heading_diff_rad", self.lane_max_heading_diff_rad, 0.0, math.pi, open_lo=True)
        number(s, "lane_valid_margin_m", self.lane_valid_margin_m, 0.0, 10.0)
        number(s, "lane_matches", self.lane_matches, 1, 8, integer=True)
        number(s, "fork_tolerance_m", self.fork_tolerance_m, 0.0, 5.0)
        number(s, "stationary_max_displacement_m", self.stationary_max_displacement_m, 0.0, 20.0, open_lo=True)
        number(s, "turn_threshold_rad", self.turn_threshold_rad, 0.0, math.pi, open_lo=True)
        number(s, "sequence_reach_accel_mps2", self.sequence_reach_accel_mps2, 0.0, 20.0)
        number(s, "sequence_reach_margin_m", self.sequence_reach_margin_m, 0.0, 500.0)
        number(s, "sequence_bucket_m", self.sequence_bucket_m, 0.0, 100.0, open_lo=True)
        number(s, "max_candidates", self.max_candidates, 1, 64, integer=True)
        number(s, "lane_change_finish_fraction", self.lane_change_finish_fraction, 0.0, 0.5, open_lo=True)
        number(s, "disambiguation_s", self.disambiguation_s, 0.0, 60.0)
        number(s, "junction_approach_m", self.junction_approach_m, 0.0, 200.0)
        number(s, "exit_search_s", self.exit_search_s, self.step_s, 60.0)
        number(s, "caution_range_m", self.caution_range_m, 0.0, 500.0, open_lo=True)
        number(s, "caution_max", self.caution_max, 0, 1000, integer=True)
        number(s, "caution_cv_horizon_s", self.caution_cv_horizon_s, 0.0, 20.0)
        number(s, "caution_path_margin_m", self.caution_path_margin_m, 0.0, 10.0)
        number(s, "ego_junction_lookahead_m", self.ego_junction_lookahead_m, 0.0, 500.0)
        number(s, "pose_max_gap_s", self.pose_max_gap_s, 0.0, 10.0)
        number(s, "plan_max_age_s", self.plan_max_age_s, 0.0, 10.0)
        number(s, "ego_cv_path_s", self.ego_cv_path_s, 0.0, 60.0)
        number(s, "ego_length_m", self.ego_length_m, 0.0, 30.0, open_lo=True)
        number(s, "ego_width_m", self.ego_width_m, 0.0, 10.0, open_lo=True)
        number(s, "lane_feature_points", self.lane_feature_points, 1, 200, integer=True)
        number(s, "lane_feature_spacing_m", self.lane_feature_spacing_m, 0.0, 100.0, open_lo=True)
        number(s, "curvature_window_m", self.curvature_window_m, 0.0, 50.0, open_lo=True)

    @property
    def horizon_steps(self) -> int:
        return int(round(self.horizon_s / self.step_s))

    @property
    def exit_steps(self) -> int:
        return int(round(self.exit_search_s / self.step_s))
