"""The metric report as tables (title, header, rows): the paper's Table I layout (ADE/FDE at 1 s and
3 s per model), Table II (per behaviour), per obstacle type, uncertainty, class models, training and the
zero-shot comparison. Rendered to the terminal (rich) and to Markdown from the same rows."""

from __future__ import annotations

from typing import Any

Table = tuple[str, list[str], list[list[str]]]


def _f(v: float | None, digits: int = 2) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _at(metrics: list[dict], horizon: float) -> dict | None:
    return next((m for m in metrics if abs(m["horizon_s"] - horizon) < 1e-9), None)


def _trajectory_models(metrics: dict[str, Any]) -> list[str]:
    return [n for n, r in metrics.items() if "overall" in r]


def table_one(metrics: dict[str, Any], subset: str, title: str) -> Table:
    header = ["model", "ADE 1 s", "FDE 1 s", "N 1 s", "ADE 3 s", "FDE 3 s", "N 3 s"]
    rows = []
    for name in _trajectory_models(metrics):
        cells = [name]
        for h in (1.0, 3.0):
            m = _at(metrics[name][subset], h) or {"ade_m": None, "fde_m": None, "count": 0}
            cells += [_f(m["ade_m"]), _f(m["fde_m"]), str(m["count"])]
        rows.append(cells)
    return title, header, rows


def _groups(metrics: dict[str, Any], key: str) -> list[str]:
    """The groups (behaviours, types) any trajectory model reports under `key`, in first-seen order."""
    groups: list[str] = []
    for name in _trajectory_models(metrics):
        groups += [g for g in metrics[name].get(key, {}) if g not in groups]
    return groups


def grouped_table(metrics: dict[str, Any], key: str, title: str, horizon: float = 3.0) -> Table | None:
    groups = _groups(metrics, key)
    if not groups:
        return None
    header = ["model"] + [f"{g} ADE/FDE (N)" for g in groups]
    rows = []
    for name in _trajectory_models(metrics):
        cells = [name]
        for g in groups:
            m = _at(metrics[name].get(key, {}).get(g, []), horizon)
            cells.append("—" if not m or not m["count"] else f"{_f(m['ade_m'])}/{_f(m['fde_m'])} ({m['count']})")
        rows.append(cells)
    return title, header, rows


def multimodal_table(metrics: dict[str, Any], subset: str, title: str, horizon: float = 3.0) -> Table:
    """Argoverse 2's figures: k = 1 (the most probable mode) and k = 6; a single-trajectory model has
    one mode, so its k = 6 columns repeat k = 1 (core/evaluation/metrics.py)."""
    header = ["model", "K", "minADE1", "minFDE1", "MR1", "minADE6", "minFDE6", "MR6", "brier-minFDE6", "N"]
    rows = []
    for name in _trajectory_models(metrics):
        m = _at(metrics[name][subset], horizon)
        if not m or not m["count"] or "min_fde6_m" not in m:
            rows.append([name] + ["—"] * 8 + [str(m["count"] if m else 0)])
            continue
        rows.append([name, str(m["modes"]), _f(m["min_ade1_m"]), _f(m["min_fde1_m"]), f"{m['miss_rate_1']:.1%}",
                     _f(m["min_ade6_m"]), _f(m["min_fde6_m"]), f"{m['miss_rate_6']:.1%}",
                     _f(m["brier_min_fde6_m"]), str(m["count"])])
    return title, header, rows


def grouped_multimodal_table(metrics: dict[str, Any], key: str, title: str, horizon: float = 3.0) -> Table | None:
    groups = _groups(metrics, key)
    if not groups:
        return None
    rows = []
    for name in _trajectory_models(metrics):
        cells = [name]
        for g in groups:
            m = _at(metrics[name].get(key, {}).get(g, []), horizon)
            cells.append("—" if not m or not m["count"] or "min_fde6_m" not in m else
                         f"{_f(m['min_fde6_m'])}/{m['miss_rate_6']:.0%} ({m['count']})")
        rows.append(cells)
    return title, ["model"] + [f"{g} minFDE6/MR6 (N)" for g in groups], rows


def uncertainty_table(metrics: dict[str, Any]) -> Table | None:
    rows = []
    for name, res in metrics.items():
        for u in res.get("uncertainty", []):
            if u["count"]:
                rows.append([name, f"{u['horizon_s']:g} s", _f(u["nll"]), f"{u['inside_1sigma']:.1%}",
                             f"{u['inside_2sigma']:.1%}", str(u["count"])])
    if not rows:
        return None
    return ("Uncertainty: NLL per point (nats, metres) and share of truth inside the 1σ / 2σ ellipse "
            "(calibrated: 39.3 % / 86.5 %)", ["model", "horizon", "NLL", "inside 1σ", "inside 2σ", "windows"], rows)


def class_table(metrics: dict[str, Any]) -> Table | None:
    rows = []
    for name, res in metrics.items():
        if "model" not in res:
            continue
        m, b = res["model"], res.get("baseline")
        rows.append([name, f"{m['top1_accuracy']:.1%}" if m.get("count") else "—", _f(m.get("nll"), 3),
                     b["name"] if b else "—", f"{b['top1_accuracy']:.1%}" if b and b.get("count") else "—",
                     _f(b.get("nll"), 3) if b else "—", str(m.get("count", 0))])
    if not rows:
        return None
    return ("Class models on held-out rows with a label", ["model", "top-1", "NLL", "baseline", "baseline top-1",
                                                           "baseline NLL", "N"], rows)


