"""What a stage body works with: the job's spec and config parsed once, its logs, the area's map (and
each base log's own area map), the stores, and where each artifact of the job lives
(storage/artifact_keys.py)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

from core.errors import ConfigError
from core.logs.contract import DriveLog, Topics
from core.logs.reader import read_log
from core.maps.index import MapIndex
from core.maps.json_format import parse_lane_graph_json
from core.maps.model import LaneGraph
from core.pipeline.config import JobConfig
from core.pipeline.spec import JobSpec
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import BlobStore
from storage.db import session_scope
from storage.feature_store import FeatureStore
from storage.models import MapVersion
from workers.progress import StageProgress

_UNREAD = object()


@dataclass(slots=True)
class LogRef:
    id: str
    sha256: str
    blob_key: str
    road_test_id: str
    topics: dict[str, str]
    map_version_id: str | None = None  # the map the log is read on: its own area's (JobSpec.map_of)


@dataclass(frozen=True, slots=True)
class AreaMap:
    sha256: str
    graph: LaneGraph
    index: MapIndex


@dataclass(slots=True)
class StageContext:
    job_id: str
    run: int
    area_id: str
    area_name: str
    spec: JobSpec
    cfg: JobConfig
    train_logs: list[LogRef]
    eval_logs: list[LogRef]
    blobs: BlobStore
    progress: StageProgress
    # The job's map, read once per stage run: every log's keys and rows ask for it.
    _area_map: AreaMap | None | object = _UNREAD
    # A base job's other areas' maps by version id, likewise read once per stage run.
    _base_maps: dict[str, AreaMap | None] = field(default_factory=dict)

    @property
    def own_train_logs(self) -> list[LogRef]:
        """The training logs of the job's own area (a base job's others are on other maps)."""
        return [r for r in self.train_logs if r.id not in self.spec.base_logs]

    @property
    def features(self) -> FeatureStore:
        return FeatureStore(self.blobs)

    @property
    def all_logs(self) -> list[LogRef]:
        return self.train_logs + self.eval_logs

    def log(self, log_id: str) -> LogRef:
        found = next((r for r in self.all_logs if r.id == log_id), None)
        if found is None:
            raise ConfigError("log is not part of the job", job=self.job_id, log=log_id)
        return found

    def drive_log(self, log: LogRef) -> DriveLog:
        with self.blobs.local_copy(log.blob_key) as path:
            return read_log(path, Topics(**log.topics), name=f"log {log.id}")

    def area_map(self) -> AreaMap | None:
        """The map version the job was created with, or None when the area had no map then."""
        if self._area_map is _UNREAD:
            self._area_map = self._read_area_map()
        return self._area_map  # type: ignore[return-value]

    def map_for(self, log: LogRef) -> AreaMap | None:
        """The map a log is annotated and read on: the job's, or a base log's own area's."""
        if log.map_version_id == self.spec.map_version_id:
            return self.area_map()
        if log.map_version_id not in self._base_maps:
            self._base_maps[log.map_version_id] = self._read_map(log.map_version_id)
        return self._base_maps[log.map_version_id]

    def _read_area_map(self) -> AreaMap | None:
        return self._read_map(self.spec.map_version_id)

    def _read_map(self, map_id: str | None) -> AreaMap | None:
        if not map_id:
            return None
        with session_scope() as s:
            row = s.get(MapVersion, map_id)
            if row is None:
                raise ConfigError("the job's map version no longer exists", job=self.job_id, map_version=map_id)
            key, sha = row.blob_key, row.sha256
        return _load_map(key, sha, self.blobs)

    # Where the job's artifacts live: every stage asks here, none computes another stage's keys.
    def feature_hashes(self, log: LogRef) -> dict[str, str]:
        amap = self.map_for(log)
        return artifact_keys.feature_hashes(self.cfg, log.topics, amap.sha256 if amap is not None else None)

    def models_prefix(self, stage: str) -> str:
        maps = [(m.sha256 if m is not None else None) for m in map(self.map_for, self.train_logs)]
        return artifact_keys.models_prefix(stage, self.cfg, [(r.sha256, r.topics) for r in self.train_logs],
                                           self.spec.warm_start_bundle_id, maps)

    def evaluation_key(self) -> str:
        return artifact_keys.evaluation_report(self.models_prefix("tune"), [r.sha256 for r in self.eval_logs])

    def samples_key(self) -> str:
        return artifact_keys.evaluation_samples(self.evaluation_key())

    def stable_key(self, stable_bundle_id: str) -> str:
        return artifact_keys.stable_comparison(self.evaluation_key(), stable_bundle_id)


@lru_cache(maxsize=8)
def _load_map(blob_key: str, sha256: str, blobs: BlobStore) -> AreaMap:
    # Building the spatial index is the costly part; a worker keeps the few maps it is working on.
    graph = parse_lane_graph_json(blobs.get_bytes(blob_key))
    return AreaMap(sha256, graph, MapIndex(graph))


def load_context(job_id: str, stage: str, run: int, blobs: BlobStore) -> StageContext:
    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        if job is None:
            raise ConfigError("job not found", job=job_id)
        area = repo.area_by_id(s, job.area_id)
        spec = JobSpec.from_dict(job.spec)
        rows = repo.logs_by_ids(s, spec.log_ids)

        def ref(log_id: str) -> LogRef:
            r = rows.get(log_id)
            if r is None:
                raise ConfigError("log of the job no longer exists", job=job_id, log=log_id)
            return LogRef(r.id, r.sha256, r.blob_key, r.road_test_id or r.id, dict(r.topics or {}),
                          spec.map_of(log_id))

        return StageContext(job_id, run, job.area_id, area.name, spec, spec.job_config(),
                            [ref(i) for i in spec.train_log_ids], [ref(i) for i in spec.eval_log_ids],
                            blobs, StageProgress(job_id, stage))
