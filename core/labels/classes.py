"""Label encodings shared by the label families, the statistics and the models (docs/annotation.md)."""

from __future__ import annotations

from enum import IntEnum

N_SECTORS = 12  # Apollo's junction exits: 12 sectors of 30 degrees relative to the current heading


class Behaviour(IntEnum):
    UNKNOWN = 0  # not enough future
    STRAIGHT = 1
    TURN_LEFT = 2
    TURN_RIGHT = 3
    LANE_CHANGE_LEFT = 4
    LANE_CHANGE_RIGHT = 5
    STATIONARY = 6


class Priority(IntEnum):
    NORMAL = 0
    CAUTION = 1
    IGNORE = 2


class Scenario(IntEnum):
    REGULAR_ROAD = 0
    JUNCTION = 1


class Special(IntEnum):
    """Negative values of the lane-sequence and exit labels; a value >= 0 is a class index."""

    NOT_ENOUGH_FUTURE = -1  # the track ends (or has a gap) before the label can be decided
    JITTERING = -2  # the obstacle crosses a lane boundary back and forth within the horizon
    AMBIGUOUS = -3  # no single candidate fits (lane change in progress, off every candidate, a tie)
    NO_LANE = -4  # no valid lane assignment now: nothing to choose from
    NOT_APPLICABLE = -5  # exit label only: not in or approaching a junction


class Relation(IntEnum):
    """Where a candidate lane sequence starts, relative to the obstacle's current lane."""

    CURRENT = 0
    LEFT = 1  # the same-direction left neighbour: following it is a lane change to the left
    RIGHT = -1
