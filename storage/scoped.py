"""Reads of area-owned rows on behalf of a caller: the one place that enforces area scope.

Every read the API and the dashboard make of an area, a log, a job or a bundle by name or id goes
through these queries, with the caller's AreaScope inside the statement (as Polar's
`get_readable_statement(auth_subject)` does). A row outside the scope is not found, exactly like a row
that does not exist, so a key never learns what else exists. Rows reached from a scoped area (its logs,
jobs, bundles by area id) are in scope by construction. tests/api/test_scope_single_path.py checks that
the API reads area-owned rows no other way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import ColumnElement, and_, select, true
from sqlalchemy.orm import Session

from storage.models import Area, Bundle, DriveLogRecord, Job, UploadSession

ALL_AREAS = "*"


@dataclass(frozen=True, slots=True)
class AreaScope:
    """The area names a caller may see; "*" sees every area. An area being deleted is seen by no one, so
    from the moment its deletion is accepted nothing can be read, uploaded or started in it."""

    areas: tuple[str, ...]

    def clause(self) -> ColumnElement[bool]:
        return and_(Area.deleting_since.is_(None), self.named())

    def named(self) -> ColumnElement[bool]:
        """The areas the key names, whatever their state."""
        return true() if ALL_AREAS in self.areas else Area.name.in_(self.areas)


def areas(session: Session, scope: AreaScope) -> list[Area]:
    return list(session.scalars(select(Area).where(scope.clause()).order_by(Area.name)))


def area(session: Session, scope: AreaScope, name: str) -> Area | None:
    return session.scalar(select(Area).where(Area.name == name, scope.clause()))


def area_being_deleted(session: Session, scope: AreaScope, name: str) -> bool:
    """Whether an area of this name, in scope but for its deletion, is being deleted: its name is not
    free yet."""
    q = select(Area.id).where(Area.name == name, scope.named(), Area.deleting_since.is_not(None))
    return session.scalar(q) is not None


def job(session: Session, scope: AreaScope, job_id: str) -> tuple[Job, Area] | None:
    row = session.execute(select(Job, Area).join(Area, Job.area_id == Area.id)
                          .where(Job.id == job_id, scope.clause())).first()
    return None if row is None else (row[0], row[1])


def bundle(session: Session, scope: AreaScope, bundle_id: str,
           area_id: str | None = None) -> tuple[Bundle, Area] | None:
    """A bundle in scope; with `area_id`, only a bundle of that area."""
    q = select(Bundle, Area).join(Area, Bundle.area_id == Area.id).where(Bundle.id == bundle_id, scope.clause())
    if area_id is not None:
        q = q.where(Bundle.area_id == area_id)
    row = session.execute(q).first()
    return None if row is None else (row[0], row[1])


def logs(session: Session, scope: AreaScope, area_id: str, ids: Sequence[str]) -> dict[str, DriveLogRecord]:
    """The logs among `ids` that belong to area `area_id` (in scope); the others are absent."""
    q = (select(DriveLogRecord).join(Area, DriveLogRecord.area_id == Area.id)
         .where(DriveLogRecord.id.in_(list(ids)), DriveLogRecord.area_id == area_id, scope.clause()))
    return {r.id: r for r in session.scalars(q)}


def upload(session: Session, scope: AreaScope, area_id: str, upload_id: str) -> UploadSession | None:
    """A resumable upload of area `area_id` (in scope)."""
    q = (select(UploadSession).join(Area, UploadSession.area_id == Area.id)
         .where(UploadSession.id == upload_id, UploadSession.area_id == area_id, scope.clause()))
    return session.scalar(q)


def deleted_of(session: Session, log_ids: Sequence[str]) -> set[str]:
    """Which of a visible bundle's logs no longer exist. In scope by construction: the ids come from the
    bundle's own report, which the caller may read, and only their absence is told."""
    present = set(session.scalars(select(DriveLogRecord.id).where(DriveLogRecord.id.in_(list(log_ids)))))
    return set(log_ids) - present
