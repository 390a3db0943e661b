"""Nothing orphaned, on the embedded default and on production (Postgres, Redis, moto's S3 server).

An API process that dies between writing a log's blob and its row leaves a blob that nothing names. That
end state is made here directly (the blob written where the dead process wrote it, no row), beside an
unfinished upload's part whose session is gone. `fleetcast sweep` removes both once they are older than
the grace period, while an upload of the same content as the first orphan runs at the same time: that
upload ends with its log valid and its blob in place. /metrics reports what the pass removed."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import threading
import time

from api.cli.client import FleetcastClient
from tests.support import straight_line_log, wait_for

GEOFENCE = [[-118.365, 34.135], [-118.355, 34.135], [-118.355, 34.145], [-118.365, 34.145]]
GRACE_S = 2.0


class _Blobs:
    """The service's storage, read and written as the service's own processes would."""

    def __init__(self, service) -> None:  # noqa: ANN001 - the e2e Service
        self.env = service.env
        self.root = service.home / "storage"
        self.s3 = None
        if service.env.get("FLEETCAST_STORAGE_BACKEND") == "s3":
            import boto3

            self.s3 = boto3.client("s3", endpoint_url=service.env["FLEETCAST_S3_ENDPOINT_URL"],
                                   region_name="us-east-1", aws_access_key_id="testing",
                                   aws_secret_access_key="testing")
            self.bucket = service.env["FLEETCAST_S3_BUCKET"]

    def put(self, key: str, data: bytes) -> None:
        if self.s3 is not None:
            self.s3.put_object(Bucket=self.bucket, Key=key, Body=data)
        else:
            (self.root / key).parent.mkdir(parents=True, exist_ok=True)
            (self.root / key).write_bytes(data)

    def exists(self, key: str) -> bool:
        if self.s3 is not None:
            return "Contents" in self.s3.list_objects_v2(Bucket=self.bucket, Prefix=key)
        return (self.root / key).is_file()


def test_orphans_are_swept_and_a_concurrent_upload_of_the_same_content_is_not_harmed(service, tmp_path):
    c = FleetcastClient(service.url, service.key)
    area = c.post("/v1/areas", {"name": "sweep", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    blobs = _Blobs(service)
    same = straight_line_log(tmp_path / "same.mcap", n_tracks=2, seconds=8.0, road_test_id="rt-sweep-same")
    data = same.read_bytes()
    sha = hashlib.sha256(data).hexdigest()
    orphan_same = f"logs/{area['id']}/{sha}.mcap"  # what the API died after writing
    orphan_other = f"logs/{area['id']}/{'e' * 64}.mcap"
    orphan_part = f"uploads/{'f' * 32}/part-000000000000000-deadbeef"  # a session that no longer exists
    for key in (orphan_same, orphan_other, orphan_part):
        blobs.put(key, data)
    time.sleep(GRACE_S + 1.0)  # all three are past the grace period now

    env = {**service.env}
    sweeps: list[subprocess.CompletedProcess] = []

    def sweep_until(stop: threading.Event) -> None:
        while not stop.is_set() or not sweeps:
            sweeps.append(subprocess.run([sys.executable, "-m", "api.cli.main", "sweep", "--grace-s", str(GRACE_S)],
                                         env=env, capture_output=True, text=True, timeout=120))

    stop = threading.Event()
    sweeper = threading.Thread(target=sweep_until, args=(stop,))
    sweeper.start()
    row = c.upload_log("sweep", same)  # the same content, while the sweeper runs
    stop.set()
    sweeper.join()
    assert all(s.returncode == 0 for s in sweeps), [s.stdout + s.stderr for s in sweeps]
    assert wait_for(lambda: c.get(f"/v1/areas/sweep/logs/{row['id']}")["status"] == "valid", 60, "validation")

    final = subprocess.run([sys.executable, "-m", "api.cli.main", "sweep", "--grace-s", str(GRACE_S)], env=env,
                           capture_output=True, text=True, timeout=120)
    assert final.returncode == 0, final.stdout + final.stderr
    assert blobs.exists(orphan_same)  # now the upload's blob: a row names it
    assert not blobs.exists(orphan_other) and not blobs.exists(orphan_part)
    removed = sum(int(s.stdout.split("removed ")[1].split(" ")[0]) for s in [*sweeps, final])
    assert removed == 2, [s.stdout for s in [*sweeps, final]]
    metrics = c.http.get("/metrics").text
    assert "fleetcast_sweeper_last_pass_timestamp_seconds" in metrics
    assert 'fleetcast_sweeper_removed{what="blobs"}' in metrics
