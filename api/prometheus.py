"""Prometheus metrics (`GET /metrics`, admin keys; docs/operations.md):

- `fleetcast_http_request_duration_seconds{method, route, status}`: a histogram per route template
  (`/v1/jobs/{job_id}`, not one series per job), measured in this API process;
- `fleetcast_jobs{state}`, `fleetcast_logs{status}`, `fleetcast_stages{stage, state}`: gauges, read from
  the database at scrape time, because the workers that change them run in other processes;
- `fleetcast_job_outcomes_total{outcome}`: finished jobs, succeeded, failed or cancelled;
- `fleetcast_stage_duration_seconds{stage}`: a histogram of the most recent finished stages;
- `fleetcast_sweeper_removed{what}` (blobs, bytes, temp_files), `fleetcast_sweeper_blobs_seen` and
  `fleetcast_sweeper_last_pass_timestamp_seconds`: the sweeper's last pass (workers/sweeper.py);
- `fleetcast_queue_messages{queue}`: messages waiting in each Celery queue, from the broker, with
  `fleetcast_broker_up` 0 when the broker does not answer (the scrape still succeeds).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, Histogram, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily, Metric
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from storage.db import session_scope
from storage.pipeline_state import pipeline_snapshot

REGISTRY = CollectorRegistry()
REQUEST_SECONDS = Histogram(
    "fleetcast_http_request_duration_seconds", "API request latency by route template", ["method", "route", "status"],
    registry=REGISTRY, buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0),
)
STAGE_BUCKETS = (1.0, 5.0, 15.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0, 4 * 3600.0)
OUTCOMES = ("succeeded", "failed", "cancelled")


class RequestTimer:
    """ASGI middleware: the latency of every HTTP request, labelled by the route that served it. Timed
    until the response's last byte, so a streamed download counts whole."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = {"code": 500}

        async def record(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, record)
        finally:
            route = scope.get("route")
            # Unmatched paths share one label: a scanner must not create a series per URL it tries.
            template = getattr(route, "path", None) or "unmatched"
            REQUEST_SECONDS.labels(Request(scope).method, template, str(status["code"])).observe(
                time.perf_counter() - start)


class PipelineCollector:
    def collect(self) -> Iterator[Metric]:
        with session_scope() as s:
            snap = pipeline_snapshot(s)
        jobs = GaugeMetricFamily("fleetcast_jobs", "Jobs by state", labels=["state"])
        for state, n in sorted(snap.jobs_by_state.items()):
            jobs.add_metric([state], n)
        yield jobs
        outcomes = CounterMetricFamily("fleetcast_job_outcomes", "Finished jobs by outcome", labels=["outcome"])
        for outcome in OUTCOMES:
            outcomes.add_metric([outcome], snap.jobs_by_state.get(outcome, 0))
        yield outcomes
        logs = GaugeMetricFamily("fleetcast_logs", "Uploaded logs by status", labels=["status"])
        for status, n in sorted(snap.logs_by_status.items()):
            logs.add_metric([status], n)
        yield logs
        stages = GaugeMetricFamily("fleetcast_stages", "Job stages by stage and state", labels=["stage", "state"])
        for (name, state), n in sorted(snap.stages_by_state.items()):
            stages.add_metric([name, state], n)
        yield stages
        durations = HistogramMetricFamily("fleetcast_stage_duration_seconds",
                                          "Durations of recently finished stages", labels=["stage"])
        for name, seconds in sorted(snap.stage_seconds.items()):
            buckets = [(str(b), sum(1 for v in seconds if v <= b)) for b in STAGE_BUCKETS]
            durations.add_metric([name], buckets + [("+Inf", len(seconds))], sum(seconds))
        yield durations
        yield from _sweeper_metrics()
        yield from _queue_metrics()


def _sweeper_metrics() -> Iterator[Metric]:
    """The sweeper's last pass (workers/sweeper.py), whichever process ran it."""
    from storage.blobs import StorageError, get_blob_store
    from workers.sweeper import last_report

    try:
        last = last_report(get_blob_store())
    except (StorageError, ValueError, TypeError):  # unreadable: the other metrics still answer
        last = None
    if last is None:
        return
    removed = GaugeMetricFamily("fleetcast_sweeper_removed", "What the sweeper's last pass removed", labels=["what"])
    removed.add_metric(["blobs"], last.blobs_removed)
    removed.add_metric(["bytes"], last.bytes_removed)
    removed.add_metric(["temp_files"], last.temp_files_removed)
    yield removed
    seen = GaugeMetricFamily("fleetcast_sweeper_blobs_seen", "Blobs the sweeper's last pass looked at")
    seen.add_metric([], last.blobs_seen)
    yield seen
    when = GaugeMetricFamily("fleetcast_sweeper_last_pass_timestamp_seconds", "When the sweeper last ran (Unix time)")
    when.add_metric([], last.started_at)
    yield when


def _queue_metrics() -> Iterator[Metric]:
    from workers.celery_app import QUEUES, celery_app

    up = GaugeMetricFamily("fleetcast_broker_up", "1 when the broker answered this scrape")
    depth = GaugeMetricFamily("fleetcast_queue_messages", "Messages waiting in each Celery queue", labels=["queue"])
    try:
        with celery_app.connection_for_read() as conn:
            conn.ensure_connection(max_retries=1, timeout=3)
            channel = conn.default_channel
            counts = {q: int(channel.queue_declare(queue=q, passive=True).message_count) for q in QUEUES}
    except Exception:  # noqa: BLE001 - any broker failure: report it as down, keep the other metrics
        up.add_metric([], 0)
        yield up
        return
    up.add_metric([], 1)
    for q, n in counts.items():
        depth.add_metric([q], n)
    yield up
    yield depth


REGISTRY.register(PipelineCollector())


def render() -> tuple[bytes, str]:
    return generate_latest(REGISTRY), CONTENT_TYPE_LATEST
