"""Client verbs on the API's resources: areas, map versions, logs and jobs. Each speaks HTTP through
FleetcastClient and prints a table, or the API's own JSON with `--json` (for scripts)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer
from rich.table import Table

from api.cli.client_cmds import KEY, URL, client, follow
from api.cli.render import console
from core.errors import FleetcastError

areas_app = typer.Typer(help="Areas: list (the default), create, show, delete.")
maps_app = typer.Typer(help="An area's map versions: put, list, show.", no_args_is_help=True)
logs_app = typer.Typer(help="An area's drive logs and their validation status.", no_args_is_help=True)
jobs_app = typer.Typer(help="Jobs: start, list, cancel, retry.", no_args_is_help=True)

JSON = typer.Option(False, "--json", help="Print the API's JSON instead of a table")
LOG_STATUSES = ("received", "validating", "valid", "rejected")


class CliInputError(FleetcastError):
    kind = "invalid_input"


def _emit(data: Any) -> None:
    # Plain print, not rich: scripts read this, and rich would wrap and colour it.
    print(json.dumps(data, indent=2))


def _table(title: str, columns: list[str], rows: list[list[Any]]) -> None:
    if not rows:
        console.print(f"{title}: none")
        return
    table = Table(title=title, title_justify="left")
    for i, c in enumerate(columns):
        # The first column is an id or a name that people copy: never folded across lines.
        table.add_column(c, overflow="fold", no_wrap=i == 0)
    for r in rows:
        table.add_row(*("" if v is None else str(v) for v in r))
    console.print(table)


# Areas

@areas_app.callback(invoke_without_command=True)
def areas_default(ctx: typer.Context, as_json: bool = JSON, url: str | None = URL, key: str | None = KEY) -> None:
    """List the areas this key can see (`fleetcast areas`), or run a subcommand."""
    if ctx.invoked_subcommand is None:
        areas_list(as_json, url, key)


@areas_app.command("list")
def areas_list(as_json: bool = JSON, url: str | None = URL, key: str | None = KEY) -> None:
    """List the areas this key can see."""
    rows = client(url, key).areas()
    if as_json:
        return _emit(rows)
    _table("areas", ["name", "description", "created"],
           [[a["name"], a["description"], a["created_at"][:19]] for a in rows])


def parse_geofence(text: str | None, path: Path | None) -> list[list[float]]:
    """A ring of [lon, lat] pairs from "LON,LAT LON,LAT ..." or from a GeoJSON Polygon (a geometry, a
    Feature, or a FeatureCollection of one)."""
    if (text is None) == (path is None):
        raise CliInputError("give the geofence either as --geofence or as --geofence-file, not both or neither")
    if text is not None:
        try:
            ring = [[float(v) for v in point.split(",")] for point in text.replace(";", " ").split()]
        except ValueError:
            raise CliInputError("--geofence must be LON,LAT pairs separated by spaces", value=text) from None
        if any(len(p) != 2 for p in ring):
            raise CliInputError("--geofence must be LON,LAT pairs separated by spaces", value=text)
        return ring
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise CliInputError("the geofence file is not readable JSON", file=path.name, detail=str(e)) from None
    if doc.get("type") == "FeatureCollection" and len(doc.get("features", [])) == 1:
        doc = doc["features"][0]
    if doc.get("type") == "Feature":
        doc = doc.get("geometry") or {}
    if doc.get("type") != "Polygon" or not doc.get("coordinates"):
        raise CliInputError("the geofence file must hold one GeoJSON Polygon", file=path.name,
                            found=doc.get("type"))
    return [[float(v) for v in p[:2]] for p in doc["coordinates"][0]]


@areas_app.command("create")
def areas_create(
    name: str = typer.Argument(..., help="Lowercase slug, unique"),
    geofence: str | None = typer.Option(None, help='WGS84 ring, "LON,LAT LON,LAT LON,LAT ..."'),
    geofence_file: Path | None = typer.Option(None, exists=True, dir_okay=False,
                                              help="A GeoJSON file with one Polygon"),
    origin_lat: float | None = typer.Option(None, help="Map frame origin [default: the geofence's centre]"),
    origin_lon: float | None = typer.Option(None, help="Map frame origin [default: the geofence's centre]"),
    description: str = typer.Option("", help="Free text"),
    budget_hours: float | None = typer.Option(None, help="Cap on a job's compute estimate, worker-hours"),
    as_json: bool = JSON, url: str | None = URL, key: str | None = KEY,
) -> None:
    """Create an area (admin)."""
    ring = parse_geofence(geofence, geofence_file)
    body: dict[str, Any] = {"name": name, "description": description, "geofence": ring,
                            "origin_lat": _centre(ring, 1) if origin_lat is None else origin_lat,
                            "origin_lon": _centre(ring, 0) if origin_lon is None else origin_lon}
    if budget_hours is not None:
        body["job_budget_hours"] = budget_hours
    row = client(url, key).create_area(body)
    if as_json:
        return _emit(row)
    console.print(f"area {row['name']} created: origin {row['origin_lat']:.6f}, {row['origin_lon']:.6f}; "
                  f"next: fleetcast maps put {row['name']} MAP_FILE")


def _centre(ring: list[list[float]], axis: int) -> float:
    # The vertices' mean: a map frame anchored inside the area (a closing point repeats the first).
    points = ring[:-1] if len(ring) > 3 and ring[0] == ring[-1] else ring
    return sum(p[axis] for p in points) / len(points)


@areas_app.command("show")
def areas_show(name: str = typer.Argument(...), as_json: bool = JSON, url: str | None = URL,
               key: str | None = KEY) -> None:
    """An area with its newest map version and its logs by status."""
    c = client(url, key)
    row = c.area(name)
    maps, logs = c.maps(name), c.logs(name)
    if as_json:
        return _emit({**row, "maps": maps, "log_counts": _counts(logs)})
    console.print(f"[bold]{row['name']}[/bold] {row['description']}")
    console.print(f"  origin {row['origin_lat']:.6f}, {row['origin_lon']:.6f}; geofence of {len(row['geofence'])} "
                  f"points; job budget {row.get('job_budget_hours') or 'the service default'} worker-hours")
    valid = [m for m in maps if m["status"] == "valid"]
    console.print(f"  map used by jobs: {_map_line(valid[-1]) if valid else 'none valid yet (fleetcast maps put)'}")
    if maps and (not valid or maps[-1]["version"] != valid[-1]["version"]):
        console.print(f"  newest upload: {_map_line(maps[-1])}")
    counts = _counts(logs)
    console.print("  logs: " + (", ".join(f"{n} {s}" for s, n in counts.items()) or "none yet (fleetcast upload)"))


@areas_app.command("delete")
def areas_delete(name: str = typer.Argument(...),
                 yes: bool = typer.Option(False, "--yes", help="Do not ask for confirmation"),
                 url: str | None = URL, key: str | None = KEY) -> None:
    """Delete an area with its logs, maps, jobs and bundles (admin). It is gone for every caller at once;
    a worker removes its data. Refused while a job that needs it is queued or running."""
    c = client(url, key)
    if not yes:
        typer.confirm(f"Delete area {name} and everything of it (logs, maps, jobs, bundles)?", abort=True)
    done = c._check(c.http.delete(f"/v1/areas/{name}"), ok=(202,)).json()
    console.print(f"deleting area {name} ({done['id']}): it is gone for every caller; a worker removes its data")


def _counts(logs: list[dict]) -> dict[str, int]:
    return {s: n for s in LOG_STATUSES if (n := sum(r["status"] == s for r in logs))}


# Map versions

def _map_line(m: dict) -> str:
    line = f"v{m['version']} {m['status']} ({m['source_format'] or 'format not yet detected'})"
    if m["reason"]:
        line += f": {m['reason']}"
    summary = m.get("summary") or {}
    if summary:
        line += " · " + ", ".join(f"{k} {v:g}" for k, v in summary.items() if isinstance(v, int | float))
    counts = summary.get("import_report", {}).get("counts", {})
    if any(counts.values()):
        line += f" · {counts.get('repaired', 0)} repaired, {counts.get('skipped', 0)} skipped"
    return line


@maps_app.command("put")
def maps_put(
    area: str = typer.Argument(...),
    file: Path = typer.Argument(..., exists=True, dir_okay=False,
                                help="Fleetcast JSON lane graph, CommonRoad XML(.gz) or Lanelet2 OSM"),
    fmt: str | None = typer.Option(None, "--format", help="fleetcast-json, commonroad or lanelet2 [default: detected]"),
    strict: bool = typer.Option(False, help="Reject the map where an element needs repairing or skipping"),
    projection: str | None = typer.Option(None, help="Lanelet2 lat/lon: a proj string, EPSG:326xx or WKT"),
    offset_x: float | None = typer.Option(None, help="Metres subtracted from the projected x"),
    offset_y: float | None = typer.Option(None, help="Metres subtracted from the projected y"),
    wait: bool = typer.Option(True, help="Wait until a worker has validated it"),
    as_json: bool = JSON, url: str | None = URL, key: str | None = KEY,
) -> None:
    """Upload a new map version; with --wait (the default), print what a tolerant import repaired or
    skipped, and exit 1 if the map is rejected."""
    c = client(url, key)
    row = c.upload_map(area, file, fmt, wait=False, strict=strict or None, projection=projection,
                       offset_x=offset_x, offset_y=offset_y)
    if wait:
        row = c.wait_map_settled(area, row["version"])
    if as_json:
        _emit(row)
    else:
        console.print(f"{file.name} → {area} map {_map_line(row)}")
        _print_import_report(row)
    if row["status"] == "rejected":
        raise typer.Exit(1)


def _print_import_report(row: dict) -> None:
    report = (row.get("summary") or {}).get("import_report") or {}
    for entry in report.get("repaired", []):
        console.print(f"  repaired {entry['element']} {entry['id']}: {entry['repair']}")
    for entry in report.get("skipped", []):
        console.print(f"  skipped {entry['element']} {entry['id']}: {entry['reason']}")
    counts = report.get("counts", {})
    listed = len(report.get("repaired", [])) + len(report.get("skipped", []))
    if sum(counts.values()) > listed:
        console.print(f"  … {sum(counts.values()) - listed} more (fleetcast maps show --json)")


@maps_app.command("list")
def maps_list(area: str = typer.Argument(...), as_json: bool = JSON, url: str | None = URL,
              key: str | None = KEY) -> None:
    """The area's map versions, oldest first (jobs use the newest valid one)."""
    rows = client(url, key).maps(area)
    if as_json:
        return _emit(rows)
    _table(f"{area}: map versions", ["version", "status", "format", "reason", "sha256", "created"],
           [[m["version"], m["status"], m["source_format"], m["reason"], m["sha256"][:12], m["created_at"][:19]]
            for m in rows])