def training_table(report: dict[str, Any]) -> Table | None:
    rows = []
    for name, fit in (report.get("training", {}).get("fit") or {}).items():
        if "skipped" in fit:
            rows.append([name, "skipped: " + fit["skipped"], "", "", "", ""])
        elif "epochs_run" in fit:
            rows.append([name, fit.get("device", ""), f"{fit['epochs_run']} (best {fit['best_epoch']})",
                         str(fit.get("samples", "")), f"{fit.get('train_samples_per_s', 0):.0f}",
                         f"{fit.get('fit_seconds', fit.get('train_seconds', 0)):.0f} s"
                         + (" (warm start)" if fit.get("warm_started") else "")])
    if not rows:
        return None
    return "Training", ["model", "device", "epochs", "samples", "samples/s", "time"], rows


def adaptation_table(report: dict[str, Any]) -> Table | None:
    """A warm-started job on its own held-out rows: the source (base) bundle zero-shot, the models
    fine-tuned here, and the area's stable bundle where it was trained from scratch (evaluated on the
    same rows for promotion): what learning across areas and then adapting gains."""
    zs = report.get("zero_shot")
    if not zs:
        return None
    promotion = report.get("promotion") or {}
    scratch = promotion.get("stable_metrics") if promotion.get("stable_trained") == "from scratch" else None
    rows = []
    for name in _trajectory_models(zs["metrics"]):
        variants = [("source bundle, zero-shot", zs["metrics"][name]), ("fine-tuned here", report["metrics"].get(name))]
        if scratch and name in scratch:
            variants.insert(0, (f"from scratch (stable v{promotion.get('stable_version')})", scratch[name]))
        for label, res in variants:
            m = _at(res.get("moving", []), 3.0) if res else None
            rows.append([name, label, _f(m and m["ade_m"]), _f(m and m["fde_m"]), str(m["count"] if m else 0)])
    return (f"Adapting source bundle {zs['bundle_id'][:8]}: zero-shot, fine-tuned here"
            + (" and from scratch" if scratch else "") + " (moving, 3 s, this area's held-out logs)",
            ["model", "weights", "ADE 3 s", "FDE 3 s", "N"], rows)


def cost_table(report: dict[str, Any]) -> Table | None:
    """The area's tuned trajectory-cost θ beside Apollo's defaults and uniform θ on the tuning data's
    validation logs: how often each ranks the truth first, and how far its winner lands from it."""
    tuned = report.get("tuning", {}).get("trajectory_cost")
    if not tuned:
        return None
    if "skipped" in tuned:
        return ("Trajectory cost θ", ["θ", "note"], [["tuned", tuned["skipped"]]])
    rows = []

    def theta(t: dict[str, float]) -> str:
        return " / ".join(_f(t[k], 3) for k in ("acceleration", "centripetal", "collision"))

    ident = [k for k, v in tuned["identifiable"].items() if not v]
    note = f"margin {tuned['margin']}; {tuned['datums']['used']} datums" + (
        f"; {', '.join(ident)} not identifiable (set at Apollo's ratio)" if ident else "")
    rows.append(["tuned", theta(tuned["theta"]), _f(tuned["temperature"], 3), f"{tuned['rank_first']:.1%}",
                 _f(tuned["validation_distance_m"], 3), note])
    for name, b in tuned.get("baselines", {}).items():
        rows.append([name, theta(b["theta"]), _f(b["temperature"], 3), f"{b['rank_first']:.1%}",
                     _f(b.get("validation_distance_m"), 3), ""])
    return ("Trajectory cost θ (acceleration / centripetal / collision)",
            ["θ", "weights", "temperature", "truth ranked first", "winner's distance (m)", "note"], rows)


def report_tables(report: dict[str, Any]) -> list[Table]:
    metrics = report["metrics"]
    tables: list[Table | None] = [
        table_one(metrics, "moving", "Table I — ADE/FDE (m), obstacles moving > 1 m in 3 s"),
        table_one(metrics, "overall", "Table I — ADE/FDE (m), all obstacles"),
        multimodal_table(metrics, "moving", "Table I, multi-modal — Argoverse 2 metrics at 3 s (m; MR: minFDE > 2 m), "
                                            "obstacles moving > 1 m in 3 s"),
        multimodal_table(metrics, "overall", "Table I, multi-modal — Argoverse 2 metrics at 3 s, all obstacles"),
        grouped_table(metrics, "by_behaviour", "Table II — per behaviour, 3 s ADE/FDE (m) and N"),
        grouped_multimodal_table(metrics, "by_behaviour", "Table II, multi-modal — per behaviour, 3 s minFDE6 (m), "
                                                          "MR6 and N"),
        grouped_table(metrics, "by_type", "Per obstacle type, 3 s ADE/FDE (m) and N"),
        uncertainty_table(metrics), class_table(metrics), cost_table(report), training_table(report),
        adaptation_table(report)]
    skipped = [[n, r["skipped"]] for n, r in metrics.items() if "skipped" in r]
    if skipped:
        tables.append(("Not evaluated", ["model", "reason"], skipped))
    return [t for t in tables if t is not None]


def to_markdown(table: Table) -> str:
    title, header, rows = table
    lines = [f"**{title}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
