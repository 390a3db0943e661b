"""What the pipeline's state looks like right now, from the database and the broker: the numbers the
API's Prometheus endpoint exports (api/prometheus.py). Workers run in other processes and on other
machines, so the database they all write to is where jobs, stages and outcomes are counted."""

from __future__ import annotations

from dataclasses import dataclass, field

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from storage.models import DriveLogRecord, Job, JobStage

# Finished stages read for the duration histograms: the most recent ones, so a scrape stays cheap on
# a service with a long history.
RECENT_STAGES = 5000


@dataclass(slots=True)
class PipelineSnapshot:
    jobs_by_state: dict[str, int] = field(default_factory=dict)
    logs_by_status: dict[str, int] = field(default_factory=dict)
    stages_by_state: dict[tuple[str, str], int] = field(default_factory=dict)  # (stage, state) → count
    stage_seconds: dict[str, list[float]] = field(default_factory=dict)  # stage → durations of finished runs


def pipeline_snapshot(s: Session) -> PipelineSnapshot:
    snap = PipelineSnapshot()
    for state, n in s.execute(select(Job.state, func.count()).group_by(Job.state)):
        snap.jobs_by_state[state] = int(n)
    for status, n in s.execute(select(DriveLogRecord.status, func.count()).group_by(DriveLogRecord.status)):
        snap.logs_by_status[status] = int(n)
    live = select(JobStage.name, JobStage.state, func.count()).group_by(JobStage.name, JobStage.state)
    for name, state, n in s.execute(live):
        snap.stages_by_state[(name, state)] = int(n)
    finished = (select(JobStage.name, JobStage.started_at, JobStage.finished_at)
                .where(JobStage.state == "succeeded", JobStage.started_at.is_not(None),
                       JobStage.finished_at.is_not(None))
                .order_by(JobStage.finished_at.desc()).limit(RECENT_STAGES))
    for name, started, done in s.execute(finished):
        snap.stage_seconds.setdefault(name, []).append(max(0.0, (done - started).total_seconds()))
    return snap