@maps_app.command("show")
def maps_show(area: str = typer.Argument(...), version: int = typer.Argument(...), as_json: bool = JSON,
              url: str | None = URL, key: str | None = KEY) -> None:
    """One map version with its summary, or its rejection reason."""
    row = client(url, key).map_version(area, version)
    if as_json:
        return _emit(row)
    console.print(f"{area} map {_map_line(row)}")
    console.print(f"  sha256 {row['sha256']}, uploaded {row['created_at'][:19]}, options {row.get('import_options')}")
    _print_import_report(row)


# Logs

@logs_app.command("list")
def logs_list(
    area: str = typer.Argument(...),
    status: str | None = typer.Option(None, help="Only logs with this status: " + ", ".join(LOG_STATUSES)),
    as_json: bool = JSON, url: str | None = URL, key: str | None = KEY,
) -> None:
    """The area's logs with their status, and the reason where one was rejected."""
    if status is not None and status not in LOG_STATUSES:
        raise typer.BadParameter(f"must be one of {', '.join(LOG_STATUSES)}", param_hint="--status")
    rows = client(url, key).logs(area, status)
    if as_json:
        return _emit(rows)
    _table(f"{area}: logs" + (f" {status}" if status else ""),
           ["id", "file", "status", "reason", "MB", "road test"],
           [[r["id"], r["filename"], r["status"], r["reason"], f"{r['size_bytes'] / 1e6:.1f}", r["road_test_id"]]
            for r in rows])


