"""Service settings shared by the API, the workers and storage: one object, `FLEETCAST_` prefix.

The defaults are the embedded setup (SQLite, Celery over SQLite, a local storage directory) so that a
fresh machine runs without Postgres, Redis or S3. Production sets the URLs (docs/deployment in README).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="FLEETCAST_", env_file=".env", extra="ignore")

    home_dir: Path = Path(".fleetcast")
    database_url: str = ""
    broker_url: str = ""
    result_backend: str = ""

    storage_backend: Literal["local", "s3"] = "local"
    # One JSON object per line with the job, stage and log ids (storage/logging_setup.py), or plain text.
    log_format: Literal["json", "text"] = "json"
    storage_dir: Path | None = None
    s3_endpoint_url: str | None = None
    s3_bucket: str = "fleetcast"
    s3_region: str = "us-east-1"
    s3_access_key_id: str | None = None
    s3_secret_access_key: str | None = None
    # The endpoint that vehicles and depots reach the bucket at, for presigned part URLs; None: the one
    # above (they differ behind a proxy, or in compose, where the service says http://s3:9000).
    s3_public_endpoint_url: str | None = None

    max_upload_bytes: int = 4 * 1024**3
    max_body_bytes: int = 1024 * 1024  # every request body but the log and map uploads (api/body_limit.py)
    # Upload bytes one API host reads per second, all uploads together (api/services/ingest_limit.py), so
    # streaming bodies leave CPU for status reads; 125 MB/s is what a 1 Gbit/s link carries. With Redis its
    # processes share one bucket there, under `ingest_budget_scope` (empty: the host name; hosts that name
    # the same scope share one budget); without, each of its `api_processes` keeps an even share. 0: off.
    ingest_mb_per_s: float = Field(125.0, ge=0)
    ingest_budget_scope: str = ""
    # API processes on this host (`fleetcast serve --api-processes` sets it for its processes).
    api_processes: int = Field(1, ge=1, le=64)
    # Invalid API keys one client address may send per minute before its keyed requests get 429
    # (api/auth_limits.py); 0 turns the limit off.
    auth_failures_per_minute: int = 20
    # Where those failures are counted for every API process and host; empty: the broker's Redis when the
    # broker is Redis, else each process counts its own (the embedded default).
    limits_redis_url: str = ""
    # Addresses (or CIDRs, comma-separated) of the reverse proxies whose X-Forwarded-For is believed.
    # Empty: none is, and every caller is the address it connects from (docs/api.md, "Security").
    trusted_proxies: str = ""
    upload_chunk_bytes: int = 1024 * 1024
    # Resumable uploads (docs/api.md, "Resumable uploads"): how long an unfinished one is kept after its
    # last part, the largest tus PATCH body (one part: what an interruption costs at most), the part size
    # of direct S3 uploads, and how many unfinished ones an area may have at once (each holds storage).
    upload_session_ttl_s: float = Field(24 * 3600.0, gt=0)
    upload_part_max_bytes: int = Field(64 * 1024**2, ge=1024)
    direct_part_bytes: int = Field(16 * 1024**2, ge=5 * 1024**2)
    max_open_uploads_per_area: int = Field(64, ge=1)
    # The sweeper (workers/sweeper.py): how often the reaper runs it, and how old a blob that no row names
    # must be before it is removed (longer than any upload takes between writing a blob and its row).
    sweeper_interval_s: float = Field(3600.0, gt=0)
    sweeper_grace_s: float = Field(3600.0, ge=0)
    # A presigned part URL's lifetime; a client asks again for the parts it has not sent yet.
    presigned_url_lifetime_s: int = Field(3600, ge=60, le=7 * 24 * 3600)
    # A map is parsed in a child process of the worker under these caps (workers/map_parse.py): address
    # space (Python and numpy take about 0.5 GiB of it) and wall time. The element limits of
    # docs/map-format.md keep every valid map well inside both.
    map_parse_memory_mib: int = Field(3072, ge=512)
    map_parse_timeout_s: float = Field(300.0, gt=0)
    # Queue the `train` stage goes to; `gpu` once GPU workers run (docker-compose profile `gpu`).
    train_queue: Literal["cpu", "gpu"] = "cpu"
    # A job's compute estimate (core/pipeline/budget.py: hours of one worker on the reference 2-core machine,
    # an upper bound) may not exceed this; an area's own job_budget_hours overrides it. 0 turns it off.
    job_budget_hours: float = Field(24.0, ge=0)
    # The largest training batch a job's model configs may ask for, as the activations it holds.
    job_batch_memory_gib: float = Field(16.0, ge=0)
    # Stage limits: soft below hard so a task can record why it stopped.
    stage_soft_time_limit_s: int = 3 * 3600
    stage_hard_time_limit_s: int = 3 * 3600 + 300
    # Longer than the longest stage, or Redis redelivers a running task to a second worker.
    broker_visibility_timeout_s: int = 4 * 3600
    # A stage whose worker keeps dying (out of memory, killed) is given up after this many attempts.
    stage_max_attempts: int = 3
    # A running stage's worker touches its heartbeat this often; the reaper (workers/reaper.py) fails a
    # stage whose heartbeat is older than the timeout (its worker died, or lost the database), and a
    # running job that waited longer than the pickup timeout for its next stage to start (its message
    # was lost, say by a broker restart without persistence). The pickup timeout must exceed the
    # longest wait behind other jobs' stages in the queue.
    stage_heartbeat_interval_s: float = 15.0
    stage_heartbeat_timeout_s: float = 300.0
    stage_pickup_timeout_s: float = 6 * 3600.0
    reaper_interval_s: float = 30.0  # 0 turns the reaper off in this process

    bootstrap_admin_key_file: Path | None = None

    # Bundle signing (docs/bundle-format.md): an Ed25519 private key as PEM text (a secret), or a PEM
    # file; without either, one is generated on first start into <home_dir>/signing-key.pem.
    signing_key_pem: SecretStr | None = None
    signing_key_file: Path | None = None
    # Key rotation records (JSON list, oldest first; `fleetcast rotate-signing-key` writes one), served to
    # vehicles so that one trusting an old key can follow the chain to the current one.
    signing_key_rotations_file: Path | None = None
    # Auto-promotion tolerances (core/evaluation/promotion.py). Server settings, not job config: whoever
    # may start a job must not be able to loosen what reaches the fleet.
    promotion_relative_tolerance: float = 0.05
    promotion_absolute_tolerance_m: float = 0.02
    promotion_min_behaviour_count: int = 20
    bundle_lifetime_days: int = 90  # a manifest's `expires`: a vehicle refuses it after this
    # Optional experiment tracking (workers/tracking.py): every bundle a run and a registered model version.
    mlflow_tracking_uri: str | None = None
    latest_lifetime_s: int = 3600  # the signed "latest" document's lifetime (freeze-attack bound)
    # Dashboard sessions (api/dashboard/session.py): the cookie is signed with this secret, or with one
    # generated on first use into <home_dir>/dashboard-secret; set it when several API replicas serve
    # the dashboard, so a session made by one is accepted by the others.
    dashboard_secret: SecretStr | None = None
    dashboard_session_hours: float = 8.0

    @model_validator(mode="after")
    def _embedded_defaults(self) -> Settings:
        home = self.home_dir.resolve()
        if not self.database_url:
            self.database_url = f"sqlite:///{home / 'fleetcast.db'}"
        if not self.broker_url:
            self.broker_url = f"sqla+sqlite:///{home / 'broker.db'}"
        if not self.result_backend:
            self.result_backend = f"db+sqlite:///{home / 'results.db'}"
        if self.storage_dir is None:
            self.storage_dir = home / "storage"
        if self.bootstrap_admin_key_file is None:
            self.bootstrap_admin_key_file = home / "admin-key.txt"
        if self.signing_key_file is None:
            self.signing_key_file = home / "signing-key.pem"
        return self

    @property
    def is_embedded(self) -> bool:
        return self.database_url.startswith("sqlite")

    def sqlite_files(self) -> list[Path]:
        """The embedded setup's SQLite database files (database, broker, result backend), where used."""
        urls = (self.database_url, self.broker_url, self.result_backend)
        return [Path(u.split("sqlite:///", 1)[1]) for u in urls if "sqlite:///" in u]


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()


def limits_redis_url(settings: Settings) -> str:
    """Where the limits shared by every API process and host are kept (failed keys, the ingest budget):
    `limits_redis_url`, else the broker's Redis when the broker is Redis; empty: each process keeps its own."""
    if settings.limits_redis_url:
        return settings.limits_redis_url
    return settings.broker_url if settings.broker_url.startswith(("redis://", "rediss://")) else ""
