"""Train and evaluate every model on real areas (NGSIM; ETH/UCY for pedestrians) through the service, as
a user would: import the scenarios, upload over HTTP, run a job on the embedded worker, print the
report tables.

    .venv/bin/python bench/ngsim_models.py --area lanker2 [--config '{"models": {...}}'] [--out report.json]
    .venv/bin/python bench/ngsim_models.py --area us101 --then lanker2   # second job warm-starts from the first
    .venv/bin/python bench/ngsim_models.py --area ethucy --models constant_velocity,kalman,pedestrian

The held-out logs are whole overlap groups (scenarios that share vehicles), about a quarter of the area,
so no vehicle of the evaluation appears in training. Figures go to docs/benchmarks.md with the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
from pathlib import Path

from embedded import embedded_service
from machine import describe

from api.cli.client import FleetcastClient
from api.cli.report_tables import report_tables, to_markdown

ROOT = Path(__file__).resolve().parents[1]
# Both NGSIM sites lie in this box in Los Angeles.
GEOFENCE = [[-118.40, 34.10], [-118.30, 34.10], [-118.30, 34.18], [-118.40, 34.18]]
AREAS = {"lanker2": "USA_Lanker-2_*.xml.gz", "lanker1": "USA_Lanker-1_*.xml.gz", "us101": "USA_US101-*.xml.gz",
         "ethucy": "*.txt"}  # ETH/UCY pedestrians: no map; one scene held out (--held-out-scene)


def held_out(groups: list[list[str]], share: float = 0.25) -> list[str]:
    """Whole overlap groups from the end of the sorted list until `share` of the logs is held out."""
    ordered = sorted((sorted(g) for g in groups), key=lambda g: g[0])
    total = sum(len(g) for g in ordered)
    out: list[str] = []
    for g in reversed(ordered):
        if len(out) >= share * total:
            break
        out += g
    return out


def run_pedestrian_area(c: FleetcastClient, data: Path, tmp: Path, body: dict, held: str) -> tuple[dict, str]:
    from core.importers.eth_ucy import import_eth_ucy

    scenes = import_eth_ucy(sorted((data.parent / "eth-ucy").glob(AREAS["ethucy"])), tmp / "ethucy")
    c.ensure_area("ethucy", GEOFENCE, (34.14, -118.36), "ETH/UCY pedestrian scenes")
    ids = {s.scene: c.upload_log("ethucy", s.log_path)["id"] for s in scenes}
    c.wait_logs("ethucy", list(ids.values()), timeout_s=600)
    job = c.start_job("ethucy", eval_log_ids=[ids[held]], **body)
    print(f"ethucy: {len(ids) - 1} training scenes, held out {held}; job {job['id']}", flush=True)
    job = c.follow_job(job["id"], timeout_s=6 * 3600, poll_s=5.0)
    if job["state"] != "succeeded":
        raise SystemExit(f"job failed: {json.dumps(job, indent=1)[:3000]}")
    return c.report(job["bundle_id"]), job["bundle_id"]


def run_area(c: FleetcastClient, area: str, data: Path, tmp: Path, body: dict, tile: bool = True
             ) -> tuple[dict, str]:
    from core.importers.commonroad_scenarios import import_commonroad
    from core.importers.commonroad_xml import map_id_of

    files = sorted(data.glob(AREAS[area]))
    # US-101 comes as 27 short road sections, each its own map id and frame: tiled side by side into one
    # map (core.importers.commonroad_scenarios), or, with --no-tiles, an area without a map.
    tiled = area if tile and len({map_id_of(f.name.split('.')[0]) for f in files}) > 1 else None
    imported = import_commonroad(files, tmp / area, tiled_area=tiled)
    c.ensure_area(area, GEOFENCE, (34.14, -118.36), f"NGSIM {area}")
    if len(imported) == 1:
        c.upload_map(area, imported[0].map_path)
        if tiled:
            print(f"{area}: its road sections tiled into one map", flush=True)
    else:
        print(f"{area}: {len(imported)} map ids; no map uploaded", flush=True)
    ids = {p.stem: c.upload_log(area, p)["id"] for a in imported for p in a.log_paths}
    c.wait_logs(area, list(ids.values()), timeout_s=600)
    eval_names = held_out([g for a in imported for g in a.overlap_groups])
    job = c.start_job(area, eval_log_ids=[ids[n] for n in eval_names], **body)
    print(f"{area}: {len(ids) - len(eval_names)} training logs, held out {sorted(eval_names)}; job {job['id']}",
          flush=True)
    job = c.follow_job(job["id"], timeout_s=6 * 3600, poll_s=5.0)
    if job["state"] != "succeeded":
        raise SystemExit(f"job failed: {json.dumps(job, indent=1)[:3000]}")
    print_bundle_cost(c, job["bundle_id"], tmp)
    return c.report(job["bundle_id"]), job["bundle_id"]


def print_bundle_cost(c: FleetcastClient, bundle_id: str, tmp: Path) -> None:
    """What the vehicles of the area will rank generated trajectories with, read from the signed-off
    bundle itself rather than from the report."""
    from core.bundles.archive import read_verified_bundle

    manifest, _ = read_verified_bundle(c.download_bundle(bundle_id, tmp / f"{bundle_id}.tar"))
    print(f"bundle v{manifest['version']} trajectory_cost: "
          f"{json.dumps({k: v for k, v in manifest['trajectory_cost'].items() if k != 'generation'})}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--area", choices=sorted(AREAS), default="lanker2")
    parser.add_argument("--then", choices=sorted(AREAS), help="a second area, warm-started from the first's bundle")
    parser.add_argument("--models", help="comma-separated; default every model")
    parser.add_argument("--config", default="{}", help="job config overrides (JSON)")
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/ngsim")
    parser.add_argument("--no-tiles", action="store_true",
                        help="an area of several map ids (US-101) trains without a map, not on its tiled sections")
    parser.add_argument("--out", type=Path, help="write the report(s) as JSON here")
    parser.add_argument("--held-out-scene", default="biwi_eth", help="ETH/UCY: the scene evaluated on")
    parser.add_argument("--keep", type=Path, help="run in this directory and keep it (the service's home, bundles "
                                                  "and sample predictions) instead of a temporary one")
    args = parser.parse_args()
    body = {"config": json.loads(args.config), "models": args.models.split(",") if args.models else None}
    if args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() if args.keep is None else contextlib.nullcontext(str(args.keep)) as tmp_name:
        tmp = Path(tmp_name)
        with embedded_service(tmp) as c:
            print(f"machine: {describe()}", flush=True)
            if args.area == "ethucy":
                first, bundle_id = run_pedestrian_area(c, args.data, tmp, body, args.held_out_scene)
            else:
                first, bundle_id = run_area(c, args.area, args.data, tmp, body, not args.no_tiles)
            reports = {args.area: first}
            if args.then:
                warm = {**body, "warm_start_bundle_id": bundle_id}
                reports[args.then], _ = run_area(c, args.then, args.data, tmp, warm, not args.no_tiles)
    for area, report in reports.items():
        print(f"\n## {area} (bundle v{report['bundle_version']})\n")
        for table in report_tables(report):
            print(to_markdown(table) + "\n")
    if args.out:
        args.out.write_text(json.dumps(reports, indent=1))


if __name__ == "__main__":
    main()