@logs_app.command("show")
def logs_show(area: str = typer.Argument(...), log_id: str = typer.Argument(...), as_json: bool = JSON,
              url: str | None = URL, key: str | None = KEY) -> None:
    """One log: its status or rejection reason, its topics and its validation statistics."""
    row = client(url, key).log(area, log_id)
    if as_json:
        return _emit(row)
    reason = f": {row['reason']}" if row["reason"] else ""
    console.print(f"{row['filename']} ({row['id']}) {row['status']}{reason}")
    console.print(f"  {row['size_bytes']:,} bytes, sha256 {row['sha256']}, road test {row['road_test_id']}")
    for k, v in (row.get("stats") or {}).items():
        console.print(f"  {k}: {v}")


@logs_app.command("delete")
def logs_delete(area: str = typer.Argument(...), log_ids: list[str] = typer.Argument(...),
                yes: bool = typer.Option(False, "--yes", help="Do not ask for confirmation"),
                url: str | None = URL, key: str | None = KEY) -> None:
    """Delete logs with their blobs and feature tables. Bundles built from them stay, and their reports
    mark the logs deleted. Refused while a queued or running job reads a log."""
    c = client(url, key)
    if not yes:
        typer.confirm(f"Delete {len(log_ids)} log(s) of {area} and what was derived from them?", abort=True)
    for log_id in log_ids:
        c._check(c.http.delete(f"/v1/areas/{area}/logs/{log_id}"), ok=(204,))
        console.print(f"deleted log {log_id}")


