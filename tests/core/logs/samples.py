"""A small DriveLog using every part of the contract: several types, a polygon, a track that comes
and goes, ego poses, plans and metadata."""

from __future__ import annotations

from core.logs.contract import (
    DriveLog,
    EgoPose,
    LogMetadata,
    Obstacle,
    ObstacleType,
    PerceptionFrame,
    PlannedPoint,
    PlannedTrajectory,
)

T0_NS = 1_700_000_000_000_000_000
STEP_NS = 100_000_000


def sample_log(n_frames: int = 20) -> DriveLog:
    frames = []
    for k in range(n_frames):
        t = k * 0.1
        obstacles = [
            Obstacle("car-1", ObstacleType.VEHICLE, 10.0 + 5.0 * t, 2.0, 0.05, 5.0, 0.25, 4.5, 1.8,
                     polygon=((9.0, 1.0), (11.0, 1.0), (11.0, 3.0), (9.0, 3.0))),
            Obstacle("ped-7", ObstacleType.PEDESTRIAN, -3.0, 1.5 * t, 1.5707963, 0.0, 1.5, 0.6, 0.6),
        ]
        if 5 <= k < 12:  # a cyclist seen only for part of the log
            obstacles.append(Obstacle("bike-3", ObstacleType.BICYCLE, 20.0 - 4.0 * t, -1.0, 3.14159,
                                      -4.0, 0.0, 1.8, 0.7))
        frames.append(PerceptionFrame(T0_NS + k * STEP_NS, obstacles))
    poses = [EgoPose(T0_NS + k * STEP_NS // 2, 0.5 * k, 0.0, 0.0, 10.0, 0.0) for k in range(2 * n_frames)]
    plans = [
        PlannedTrajectory(T0_NS + k * STEP_NS,
                          [PlannedPoint(0.5 * (i + 1), 5.0 * (i + 1), 0.0, 0.0, 10.0) for i in range(8)])
        for k in range(0, n_frames, 5)
    ]
    metadata = LogMetadata(road_test_id="rt-042", vehicle_id="veh-7", area="alpha", map_version="2024.1")
    return DriveLog(frames, metadata, poses, plans)
