"""Area scope has one home (storage/scoped.py): the API and the dashboard read area-owned rows by name
or id only through its scoped queries. Reads by area id (an area's logs, jobs, bundles) are in scope by
construction, since the area itself came through scoped.area. This walks the API's code and fails on
any other path: an unscoped repository getter, or a session query of an area-owned table."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# Repository reads by name or id that know nothing of the caller: for workers, which take ids.
UNSCOPED_GETTERS = {"area_by_name", "area_by_id", "list_areas", "job_by_id", "bundle_by_id", "log_by_id",
                    "logs_by_ids"}
AREA_OWNED = {"Area", "Job", "JobStage", "JobStagePart", "Bundle", "BundleChannelEvent", "DriveLogRecord",
              "MapVersion", "UploadSession"}


def unscoped_reads(source: str) -> list[str]:
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Attribute) and f.attr in UNSCOPED_GETTERS:
            found.append(f"{f.attr}() at line {node.lineno}")
        elif isinstance(f, ast.Attribute) and f.attr in ("get", "query") and any(
                isinstance(a, ast.Name) and a.id in AREA_OWNED for a in node.args):
            found.append(f"{f.attr}() of an area-owned table at line {node.lineno}")
        elif isinstance(f, ast.Name) and f.id == "select" and any(
                isinstance(a, ast.Name) and a.id in AREA_OWNED for a in node.args):
            found.append(f"select() of an area-owned table at line {node.lineno}")
    return found


def test_the_api_reads_area_owned_rows_only_through_the_scoped_queries():
    offenders = {str(p.relative_to(ROOT)): hits for p in sorted((ROOT / "api").rglob("*.py"))
                 if (hits := unscoped_reads(p.read_text()))}
    assert offenders == {}


def test_the_check_catches_each_way_around_the_scope():
    planted = '''
def a(session, job_id):
    return repo.job_by_id(session, job_id)
def b(session, bundle_id):
    return session.get(Bundle, bundle_id)
def c(session, name):
    return session.scalar(select(Area).where(Area.name == name))
'''
    assert unscoped_reads(planted) == ["job_by_id() at line 3", "get() of an area-owned table at line 5",
                                       "select() of an area-owned table at line 7"]
    assert unscoped_reads("def ok(session, s, n):\n    return scoped.area(session, s, n)\n") == []