# Jobs

@jobs_app.command("start")
def jobs_start(
    area: str = typer.Argument(...),
    models: list[str] = typer.Option(None, "--model", help="Model name (repeatable)"),
    eval_log: list[str] = typer.Option(None, "--eval-log", help="Held-out log id (repeatable)"),
    config: str = typer.Option("{}", help="Config overrides as JSON"),
    warm_start: str = typer.Option(None, "--warm-start", help="Bundle id of another area to start from"),
    base_area: list[str] = typer.Option(None, "--base-area",
                                        help="Another area whose valid logs join training: a base bundle (repeatable)"),
    follow_it: bool = typer.Option(True, "--follow/--no-follow"), as_json: bool = JSON,
    url: str | None = URL, key: str | None = KEY,
) -> None:
    """Start a job on the area's valid logs and follow its progress."""
    try:
        overrides = json.loads(config)
    except ValueError as e:
        raise typer.BadParameter(f"not JSON ({e})", param_hint="--config") from None
    c = client(url, key)
    job = c.start_job(area, models=models or None, eval_log_ids=eval_log or None, config=overrides,
                      warm_start_bundle_id=warm_start, base_areas=base_area or None)
    if not as_json:
        console.print(f"job {job['id']} queued: {len(job['train_log_ids'])} training log(s), "
                      f"{len(job['eval_log_ids'])} held out")
    if follow_it:
        job = c.follow_job(job["id"]) if as_json else follow(c, job["id"])
    if as_json:
        _emit(job)
    if follow_it and job["state"] != "succeeded":
        raise typer.Exit(1)


@jobs_app.command("list")
def jobs_list(area: str = typer.Argument(...), as_json: bool = JSON, url: str | None = URL,
              key: str | None = KEY) -> None:
    """The area's jobs, newest first."""
    rows = client(url, key).jobs(area)
    if as_json:
        return _emit(rows)
    _table(f"{area}: jobs", ["id", "state", "progress", "run", "models", "bundle", "reason", "created"],
           [[j["id"], j["state"], f"{j['progress']:.0%}", j["run"], len(j["models"]), j["bundle_id"], j["reason"],
             j["created_at"][:19]] for j in rows])


@jobs_app.command("cancel")
def jobs_cancel(job_id: str = typer.Argument(...), as_json: bool = JSON, url: str | None = URL,
                key: str | None = KEY) -> None:
    """Cancel a queued or running job; its finished stages stay as they are."""
    job = client(url, key).cancel_job(job_id)
    if as_json:
        return _emit(job)
    console.print(f"job {job_id}: {job['state']}")


@jobs_app.command("retry")
def jobs_retry(job_id: str = typer.Argument(...), follow_it: bool = typer.Option(False, "--follow/--no-follow"),
               as_json: bool = JSON, url: str | None = URL, key: str | None = KEY) -> None:
    """Run a failed or cancelled job again; stages that already succeeded are not redone."""
    c = client(url, key)
    job = c.retry_job(job_id)
    if follow_it:
        job = c.follow_job(job_id) if as_json else follow(c, job_id)
    if as_json:
        _emit(job)
    else:
        console.print(f"job {job_id}: {job['state']} (run {job['run']})")
    if follow_it and job["state"] != "succeeded":
        raise typer.Exit(1)
