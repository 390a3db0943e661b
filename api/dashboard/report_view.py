"""The report page's content: the bundle's metric report and sample predictions from the blob store,
the report's tables in the CLI's layout (api/cli/report_tables.py: Table I, Table II per behaviour,
...), and the plots. A bundle's report never changes (its key is the archive's hash), so plots are
cached by that key."""

from __future__ import annotations

import json
from functools import lru_cache
from typing import Any

from api.cli.report_tables import report_tables
from api.dashboard.plots import horizon_series, horizon_svg
from api.dashboard.sample_plots import sample_png
from storage import artifact_keys
from storage.blobs import get_blob_store
from storage.models import Bundle


def load_report(bundle: Bundle) -> dict[str, Any]:
    return _report(bundle.report_key)


def load_samples(bundle: Bundle) -> dict[str, Any] | None:
    """The sample document, or None for a bundle made before samples were recorded."""
    return _samples(bundle.report_key)


def page_context(bundle: Bundle) -> dict[str, Any]:
    report = load_report(bundle)
    samples = load_samples(bundle)
    tables = report_tables(report)
    behaviour_table = next((t for t in tables if t[0].startswith("Table II")), None)
    tables = [t for t in tables if t is not behaviour_table]
    shown = [] if samples is None else [
        {"index": i, "obstacle_id": s["obstacle_id"], "behaviour": s["behaviour"] or "—", "type": s["type"],
         "road_test_id": s["road_test_id"], "models": sorted(s["predictions"]), "intentions": _intentions(s)}
        for i, s in enumerate(samples["samples"])]
    return {"report": report, "behaviour_table": behaviour_table, "tables": tables, "samples": shown,
            "samples_doc": samples}


def _intentions(sample: dict[str, Any]) -> list[tuple[str, float]]:
    """The intentions of the generated top-k with their summed probability, most likely first."""
    total: dict[str, float] = {}
    for gen in sample.get("generated") or []:
        total[gen["intention"]] = total.get(gen["intention"], 0.0) + gen["probability"]
    return sorted(total.items(), key=lambda kv: -kv[1])


@lru_cache(maxsize=64)
def horizon_plot(report_key: str) -> bytes:
    return horizon_svg(_report(report_key)["metrics"])


@lru_cache(maxsize=128)
def sample_plot(report_key: str, index: int) -> bytes | None:
    doc = _samples(report_key)
    if doc is None or not 0 <= index < len(doc["samples"]):
        return None
    # The horizon plot's models, so that a model has one colour on the whole page.
    names = list(horizon_series(_report(report_key)["metrics"]))
    return sample_png(doc["samples"][index], doc["step_s"], int(doc["view"]["output_px"]), names)


@lru_cache(maxsize=16)
def _report(report_key: str) -> dict[str, Any]:
    return json.loads(get_blob_store().get_bytes(report_key))


@lru_cache(maxsize=16)
def _samples(report_key: str) -> dict[str, Any] | None:
    store, key = get_blob_store(), artifact_keys.bundle_samples(report_key)
    return json.loads(store.get_bytes(key)) if store.exists(key) else None
