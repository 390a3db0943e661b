"""Terminal rendering of job progress and metric reports (rich)."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    DownloadColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
    TransferSpeedColumn,
)
from rich.table import Column, Table

from api.cli.report_tables import report_tables

console = Console()


class JobProgressDisplay:
    """One progress bar per stage, updated from `GET /v1/jobs/{id}` polls."""

    def __init__(self) -> None:
        self.progress = Progress(
            TextColumn("{task.fields[stage]}", table_column=Column(no_wrap=True, min_width=9)),
            BarColumn(bar_width=20), TaskProgressColumn(),
            TextColumn("{task.fields[state]}", table_column=Column(no_wrap=True, min_width=9)),
            TextColumn("{task.fields[info]}", table_column=Column(overflow="ellipsis", no_wrap=True)),
            TimeElapsedColumn(), console=console)
        self.tasks: dict[str, Any] = {}

    def __enter__(self) -> JobProgressDisplay:
        self.progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self.progress.__exit__(*exc)

    def update(self, job: dict) -> None:
        for st in job["stages"]:
            info = ", ".join(f"{k}={v}" for k, v in st["counters"].items() if not isinstance(v, dict | list))
            if st["reason"]:
                info = st["reason"]
            if st["name"] not in self.tasks:
                self.tasks[st["name"]] = self.progress.add_task("", total=1.0, stage=st["name"],
                                                                state=st["state"], info=info)
            self.progress.update(self.tasks[st["name"]], completed=st["progress"], state=st["state"],
                                 info=info[:70])


def upload_progress() -> Progress:
    """One bar per file being uploaded: bytes sent, rate and time left."""
    return Progress(TextColumn("{task.description}", table_column=Column(no_wrap=True, overflow="ellipsis")),
                    BarColumn(bar_width=30), DownloadColumn(), TransferSpeedColumn(), TimeRemainingColumn(),
                    console=console)


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v:.2f}"


def print_report(report: dict) -> None:
    console.print(f"[bold]Area {report['area']} — bundle v{report['bundle_version']}[/bold] "
                  f"(job {report['job_id']}, code {report['code_version']})")
    split = report["split"]
    console.print(f"Split by log: {len(split['train_logs'])} training, {len(split['eval_logs'])} held out: "
                  + ", ".join(r["road_test_id"] for r in split["eval_logs"]))
    console.print(f"Evaluation windows: {report['evaluation']['windows']} "
                  f"(one per obstacle every {report['evaluation']['stride_steps'] / 10:g} s)")
    for title, header, rows in report_tables(report):
        table = Table(title=title)
        for k, name in enumerate(header):
            table.add_column(name, justify="left" if k == 0 else "right", no_wrap=k == 0, overflow="fold")
        for row in rows:
            table.add_row(*row)
        console.print(table)
    labels = report.get("labels", {})
    if "behaviour" in labels:
        counts = ", ".join(f"{k} {v}" for k, v in sorted(labels["behaviour"].items()) if v)
        console.print(f"Automatic labels on {labels['samples']} obstacle samples — behaviour: {counts}; "
                      f"priority: " + ", ".join(f"{k} {v}" for k, v in labels["priority"].items() if v)
                      + f"; valid lane assignment {labels['lane_valid_share']:.1%}")
    elif "skipped" in labels:
        console.print(f"Labels: {labels['skipped']}")
    for model, t in report.get("tuning", {}).items():
        if "chosen" in t:
            edge = " — at the edge of the grid; consider widening it" if t.get("at_grid_edge") else ""
            console.print(f"Tuned {model}.{t['parameter']} = {t['chosen']} on {t['windows']} training windows "
                          f"({t['objective']}){edge}")
