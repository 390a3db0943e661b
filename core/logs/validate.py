"""The log contract's rules on decoded messages, shared by the reader (on what it decodes, whatever the
encoding) and the writer (so it never writes a log the reader would reject). docs/log-format.md lists
the same rules for third parties."""

from __future__ import annotations

import math
from dataclasses import dataclass

from core.errors import ConfigError, LogRejected
from core.logs.contract import (
    DriveLog,
    EgoPose,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedTrajectory,
    Topics,
)

MiB = 2**20
INT64_MAX = 2**63 - 1
_OBSTACLE_TYPES = frozenset(t.value for t in ObstacleType)
_OBSTACLE_NUMBERS = ("x", "y", "heading", "vx", "vy", "length", "width")
_POSE_NUMBERS = ("x", "y", "heading", "vx", "vy")
_PLAN_POINT_NUMBERS = ("relative_time_s", "x", "y", "heading", "speed")


@dataclass(frozen=True, slots=True)
class LogLimits:
    """Bounds on the work one log may cause; beyond them the log is rejected, naming the limit."""

    max_frames: int = 1_000_000  # messages per topic: frames, and also poses and plans
    max_obstacles_per_frame: int = 2_000
    max_message_bytes: int = 16 * MiB
    # Any one MCAP record, chunks included. A corrupt length field would otherwise make the reader
    # try to allocate up to 4 GiB before noticing.
    max_record_bytes: int = 256 * MiB


# Defaults for function signatures; both are frozen, so one shared instance is safe.
DEFAULT_TOPICS = Topics()
DEFAULT_LIMITS = LogLimits()


class ContractError(Exception):
    """One message breaks the contract. The caller knows the file, topic and message index and turns
    this into a LogRejected; `field` is the path inside the message, e.g. "obstacles[3].x"."""

    def __init__(self, message: str, field: str | None = None) -> None:
        self.message = message
        self.field = field
        super().__init__(message if field is None else f"{message} (field={field})")


def check_timestamp(timestamp_ns: int, field: str = "timestamp_ns") -> None:
    if not 0 <= timestamp_ns <= INT64_MAX:
        raise ContractError(f"timestamp {timestamp_ns} ns is outside [0, 2^63-1]", field)


def check_after(previous_ns: int | None, timestamp_ns: int) -> None:
    """Messages of a topic must be strictly increasing in time, in file order."""
    if previous_ns is not None and timestamp_ns <= previous_ns:
        raise ContractError(
            f"timestamp {timestamp_ns} ns is not after the previous message's {previous_ns} ns; "
            "messages of a topic must be strictly increasing in time",
            "timestamp_ns",
        )


def _check_finite(obj: object, names: tuple[str, ...], prefix: str) -> None:
    values = [getattr(obj, n) for n in names]
    # The common case costs one pass; only a failure pays for finding which field it was.
    if all(map(math.isfinite, values)):
        return
    for name, value in zip(names, values, strict=True):
        if not math.isfinite(value):
            raise ContractError(f"{name} is {value}; numbers must be finite", f"{prefix}{name}")


MAX_TRACK_ID_CHARS = 256


def printable(text: str, max_chars: int) -> bool:
    """Non-empty, at most `max_chars`, and printable: any script or emoji, but no control or format
    characters (NUL, newlines, ESC, bidirectional overrides), which would corrupt every listing, log
    line and file that shows the text. The rule for every name a client gives: track ids, filenames."""
    return 0 < len(text) <= max_chars and text.isprintable()


def valid_track_id(track_id: str) -> bool:
    return printable(track_id, MAX_TRACK_ID_CHARS)


def check_obstacle(obstacle: Obstacle, prefix: str) -> None:
    if not obstacle.track_id:
        raise ContractError("track_id is empty", f"{prefix}track_id")
    if not valid_track_id(obstacle.track_id):
        raise ContractError(f"track_id {obstacle.track_id[:64]!r} must be at most {MAX_TRACK_ID_CHARS} printable "
                            "characters (no control or format characters)", f"{prefix}track_id")
    if obstacle.type not in _OBSTACLE_TYPES:
        raise ContractError(
            f"obstacle type {obstacle.type!r} is not one of {sorted(_OBSTACLE_TYPES)}", f"{prefix}type"
        )
    _check_finite(obstacle, _OBSTACLE_NUMBERS, prefix)
    for name in ("length", "width"):
        if getattr(obstacle, name) < 0:
            raise ContractError(f"{name} is {getattr(obstacle, name)}; it must be >= 0", f"{prefix}{name}")
    polygon = obstacle.polygon
    if polygon is not None:
        if len(polygon) < 3:
            raise ContractError(
                f"polygon has {len(polygon)} points; a footprint needs at least 3 (or none)",
                f"{prefix}polygon",
            )
        for k, (px, py) in enumerate(polygon):
            if not (math.isfinite(px) and math.isfinite(py)):
                raise ContractError(f"polygon point ({px}, {py}) is not finite", f"{prefix}polygon[{k}]")


def check_frame(frame: PerceptionFrame) -> None:
    check_timestamp(frame.timestamp_ns)
    seen: set[str] = set()
    for i, obstacle in enumerate(frame.obstacles):
        prefix = f"obstacles[{i}]."
        check_obstacle(obstacle, prefix)
        if obstacle.track_id in seen:
            raise ContractError(
                f"track_id {obstacle.track_id!r} appears twice in one frame", f"{prefix}track_id"
            )
        seen.add(obstacle.track_id)


def check_pose(pose: EgoPose) -> None:
    check_timestamp(pose.timestamp_ns)
    _check_finite(pose, _POSE_NUMBERS, "")


def check_plan(plan: PlannedTrajectory) -> None:
    check_timestamp(plan.timestamp_ns)
    previous_s: float | None = None
    for i, point in enumerate(plan.points):
        _check_finite(point, _PLAN_POINT_NUMBERS, f"points[{i}].")
        if previous_s is not None and point.relative_time_s <= previous_s:
            raise ContractError(
                f"relative_time_s {point.relative_time_s} is not after the previous point's {previous_s}",
                f"points[{i}].relative_time_s",
            )
        previous_s = point.relative_time_s


def check_topics(topics: Topics) -> None:
    """The reader tells channels apart by topic alone, so the four must differ."""
    names = (topics.obstacles, topics.pose, topics.plan, topics.metadata)
    if len(set(names)) != len(names):
        raise ConfigError(f"the four log topics must be distinct: {topics}", field="topics")


def validate_log(log: DriveLog, topics: Topics, file: str | None = None) -> None:
    """Every contract rule on an in-memory log; raises LogRejected at the first violation."""
    if not log.frames:
        raise LogRejected("a log needs at least one perception frame", file=file, topic=topics.obstacles)
    streams = (
        (topics.obstacles, log.frames, check_frame),
        (topics.pose, log.ego_poses, check_pose),
        (topics.plan, log.plans, check_plan),
    )
    for topic, messages, check in streams:
        previous: int | None = None
        for index, message in enumerate(messages):
            try:
                check(message)
                check_after(previous, message.timestamp_ns)
            except ContractError as exc:
                raise LogRejected(
                    exc.message, file=file, topic=topic, message_index=index, field=exc.field
                ) from exc
            previous = message.timestamp_ns
