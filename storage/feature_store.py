"""The key-value feature store: key = road-test id + obstacle id + timestamp, one table per sub-key.

Tables are stored per (sub-key, log, config hash) in the blob store, so a model family reads exactly the
features it consumes and a finished extraction is found again by any task that asks with the same inputs.
"""

from __future__ import annotations

from core.features.table import FeatureTable
from storage.blobs import BlobStore


class FeatureStore:
    def __init__(self, blobs: BlobStore, prefix: str = "features") -> None:
        self.blobs = blobs
        self.prefix = prefix

    def key(self, subkey: str, log_sha256: str, config_hash: str) -> str:
        return f"{self.prefix}/{subkey}/{log_sha256}/{config_hash}.npz"

    def has(self, subkey: str, log_sha256: str, config_hash: str) -> bool:
        return self.blobs.exists(self.key(subkey, log_sha256, config_hash))

    def put(self, subkey: str, log_sha256: str, config_hash: str, table: FeatureTable) -> str:
        key = self.key(subkey, log_sha256, config_hash)
        self.blobs.put_bytes(key, table.to_bytes())
        return key

    def get(self, subkey: str, log_sha256: str, config_hash: str) -> FeatureTable:
        return FeatureTable.from_bytes(self.blobs.get_bytes(self.key(subkey, log_sha256, config_hash)))

    def lookup(self, subkey: str, log_sha256: str, config_hash: str, obstacle_id: str,
               timestamp_ns: int) -> dict:
        """One row by its key, as {column: value}; KeyError when absent."""
        table = self.get(subkey, log_sha256, config_hash)
        hits = (table.obstacle_ids == obstacle_id) & (table.timestamps_ns == timestamp_ns)
        if not hits.any():
            raise KeyError((table.road_test_id, obstacle_id, timestamp_ns))
        i = int(hits.argmax())
        return {k: v[i] for k, v in table.columns.items()}
