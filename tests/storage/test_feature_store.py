"""The feature store on the real SQLite database and local blob storage of the test home."""

import uuid

import numpy as np
import pytest

from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from tests.support import straight_line_log


@pytest.fixture
def store(test_home):
    from storage.blobs import get_blob_store
    from storage.feature_store import FeatureStore
    from storage.migrate import upgrade_to_head
    from storage.settings import get_settings

    upgrade_to_head(get_settings().database_url)
    return FeatureStore(get_blob_store())


def _log_tables(tmp_path, n_tracks, rid):
    path = straight_line_log(tmp_path / f"{rid}.mcap", n_tracks=n_tracks, road_test_id=rid)
    tracks = tracks_from_log(read_log(path))
    return extract_history(rid, tracks), annotate_tracks(rid, tracks)


def test_put_indexes_shards_and_fetch_by_key_finds_a_row(store, tmp_path):
    rid = f"rt-{uuid.uuid4().hex[:8]}"
    hist, _ = _log_tables(tmp_path, 2, rid)
    store.put("history", f"sha-{rid}", "cfg1", hist)
    store.put("history", f"sha-{rid}", "cfg1", hist)  # a redelivered task: still one index row
    shards = store.shards("history", "cfg1", rid)
    assert len(shards) == 1 and shards[0].rows == len(hist) == 240
    i = 130
    assert hist.obstacle_ids[i] == "car-1"
    row = store.fetch("history", "cfg1", rid, "car-1", int(hist.timestamps_ns[i]))
    np.testing.assert_array_equal(row["history_xy"], hist.columns["history_xy"][i])
    with pytest.raises(KeyError):
        store.fetch("history", "cfg1", rid, "car-1", 12345)


def test_dataset_spans_logs_with_random_access_and_joins_sub_keys(store, tmp_path):
    rids = [f"rt-{uuid.uuid4().hex[:8]}" for _ in range(3)]
    expected = []
    for n, rid in enumerate(rids, start=1):
        hist, labels = _log_tables(tmp_path, n, rid)
        store.put("history", f"sha-{rid}", "h", hist)
        store.put("labels", f"sha-{rid}", "l", labels)
        expected.append((hist, labels))
    ds = store.dataset({"history": "h", "labels": "l"}, [f"sha-{r}" for r in rids], cache_shards=1)
    assert len(ds) == (1 + 2 + 3) * 120
    starts = [0, 120, 360]
    for i in np.random.default_rng(0).permutation(len(ds))[:50]:  # shuffled with a one-shard cache
        shard = 0 if i < 120 else (1 if i < 360 else 2)
        j = int(i) - starts[shard]
        hist, labels = expected[shard]
        row = ds[int(i)]
        assert (row.road_test_id, row.obstacle_id, row.timestamp_ns) == (
            rids[shard], str(hist.obstacle_ids[j]), int(hist.timestamps_ns[j]))
        np.testing.assert_array_equal(row.features["labels"]["future_xy"], labels.columns["future_xy"][j])
        np.testing.assert_array_equal(row.features["history"]["velocity"], hist.columns["velocity"][j])
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_dataset_names_a_log_without_the_shard(store):
    from storage.feature_store import FeatureStoreError

    with pytest.raises(FeatureStoreError, match="no 'history' shard"):
        store.dataset({"history": "h"}, ["sha-does-not-exist"])


def test_join_refuses_tables_whose_keys_differ(store, tmp_path):
    from storage.feature_store import FeatureStoreError

    rid = f"rt-{uuid.uuid4().hex[:8]}"
    hist, labels = _log_tables(tmp_path, 2, rid)
    store.put("history", f"sha-{rid}", "h", hist)
    store.put("labels", f"sha-{rid}", "l", labels.take(np.arange(len(labels))[::-1]))
    ds = store.dataset({"history": "h", "labels": "l"}, [f"sha-{rid}"])
    with pytest.raises(FeatureStoreError, match="do not share their keys"):
        ds[0]
