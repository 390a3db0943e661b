"""import_eth_ucy: resampling to 0.1 s on hand-made files, bad input, and one real scene read back."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.errors import ImportDataError
from core.importers.eth_ucy import import_eth_ucy
from core.logs.contract import ObstacleType
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from tests.conftest import SHARED_DATA

STEP_NS = 100_000_000


def write(path: Path, rows: list[str]) -> Path:
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


@pytest.fixture
def scene(tmp_path: Path) -> dict:
    # Person 1 walks +x at 1 m per annotated interval (2.5 m/s) for frames 100..120, is not annotated at
    # 130, reappears at 140 and barely moves (sideways) at 150. Person 2 is annotated once, at frame 110.
    rows = ["100 1 0.0 0.0", "110 1 1.0 0.0", "110 2.0 5.0 5.0", "120 1 2.0 0.0", "140 1 3.0 1.0",
            "150 1 3.0 1.01"]
    log_path = import_eth_ucy([write(tmp_path / "toy.txt", rows)], tmp_path / "out")[0].log_path
    log = read_log(log_path)
    return {"log": log, "tracks": tracks_from_log(log), "path": log_path}


def test_resamples_within_runs_and_not_across_the_gap(scene):
    t = scene["tracks"]["1"]
    steps = (t.timestamps_ns // STEP_NS).tolist()
    # Frames 100..120 are 0.0..0.8 s; 140..150 are 1.6..2.0 s; nothing inside the 0.8 s gap.
    assert steps == list(range(0, 9)) + list(range(16, 21))
    np.testing.assert_allclose(t.x[:9], np.arange(9) * 0.25, atol=1e-12)
    np.testing.assert_allclose(t.y[:9], 0.0, atol=1e-12)
    np.testing.assert_allclose(t.x[9:], 3.0, atol=1e-12)
    np.testing.assert_allclose(t.y[9:], 1.0 + np.arange(5) * 0.0025, atol=1e-12)
    # Backward differences at 0.1 s: 2.5 m/s along +x while walking, heading 0.
    np.testing.assert_allclose(t.vx[:9], 2.5, atol=1e-9)
    np.testing.assert_allclose(t.heading[:9], 0.0, atol=1e-12)
    # Drifting at 0.025 m/s along +y after the gap, below the heading threshold: the last heading (0) is
    # held rather than turning to face +y.
    np.testing.assert_allclose(t.vy[9:], 0.025, atol=1e-9)
    np.testing.assert_allclose(t.heading[9:], 0.0, atol=1e-12)
    assert t.type is ObstacleType.PEDESTRIAN
    np.testing.assert_allclose(t.length, 0.5)
    np.testing.assert_allclose(t.width, 0.5)


def test_every_step_is_a_frame_and_a_single_annotation_is_one_sample(scene):
    frames = scene["log"].frames
    assert [f.timestamp_ns for f in frames] == [k * STEP_NS for k in range(21)]
    assert [len(f.obstacles) for f in frames[9:16]] == [0] * 7  # inside person 1's gap
    lone = scene["tracks"]["2"]
    assert lone.timestamps_ns.tolist() == [4 * STEP_NS] and (lone.x[0], lone.vx[0]) == (5.0, 0.0)
    assert scene["log"].metadata.road_test_id == "toy"


def test_heading_follows_the_direction_of_motion(tmp_path):
    rows = ["0 7 0 0", "10 7 0 1", "20 7 -1 1"]  # north, then west
    log = read_log(import_eth_ucy([write(tmp_path / "turn.txt", rows)], tmp_path / "out")[0].log_path)
    t = tracks_from_log(log)["7"]
    np.testing.assert_allclose(t.heading[:5], math.pi / 2)
    np.testing.assert_allclose(t.heading[5:], math.pi)


@pytest.mark.parametrize(("line", "fragment"), [
    ("10 1 1.0", "expected 4 columns"),
    ("10 1 1.0 abc", "not a number"),
    ("10 1 nan 0", "finite"),
    ("10.5 1 1 0", "integer"),
    ("15 1 1 0", "annotation grid"),
    ("0 1 9 9", "annotated twice"),
])
def test_bad_line_names_file_and_line_and_writes_nothing(tmp_path, line, fragment):
    good = write(tmp_path / "a_good.txt", ["0 1 0 0", "10 1 1 0"])
    bad = write(tmp_path / "b_bad.txt", ["0 1 0 0", "", line, "20 1 2 0"])
    out = tmp_path / "out"
    with pytest.raises(ImportDataError, match=fragment) as info:
        import_eth_ucy([good, bad], out)
    assert info.value.where["file"] == str(bad)
    assert info.value.where["line"] == 3  # blank lines count
    assert not out.exists() or not any(out.iterdir())


@pytest.fixture(scope="module")
def eth_ucy_dir() -> Path:
    path = SHARED_DATA / "eth-ucy"
    if not path.is_dir():
        pytest.skip(f"real ETH/UCY data not found at {path} (present in CI; see ../shared/data/README.md)")
    return path


def test_real_scene_reads_back_with_every_annotation(eth_ucy_dir, tmp_path):
    source = eth_ucy_dir / "uni_examples.txt"
    [imported] = import_eth_ucy([source], tmp_path)
    tracks = tracks_from_log(read_log(imported.log_path))
    raw = np.loadtxt(source)  # independent of the importer's parser
    assert len(tracks) == len(np.unique(raw[:, 1])) == imported.n_tracks
    assert imported.n_annotations == len(raw)
    assert sum(len(t) for t in tracks.values()) == imported.n_samples
    # Every annotated position is a sample at (frame - first frame) / 10 * 0.4 s.
    for frame, ped, x, y in raw[:: max(1, len(raw) // 200)]:
        t = tracks[str(int(ped))]
        k = np.flatnonzero(t.timestamps_ns == round((frame - raw[:, 0].min()) / 10 * 4) * STEP_NS)
        assert len(k) == 1 and abs(t.x[k[0]] - x) < 1e-9 and abs(t.y[k[0]] - y) < 1e-9
    # No track is sampled coarser than 0.1 s (the data has no gaps longer than one interval).
    assert all((np.diff(t.timestamps_ns) == STEP_NS).all() for t in tracks.values())
