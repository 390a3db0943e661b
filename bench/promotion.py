"""Auto-promotion on real data: a first NGSIM job becomes stable; a second one trained on a tiny subset of
the training logs (one log, one epoch) is evaluated with the stable bundle on the same held-out logs and
stays a candidate, with the reason (docs/bundle-format.md, "Channels and promotion").

    .venv/bin/python bench/promotion.py [--area lanker2]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from embedded import embedded_service
from machine import describe
from ngsim_models import AREAS, GEOFENCE, held_out

ROOT = Path(__file__).resolve().parents[1]
MODELS = ["constant_velocity", "kalman", "lstm"]
LSTM = {"epochs": 6, "max_train_samples": 20000}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--area", default="lanker2")
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared/data/ngsim")
    args = ap.parse_args()
    from core.importers.commonroad_scenarios import import_commonroad

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        with embedded_service(tmp) as c:
            print(f"machine: {describe()}", flush=True)
            (imported,) = import_commonroad(sorted(args.data.glob(AREAS[args.area])), tmp / args.area)
            c.ensure_area(args.area, GEOFENCE, (34.14, -118.36), f"NGSIM {args.area}")
            c.upload_map(args.area, imported.map_path)
            ids = {p.stem: c.upload_log(args.area, p)["id"] for p in imported.log_paths}
            c.wait_logs(args.area, list(ids.values()), timeout_s=600)
            evals = [ids[n] for n in held_out(imported.overlap_groups)]
            train = sorted(set(ids.values()) - set(evals))
            runs = [("full", train, LSTM), ("tiny subset", train[:1], {"epochs": 1, "max_train_samples": 500})]
            for label, logs, lstm in runs:
                job = c.start_job(args.area, log_ids=logs + evals, eval_log_ids=evals, models=MODELS,
                                  config={"models": {"lstm": lstm}})
                job = c.follow_job(job["id"], timeout_s=3 * 3600, poll_s=5.0)
                if job["state"] != "succeeded":
                    raise SystemExit(f"{label} job failed: {json.dumps(job)[:2000]}")
                report = c.report(job["bundle_id"])
                at3 = {m: next(r for r in report["metrics"][m]["overall"] if r["horizon_s"] == 3.0)
                       for m in MODELS}
                print(f"\n{label}: {len(logs)} training logs -> bundle v{report['bundle_version']}; 3 s ADE/FDE "
                      + ", ".join(f"{m} {r['ade_m']:.3f}/{r['fde_m']:.3f}" for m, r in at3.items()))
                shown = {k: v for k, v in report["promotion"].items() if k != "stable_metrics"}
                print(f"  promotion: {json.dumps(shown)}")
            stable = c.latest_bundle(args.area)
            newest = c.get(f"/v1/areas/{args.area}/bundles/latest", params={"channel": "candidate"})
            print(f"\nstable: v{stable['version']} ({stable['channel']}); newest: v{newest['version']} "
                  f"({newest['channel']}: {newest['promotion']['action']})")
            print("channel history:")
            for e in c.get(f"/v1/areas/{args.area}/bundles/channels"):
                print(f"  #{e['seq']} v{e['version']} {e['channel']:9} {e['action']:15} {e['reason'][:160]}")


if __name__ == "__main__":
    main()
