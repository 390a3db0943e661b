"""A small HTTP client for the REST API, used by the client verbs and the demo."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx

from core.errors import FleetcastError


class ClientError(FleetcastError):
    kind = "client_error"


class FleetcastClient:
    def __init__(self, url: str, key: str | None, timeout_s: float = 60.0) -> None:
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.http = httpx.Client(base_url=url.rstrip("/"), headers=headers, timeout=timeout_s)

    def close(self) -> None:
        self.http.close()

    def _check(self, resp: httpx.Response, ok: tuple[int, ...] = (200, 201, 202)) -> httpx.Response:
        if resp.status_code not in ok:
            error = None
            try:
                body = resp.json()
                message = body.get("message", resp.text)
                error = body.get("error")
            except (ValueError, AttributeError):
                message = resp.text
            raise ClientError(f"{resp.request.method} {resp.request.url.path} → {resp.status_code}: {message}",
                              status=resp.status_code, error=error)
        return resp

    def get(self, path: str, **kw: Any) -> Any:
        return self._check(self.http.get(path, **kw)).json()

    def post(self, path: str, json: Any = None, **kw: Any) -> Any:
        return self._check(self.http.post(path, json=json, **kw)).json()

    # Areas and maps
    def areas(self) -> list[dict]:
        return self.get("/v1/areas")

    def area(self, name: str) -> dict:
        return self.get(f"/v1/areas/{name}")

    def create_area(self, body: dict[str, Any]) -> dict:
        return self.post("/v1/areas", body)

    def maps(self, area: str) -> list[dict]:
        return self.get(f"/v1/areas/{area}/maps")

    def map_version(self, area: str, version: int) -> dict:
        return self.get(f"/v1/areas/{area}/maps/{version}")

    def ensure_area(self, name: str, geofence: list[list[float]], origin: tuple[float, float],
                    description: str = "") -> dict:
        resp = self.http.get(f"/v1/areas/{name}")
        if resp.status_code == 200:
            return resp.json()
        return self.post("/v1/areas", {"name": name, "description": description, "geofence": geofence,
                                       "origin_lat": origin[0], "origin_lon": origin[1]})

    def upload_map(self, area: str, path: Path, fmt: str | None = None, wait: bool = True,
                   timeout_s: float = 600.0, **options: Any) -> dict:
        """Upload a map file, with import options (strict, projection, offset_x, offset_y) where given;
        with `wait`, poll until a worker has validated it, and raise ClientError with the reason if it
        was rejected."""
        params = {"format": fmt} if fmt else {}
        params |= {k: str(v).lower() if isinstance(v, bool) else v for k, v in options.items() if v is not None}
        with open(path, "rb") as fh:
            row = self._check(self.http.put(f"/v1/areas/{area}/map", content=fh, params=params)).json()
        return self.wait_map(area, row["version"], timeout_s) if wait else row

    def wait_map(self, area: str, version: int, timeout_s: float = 600.0) -> dict:
        """The version once valid; ClientError with the reason if it was rejected."""
        row = self.wait_map_settled(area, version, timeout_s)
        if row["status"] == "rejected":
            raise ClientError(f"map version {version} was rejected: {row['reason']}", area=area, version=version)
        return row

    def wait_map_settled(self, area: str, version: int, timeout_s: float = 600.0) -> dict:
        """The version once a worker has validated it, valid or rejected."""
        deadline = time.monotonic() + timeout_s
        while True:
            row = self.map_version(area, version)
            if row["status"] in ("valid", "rejected"):
                return row
            if time.monotonic() > deadline:
                raise ClientError("map still not validated", area=area, version=version, status=row["status"])
            time.sleep(0.3)

    # Logs
    def every(self, path: str, params: dict | None = None) -> list[dict]:
        """Every row of a paged list, following its `Link: rel="next"` pages (api/pagination.py)."""
        resp = self._check(self.http.get(path, params={**(params or {}), "limit": 1000}))
        rows: list[dict] = resp.json()
        while (url := resp.links.get("next", {}).get("url")) is not None:
            resp = self._check(self.http.get(url))  # the link carries the query, the cursor included
            rows += resp.json()
        return rows

    def logs(self, area: str, status: str | None = None) -> list[dict]:
        return self.every(f"/v1/areas/{area}/logs", {"status": status} if status else None)

    def log(self, area: str, log_id: str) -> dict:
        return self.get(f"/v1/areas/{area}/logs/{log_id}")

    def upload_log(self, area: str, path: Path, on_progress: Callable[[int], None] | None = None,
                   chunk_bytes: int = 1024 * 1024, **topics: str) -> dict:
        """Stream the file; `on_progress` gets the bytes sent so far after each chunk."""
        params = {"filename": Path(path).name, **{f"{k}_topic": v for k, v in topics.items() if v}}
        with open(path, "rb") as fh:
            body = _chunks(fh, chunk_bytes, on_progress)
            return self._check(self.http.post(f"/v1/areas/{area}/logs", content=body, params=params)).json()

    def wait_logs(self, area: str, ids: list[str], timeout_s: float = 300.0) -> list[dict]:
        deadline = time.monotonic() + timeout_s
        while True:
            mine = [self.log(area, i) for i in ids]  # each by id: the area's other logs cost nothing
            if all(row["status"] in ("valid", "rejected") for row in mine):
                return mine
            if time.monotonic() > deadline:
                raise ClientError("logs still not validated", pending=[r["id"] for r in mine])
            time.sleep(0.3)

    # Jobs
    def start_job(self, area: str, **spec: Any) -> dict:
        return self.post(f"/v1/areas/{area}/jobs", {k: v for k, v in spec.items() if v is not None})

    def jobs(self, area: str) -> list[dict]:
        return self.every(f"/v1/areas/{area}/jobs")

    def job(self, job_id: str) -> dict:
        return self.get(f"/v1/jobs/{job_id}")

    def cancel_job(self, job_id: str) -> dict:
        return self.post(f"/v1/jobs/{job_id}/cancel")

    def retry_job(self, job_id: str) -> dict:
        return self.post(f"/v1/jobs/{job_id}/retry")

    def follow_job(self, job_id: str, on_update: Callable[[dict], None] | None = None,
                   timeout_s: float = 3600.0, poll_s: float = 0.5) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            job = self.job(job_id)
            if on_update:
                on_update(job)
            if job["state"] in ("succeeded", "failed", "cancelled"):
                return job
            if time.monotonic() > deadline:
                raise ClientError("job did not finish in time", job=job_id, state=job["state"])
            time.sleep(poll_s)

    # Bundles
    def latest_bundle(self, area: str, etag: str | None = None) -> dict | None:
        headers = {"If-None-Match": etag} if etag else {}
        resp = self.http.get(f"/v1/areas/{area}/bundles/latest", headers=headers)
        if resp.status_code == 304:
            return None
        return self._check(resp).json()

    def download_bundle(self, bundle_id: str, out: Path, expected_sha256: str | None = None,
                        area: str | None = None, max_bytes: int | None = None) -> Path:
        """Stream the archive to `out`; with `expected_sha256`, a mismatch leaves nothing at `out`. With
        `area` and `expected_sha256` the archive is fetched by its hash; past `max_bytes` the download
        stops (a hostile server cannot fill the disk). A failed download leaves no partial file."""
        import hashlib

        tmp = out.with_suffix(out.suffix + ".part")
        digest = hashlib.sha256()
        path = f"/v1/areas/{area}/bundles/by-sha256/{expected_sha256}" if area and expected_sha256 else \
            f"/v1/bundles/{bundle_id}/archive"
        try:
            with self.http.stream("GET", path) as resp:
                self._check(resp)
                size = 0
                with open(tmp, "wb") as fh:
                    for block in resp.iter_bytes():
                        size += len(block)
                        if max_bytes is not None and size > max_bytes:
                            raise ClientError("bundle archive is larger than the signed latest document says",
                                              bundle=bundle_id, max_bytes=max_bytes)
                        digest.update(block)
                        fh.write(block)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        if expected_sha256 and digest.hexdigest() != expected_sha256:
            tmp.unlink(missing_ok=True)
            raise ClientError("downloaded bundle does not match its advertised sha256", bundle=bundle_id)
        tmp.replace(out)
        return out

    def report(self, bundle_id: str) -> dict:
        return self.get(f"/v1/bundles/{bundle_id}/report")


def _chunks(fh, size: int = 1024 * 1024, on_progress: Callable[[int], None] | None = None) -> Iterator[bytes]:  # noqa: ANN001
    sent = 0
    while block := fh.read(size):
        yield block
        sent += len(block)  # after the yield: the chunk has been handed to the connection
        if on_progress:
            on_progress(sent)
