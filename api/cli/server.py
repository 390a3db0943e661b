"""Server verbs: serve (API plus, by default, a worker), worker, migrate, keys."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import typer
from rich.console import Console
from rich.table import Table

from storage.settings import get_settings

console = Console()
keys_app = typer.Typer(help="Manage API keys (direct database access; run on the server).", no_args_is_help=True)


def prepare_service(migrate: bool = True, owns_workers: bool = False) -> str | None:
    """Start-up: migrate, clean partial uploads, and create the first admin key once. With
    `owns_workers` (the embedded service, whose worker is the only one), stages left running by a
    previous stop are failed with a reason so that they can be retried. Returns a new admin key."""
    from storage.api_keys import create_key, list_keys
    from storage.db import session_scope
    from storage.migrate import upgrade_to_head

    settings = get_settings()
    settings.home_dir.mkdir(parents=True, exist_ok=True)
    for path in settings.sqlite_files():
        # Created owner-only before SQLite or Celery opens them (they hold every key's hash and the jobs);
        # SQLite gives its journal files the database file's mode.
        path.parent.mkdir(parents=True, exist_ok=True)
        os.close(os.open(path, os.O_CREAT | os.O_WRONLY, 0o600))
        path.chmod(0o600)
    if migrate:
        upgrade_to_head(settings.database_url)
    from workers.celery_app import declare_queues
    from workers.reaper import clean_temporaries

    clean_temporaries(settings)
    declare_queues()
    if owns_workers:
        from storage.repositories import fail_interrupted_jobs

        with session_scope() as s:
            n = fail_interrupted_jobs(s, "interrupted: the service stopped while it ran; retry the job")
        if n:
            console.print(f"[yellow]{n} job(s) were interrupted by the last stop; they are marked failed "
                          "and can be retried")
    with session_scope() as s:
        if list_keys(s):
            return None
        _, token = create_key(s, "admin", ["*"], name="bootstrap admin")
    key_file = settings.bootstrap_admin_key_file
    key_file.parent.mkdir(parents=True, exist_ok=True)
    key_file.write_text(token + "\n")
    key_file.chmod(0o600)
    return token


def worker_command(queues: str, concurrency: int, loglevel: str = "info", quiet: bool = False) -> list[str]:
    # --quiet drops Celery's start-up banner, which would bury the embedded service's own output.
    return [sys.executable, "-m", "celery", "-A", "workers.celery_app:celery_app", *(["--quiet"] if quiet else []),
            "worker",
            "-Q", queues, "--concurrency", str(concurrency), "--loglevel", loglevel, "--without-gossip",
            "--without-mingle"]


def serve(
    host: str = typer.Option("127.0.0.1", help="Interface to bind"),
    port: int = typer.Option(8000, help="Port"),
    worker: bool = typer.Option(True, "--worker/--no-worker", help="Also run a worker (embedded setup)"),
    migrate: bool = typer.Option(True, "--migrate/--no-migrate", help="Run migrations first"),
    concurrency: int = typer.Option(1, help="Embedded worker processes"),
    api_processes: int = typer.Option(1, "--api-processes", min=1,
                                      help="API processes (uvicorn workers) sharing the port; status reads stop "
                                           "queueing behind uploads in one process"),
) -> None:
    """Start the API (and an embedded worker). Prints the URL and, on first start, the admin key."""
    import uvicorn

    from api.http_limits import BoundedHttpToolsProtocol

    settings = get_settings()
    token = prepare_service(migrate=migrate, owns_workers=worker and settings.is_embedded)
    url = f"http://{host}:{port}"
    console.print(f"[bold green]Fleetcast[/bold green] serving at {url}  (docs: {url}/docs)")
    where = settings.storage_dir if settings.storage_backend == "local" else settings.s3_bucket
    console.print(f"database {settings.database_url}  broker {settings.broker_url}  "
                  f"storage {settings.storage_backend}:{where}")
    if token:
        console.print(f"[bold yellow]Admin API key (shown once, also in {settings.bootstrap_admin_key_file}):")
        print(token, flush=True)  # plain print: a terminal-width wrap must never split the key
    from storage.signing_keys import signing_key

    key = signing_key(settings)  # generated now on a first start, so vehicles can be provisioned
    console.print(f"bundle signing key {key.key_id} (provision vehicles with `fleetcast signing-keys --out K.pem`)")
    proc = None
    if worker:
        proc = subprocess.Popen(worker_command("cpu,gpu", concurrency, "warning", quiet=True), env=os.environ.copy(),
                                preexec_fn=_die_with_parent)

        def stop(signum: int, _frame: object) -> None:
            # uvicorn restores this handler after its own shutdown and re-raises the signal, so this is
            # where the embedded worker is stopped; a `finally` would never run.
            _stop_worker(proc)
            sys.exit(128 + signum)

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
    from workers.reaper import ReaperThread

    reaper = ReaperThread(settings).start()
    try:
        from storage.logging_setup import configure_logging

        configure_logging(settings.log_format)
        os.environ.update(ingest_share_env(api_processes))
        # log_config=None keeps the handler above: uvicorn's own loggers propagate to it.
        # X-Forwarded-For only from the configured proxies: uvicorn's default believes 127.0.0.1, so
        # anything on the host could pick the address the failed-auth limiter counts.
        proxies = [p.strip() for p in settings.trusted_proxies.split(",") if p.strip()]
        uvicorn.run("api.app:app", host=host, port=port, log_level="warning", log_config=None,
                    workers=api_processes, proxy_headers=bool(proxies), forwarded_allow_ips=proxies or None,
                    http=BoundedHttpToolsProtocol)
    finally:
        reaper.stop()
        if proc is not None:
            _stop_worker(proc)


def ingest_share_env(api_processes: int) -> dict[str, str]:
    """The ingest budget is the host's: its API processes (which read the environment) share one bucket in
    Redis, or each keep an even share without it (api/services/ingest_limit.py)."""
    return {"FLEETCAST_API_PROCESSES": str(api_processes)}


def _stop_worker(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _die_with_parent() -> None:
    """Linux: the embedded worker gets SIGTERM when `serve` dies, even by SIGKILL."""
    import ctypes

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass  # not Linux: the signal handlers above still stop the worker on a normal stop


def worker(
    queues: str = typer.Option("cpu", help="Comma-separated queues: cpu, gpu"),
    concurrency: int = typer.Option(1, help="Worker processes"),
    loglevel: str = typer.Option("info"),
) -> None:
    """Run a Celery worker on the given queues (prefetch 1, late acks)."""
    os.execv(sys.executable, worker_command(queues, concurrency, loglevel))


def migrate() -> None:
    """Apply database migrations up to the latest revision."""
    from storage.migrate import upgrade_to_head

    upgrade_to_head(get_settings().database_url)
    console.print("database is at the latest revision")


def sweep(grace_s: float | None = typer.Option(None, "--grace-s", min=0.0,
                                            help="Age a blob without a row must reach [default: "
                                                 "FLEETCAST_SWEEPER_GRACE_S]")) -> None:
    """Run the sweeper once, now: blobs that no row names and temporaries of dead processes go
    (the reaper runs it every FLEETCAST_SWEEPER_INTERVAL_S)."""
    from workers.reaper import clean_temporaries
    from workers.sweeper import sweep as run_sweep

    settings = get_settings()
    if grace_s is not None:
        settings = settings.model_copy(update={"sweeper_grace_s": grace_s})
    r = run_sweep(settings, clean_temporaries(settings))
    console.print(f"swept {r.blobs_seen} blob(s) in {r.seconds:.1f} s: removed {r.blobs_removed} "
                  f"({r.bytes_removed:,} bytes) that no row names, and {r.temp_files_removed} temporary file(s)")


@keys_app.command("create")
def keys_create(
    role: str = typer.Option(..., help="admin, uploader or vehicle"),
    areas: str = typer.Option(..., help="Comma-separated area names, or '*' for all"),
    name: str = typer.Option("", help="A label for this key"),
) -> None:
    """Create a key and print it once; only its hash is stored."""
    from storage.api_keys import create_key
    from storage.db import session_scope

    with session_scope() as s:
        row, token = create_key(s, role, [a.strip() for a in areas.split(",") if a.strip()], name)
        console.print(f"key id {row.id}  prefix {row.prefix}  role {row.role}  areas {','.join(row.areas)}")
    print(token)


@keys_app.command("list")
def keys_list() -> None:
    from storage.api_keys import list_keys
    from storage.db import session_scope

    table = Table("id", "prefix", "name", "role", "areas", "created", "revoked")
    with session_scope() as s:
        for k in list_keys(s):
            table.add_row(k.id, k.prefix, k.name, k.role, ",".join(k.areas), k.created_at.isoformat(timespec="seconds"),
                          k.revoked_at.isoformat(timespec="seconds") if k.revoked_at else "")
    console.print(table)


@keys_app.command("revoke")
def keys_revoke(key: str = typer.Argument(..., help="Key id or prefix")) -> None:
    from storage.api_keys import revoke_key
    from storage.db import session_scope

    with session_scope() as s:
        row = revoke_key(s, key)
        console.print(f"revoked key {row.id} ({row.prefix})")
