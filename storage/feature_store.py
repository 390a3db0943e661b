"""The key-value feature store (the paper's "Database 2"): key = road-test id + obstacle id + timestamp,
one table per sub-key (model family), stored as sharded files in the blob store with an index in the
database (docs/feature-store.md).

A shard is one log's table for one sub-key and config hash, so a model family reads exactly the
features it consumes, a finished extraction is found again by any task that asks with the same inputs,
and every sub-key of a log has the same rows in the same order, which is what makes joins a zip.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from core.errors import FleetcastError
from core.features.table import FeatureTable
from core.labels.table import LabelTable
from storage import artifact_keys
from storage.blobs import BlobStore
from storage.db import session_scope
from storage.models import FeatureShard


class FeatureStoreError(FleetcastError):
    kind = "feature_store_error"


class FeatureStore:
    def __init__(self, blobs: BlobStore, prefix: str = artifact_keys.FEATURES_PREFIX, index: bool = True) -> None:
        self.blobs = blobs
        self.prefix = prefix
        self.index = index  # False only where no database exists (e.g. a notebook on plain files)

    def key(self, subkey: str, log_sha256: str, config_hash: str) -> str:
        return artifact_keys.feature_shard(subkey, log_sha256, config_hash, self.prefix)

    def has(self, subkey: str, log_sha256: str, config_hash: str) -> bool:
        return self.blobs.exists(self.key(subkey, log_sha256, config_hash))

    def put(self, subkey: str, log_sha256: str, config_hash: str, table: FeatureTable) -> str:
        key = self.key(subkey, log_sha256, config_hash)
        data = table.to_bytes()
        self.blobs.put_bytes(key, data)  # the blob first: an index row never points at nothing
        if self.index:
            self._register(subkey, log_sha256, config_hash, key, table, len(data))
        return key

    def _register(self, subkey: str, log_sha256: str, config_hash: str, key: str, table: FeatureTable,
                  size: int) -> None:
        stamps = table.timestamps_ns
        try:
            with session_scope() as s:
                s.add(FeatureShard(
                    subkey=subkey, log_sha256=log_sha256, config_hash=config_hash, road_test_id=table.road_test_id,
                    blob_key=key, rows=len(table), size_bytes=size,
                    first_timestamp_ns=int(stamps.min()) if len(stamps) else 0,
                    last_timestamp_ns=int(stamps.max()) if len(stamps) else 0))
        except IntegrityError:
            pass  # a redelivered task stored the same content-addressed shard already

    def get(self, subkey: str, log_sha256: str, config_hash: str) -> FeatureTable:
        return FeatureTable.from_bytes(self.blobs.get_bytes(self.key(subkey, log_sha256, config_hash)))

    def get_labels(self, subkey: str, log_sha256: str, config_hash: str) -> LabelTable:
        """A label table with its side table (lane ids, lane sequences) that its index columns refer to."""
        return LabelTable.from_bytes(self.blobs.get_bytes(self.key(subkey, log_sha256, config_hash)))

    def shards(self, subkey: str, config_hash: str, road_test_id: str | None = None) -> list[FeatureShard]:
        with session_scope() as s:
            q = select(FeatureShard).where(FeatureShard.subkey == subkey, FeatureShard.config_hash == config_hash)
            if road_test_id is not None:
                q = q.where(FeatureShard.road_test_id == road_test_id)
            return list(s.scalars(q.order_by(FeatureShard.road_test_id, FeatureShard.log_sha256)))

    def fetch(self, subkey: str, config_hash: str, road_test_id: str, obstacle_id: str,
              timestamp_ns: int) -> dict[str, np.ndarray]:
        """One row by the paper's key, found through the index; KeyError when absent."""
        for shard in self.shards(subkey, config_hash, road_test_id):
            if not shard.first_timestamp_ns <= timestamp_ns <= shard.last_timestamp_ns:
                continue
            table = FeatureTable.from_bytes(self.blobs.get_bytes(shard.blob_key))
            hits = np.flatnonzero((table.obstacle_ids == obstacle_id) & (table.timestamps_ns == timestamp_ns))
            if len(hits):
                return {k: v[hits[0]] for k, v in table.columns.items()}
        raise KeyError((road_test_id, obstacle_id, timestamp_ns))

    def dataset(self, subkeys: dict[str, str], log_sha256s: Sequence[str], cache_shards: int = 8) -> FeatureDataset:
        """Random access over a split (its logs), joining the given {sub-key: config hash}."""
        return FeatureDataset(self, dict(subkeys), list(log_sha256s), cache_shards)


@dataclass(frozen=True, slots=True)
class Row:
    road_test_id: str
    obstacle_id: str
    timestamp_ns: int
    features: dict[str, dict[str, np.ndarray]]  # sub-key → column → value


class FeatureDataset:
    """A split as one indexable sequence: len() rows; [i] gives the joined sub-keys of row i. Shards are
    loaded on first use and a few are kept (LRU), so shuffled access by a DataLoader stays bounded."""

    def __init__(self, store: FeatureStore, subkeys: dict[str, str], logs: list[str], cache_shards: int) -> None:
        if not subkeys:
            raise FeatureStoreError("a dataset needs at least one sub-key")
        self.store, self.subkeys, self.logs = store, subkeys, logs
        self.cache_shards = cache_shards
        self._cache: OrderedDict[str, dict[str, FeatureTable]] = OrderedDict()
        first_subkey, first_hash = next(iter(subkeys.items()))
        with session_scope() as s:
            rows = {sh.log_sha256: sh.rows for sh in s.scalars(select(FeatureShard).where(
                FeatureShard.subkey == first_subkey, FeatureShard.config_hash == first_hash,
                FeatureShard.log_sha256.in_(logs)))}
        missing = [sha for sha in logs if sha not in rows]
        if missing:
            raise FeatureStoreError(f"no '{first_subkey}' shard for {len(missing)} log(s) of the split",
                                    first_missing=missing[0])
        self.offsets = np.cumsum([0] + [rows[sha] for sha in logs])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def _tables(self, sha: str) -> dict[str, FeatureTable]:
        if sha in self._cache:
            self._cache.move_to_end(sha)
            return self._cache[sha]
        tables = {sub: self.store.get(sub, sha, h) for sub, h in self.subkeys.items()}
        ref = next(iter(tables.values()))
        for sub, t in tables.items():
            same_keys = np.array_equal(t.obstacle_ids, ref.obstacle_ids) and np.array_equal(
                t.timestamps_ns, ref.timestamps_ns)
            if not same_keys:
                raise FeatureStoreError("sub-key tables of one log do not share their keys", log=sha, subkey=sub)
        self._cache[sha] = tables
        if len(self._cache) > self.cache_shards:
            self._cache.popitem(last=False)
        return tables

    def __getitem__(self, i: int) -> Row:
        if not 0 <= i < len(self):
            raise IndexError(i)
        shard = int(np.searchsorted(self.offsets, i, side="right") - 1)
        tables = self._tables(self.logs[shard])
        j = i - int(self.offsets[shard])
        ref = next(iter(tables.values()))
        return Row(ref.road_test_id, str(ref.obstacle_ids[j]), int(ref.timestamps_ns[j]),
                   {sub: {k: v[j] for k, v in t.columns.items()} for sub, t in tables.items()})
