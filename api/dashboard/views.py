"""What each overview page shows, read through the repositories: plain dicts for the templates."""

from __future__ import annotations

from collections import Counter
from typing import Any

from sqlalchemy.orm import Session

from api.deps import Principal
from api.services.jobs import job_public
from storage import repositories as repo
from storage import scoped
from storage.models import Area

TERMINAL = ("succeeded", "failed", "cancelled")


def areas_overview(session: Session, viewer: Principal) -> list[dict[str, Any]]:
    out = []
    for area in scoped.areas(session, viewer.scope):
        logs = Counter(log.status for log in repo.list_logs(session, area.id))
        jobs = repo.list_jobs(session, area.id)
        latest, stable = repo.latest_bundle(session, area.id), repo.stable_bundle(session, area.id)
        out.append({"name": area.name, "description": area.description, "logs": dict(logs),
                    "jobs": len(jobs), "last_job": jobs[0].state if jobs else None,
                    "latest_version": latest.version if latest else None,
                    "stable_version": stable.version if stable else None})
    return out


def area_detail(session: Session, area: Area) -> dict[str, Any]:
    latest_map = repo.latest_map(session, area.id)
    bundles = repo.list_bundles(session, area.id)
    versions = {b.id: b.version for b in bundles}
    stable = repo.stable_bundle(session, area.id)
    rows = []
    for b in bundles:
        event = repo.promotion_of(session, b.id)
        rows.append({"id": b.id, "version": b.version, "job_id": b.job_id, "created_at": b.created_at,
                     "size_bytes": b.size_bytes, "channel": "stable" if stable and stable.id == b.id else "candidate",
                     "event": None if event is None else {"action": event.action, "reason": event.reason}})
    history = [{"seq": e.seq, "version": versions.get(e.bundle_id), "bundle_id": e.bundle_id, "channel": e.channel,
                "action": e.action, "reason": e.reason, "actor": e.actor, "at": e.at}
               for e in reversed(repo.channel_history(session, area.id))]
    return {
        "area": area, "map": latest_map, "newest_map": repo.newest_map_version(session, area.id),
        "logs": repo.list_logs(session, area.id),
        "jobs": [job_public(j, area.name) for j in repo.list_jobs(session, area.id)],
        "bundles": rows, "history": history,
    }
