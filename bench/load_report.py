"""The load benchmark's (bench/load.py) result as a few lines of text for the terminal."""

from __future__ import annotations

from load_clients import MB


def summary(result: dict) -> str:
    p, u, m, c, t = result["poll"], result["upload"], result["memory"], result["cpu_s"], result["targets"]
    cfg = result["config"]
    pace = f"paced to {cfg['upload_rate_mb_s']:g} MB/s in all" if cfg["upload_rate_mb_s"] else "unpaced"
    budget = cfg.get("ingest_mb_per_s")
    pace += "; service ingest budget " + ("default (125 MB/s)" if budget is None else
                                          "off" if budget == 0 else f"{budget:g} MB/s")

    def mark(ok: bool) -> str:
        return "met" if ok else "MISSED"

    server = (f"server histogram: p50 ≤ {p['server_p50_le_ms']:g} ms, p99 ≤ {p['server_p99_le_ms']:g} ms, "
              f"{100 * p['server_share_within_100ms']:.1f}% within 100 ms" if p["server_p99_le_ms"] else "no histogram")
    lines = [
        f"machine: {result['machine']}",
        f"backend: {result['backend']}: {result['service']}",
        f"load: {cfg['seconds']} s, {cfg['pollers']} pollers (interval {cfg['poll_interval_s']} s) on {cfg['polled']}, "
        f"{cfg['uploads']} uploaders of {cfg['upload_mb']} MB bodies ({'one each' if cfg['once'] else 'repeated'}, "
        f"{pace})",
        f"poll: {p['requests']} requests ({p['per_s']:.0f}/s), {p['failures']} failed; p50 {p['p50_ms']:.1f} ms, "
        f"p99 {p['p99_ms']:.1f} ms, max {p['max_ms']:.0f} ms  [target p99 < 100 ms: {mark(t['poll_p99_under_100ms'])}]",
        f"      {server}; client loop lag p99 {p['client_loop_lag_p99_ms']:.1f} ms",
        f"upload: {u['succeeded']}/{u['uploads']} uploads, {u['bytes'] / MB:,.0f} MB in {u['wall_s']:.1f} s = "
        f"{u['throughput_mb_s']:.1f} MB/s  [target ≥ 100 MB/s: {mark(t['upload_at_least_100mb_s'])}]",
        f"memory: API RSS {m['api_rss_before_mib']:.0f} MiB before, peak {m['api_peak_rss_mib']:.0f} MiB "
        f"(+{m['api_rss_growth_mib']:.0f} MiB) [bounded: {mark(t['api_rss_bounded'])}]; worker peak "
        f"{m['worker_peak_rss_mib']:.0f} MiB; uploading client {m['uploader_client_peak_rss_mib']:.0f} MiB",
        f"cpu: API {c['api_user']:.1f} s user + {c['api_system']:.1f} s system, worker {c['worker']:.1f} s, "
        f"uploading client {c['uploader_client']:.1f} s; machine {100 * c['machine_busy_share']:.0f}% busy",
        f"checks: {result['checks']['verified']}/{result['checks']['uploads']} uploads listed with the client's "
        f"sha256 and size, blob sha256 verified on disk; log statuses {result['checks']['log_statuses']}  "
        f"[{mark(t['all_uploads_present_with_sha256'])}]",
    ]
    lines += [f"  problem: {x}" for x in result["checks"]["problems"]]
    lines += [f"  poll failure: {x}" for x in p["failure_examples"]]
    lines += [f"--- {name} (tail)\n{text}" for name, text in result["service_log_tails"].items()]
    return "\n".join(lines)
