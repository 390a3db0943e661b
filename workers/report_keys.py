"""Where the package stage stores what sits beside a bundle's report; the dashboard reads it from there
without loading the stage code."""

from __future__ import annotations


def samples_blob_key(report_key: str) -> str:
    """Blob key of the sample predictions stored beside the bundle report at `report_key`."""
    return report_key.removesuffix(".report.json") + ".samples.json"
