"""Learning across areas, then adapting, on NGSIM through the service (docs/api.md, "Base bundles"):

    .venv/bin/python bench/base_bundle.py [--models constant_velocity,scene] [--config '{...}'] [--out r.json]

1. Lankershim-2, from scratch: its first bundle becomes the area's stable one.
2. A base job in Lankershim-1 that also trains on every US-101 log (`base_areas`): two areas, two kinds of
   road, one map and none.
3. Lankershim-2 again, warm-started from the base bundle: the report's adaptation table sets the base
   bundle zero-shot, the fine-tuned models and the from-scratch bundle side by side, on the same held-out
   logs (whole overlap groups, as bench/ngsim_models.py holds out).

Figures go to docs/benchmarks.md with the machine.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from embedded import embedded_service
from machine import describe
from ngsim_models import AREAS, GEOFENCE, held_out

from api.cli.client import FleetcastClient
from api.cli.report_tables import adaptation_table, report_tables, to_markdown

ROOT = Path(__file__).resolve().parents[1]


def upload_area(c: FleetcastClient, area: str, data: Path, tmp: Path) -> tuple[dict[str, str], list[str]]:
    """The area's scenarios uploaded (its map where it has one): log ids by name, and the held-out names."""
    from core.importers.commonroad_scenarios import import_commonroad

    imported = import_commonroad(sorted(data.glob(AREAS[area])), tmp / area)
    c.ensure_area(area, GEOFENCE, (34.14, -118.36), f"NGSIM {area}")
    if len(imported) == 1:
        c.upload_map(area, imported[0].map_path)
    ids = {p.stem: c.upload_log(area, p)["id"] for a in imported for p in a.log_paths}
    c.wait_logs(area, list(ids.values()), timeout_s=900)
    return ids, held_out([g for a in imported for g in a.overlap_groups])


def run(c: FleetcastClient, label: str, area: str, **spec: object) -> tuple[dict, str]:
    t0 = time.perf_counter()
    job = c.follow_job(c.start_job(area, **spec)["id"], timeout_s=6 * 3600, poll_s=5.0)
    if job["state"] != "succeeded":
        raise SystemExit(f"{label} failed: {json.dumps(job, indent=1)[:3000]}")
    print(f"{label}: job {job['id']} in {time.perf_counter() - t0:.0f} s, bundle {job['bundle_id']}", flush=True)
    return c.report(job["bundle_id"]), job["bundle_id"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", default="constant_velocity,scene")
    parser.add_argument("--config", default="{}", help="job config overrides (JSON), for all three jobs")
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/ngsim")
    parser.add_argument("--out", type=Path, help="write the three reports as JSON here")
    args = parser.parse_args()
    body = {"models": args.models.split(","), "config": json.loads(args.config)}
    with tempfile.TemporaryDirectory() as tmp_name, embedded_service(Path(tmp_name)) as c:
        tmp = Path(tmp_name)
        print(f"machine: {describe()}", flush=True)
        target, target_held = upload_area(c, "lanker2", args.data, tmp)
        own, own_held = upload_area(c, "lanker1", args.data, tmp)
        other, _ = upload_area(c, "us101", args.data, tmp)
        print(f"lanker2 {len(target)} logs (held out {sorted(target_held)}), lanker1 {len(own)} "
              f"(held out {sorted(own_held)}), us101 {len(other)}", flush=True)
        held = [target[n] for n in target_held]
        reports = {"scratch": run(c, "lanker2 from scratch", "lanker2", eval_log_ids=held, **body)[0]}
        reports["base"], base_id = run(c, "base: lanker1 + us101", "lanker1", base_areas=["us101"],
                                       eval_log_ids=[own[n] for n in own_held], **body)
        reports["adapted"], _ = run(c, "lanker2 fine-tuned from the base", "lanker2", eval_log_ids=held,
                                    warm_start_bundle_id=base_id, **body)
    for name in ("base", "adapted"):
        print(f"\n## {name} (bundle v{reports[name]['bundle_version']})\n")
        for table in report_tables(reports[name]):
            print(to_markdown(table) + "\n")
    table = adaptation_table(reports["adapted"])
    if table is not None:
        print(to_markdown(table))
    if args.out:
        args.out.write_text(json.dumps(reports, indent=1))


if __name__ == "__main__":
    main()
