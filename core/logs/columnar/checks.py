"""Contract rules on whole columns, shared by the JSON and protobuf bulk decoders."""

from __future__ import annotations

from collections.abc import Sequence
from itertools import count
from typing import Any

import numpy as np


def starts_of(counts: Sequence[int]) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)])


def unique_per_group(ids: Sequence[Any], starts: np.ndarray) -> bool:
    """Whether no id repeats within a group (rows starts[i]:starts[i+1]). Ids are strings, or already
    integer codes, equal for equal ids and below len(ids)."""
    if len(ids) < 2:
        return True
    if isinstance(ids, np.ndarray):
        codes = ids
    else:
        # Each id's code is the position of its first occurrence: unique per id, and below len(ids).
        codes = np.fromiter(map({}.setdefault, ids, count()), dtype=np.int64, count=len(ids))
    group = np.repeat(np.arange(len(starts) - 1), np.diff(starts))
    keys = np.sort(group * len(ids) + codes)  # sorting: numpy's np.unique is several times slower
    return not (keys[1:] == keys[:-1]).any()


def increasing_within(values: np.ndarray, starts: np.ndarray) -> bool:
    """Whether `values` strictly increase within each group (columns starts[i]:starts[i+1])."""
    rising = np.diff(values) > 0
    # The step into the first value of a group crosses groups and is not compared.
    firsts = starts[(starts > 0) & (starts < len(values))]
    rising[firsts - 1] = True
    return bool(rising.all())
