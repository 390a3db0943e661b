"""On a real NGSIM map and log: the layer's size, and vehicles sit on the drawn road."""

import pytest

from core.importers.commonroad_scenarios import import_commonroad
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from core.maps.json_format import parse_lane_graph_json
from core.raster import RasterConfig, agents_from_tracks, render_raster, render_static_layer


@pytest.mark.slow
def test_lankershim_vehicles_are_on_the_road(ngsim_dir, tmp_path):
    files = sorted(ngsim_dir.glob("USA_Lanker-2_*.xml.gz"))[:1]
    if not files:
        pytest.skip("no USA_Lanker-2 scenario")
    area = import_commonroad(files, tmp_path)[0]
    config = RasterConfig()
    layer = render_static_layer(parse_lane_graph_json(area.map_path.read_bytes()), config)
    assert layer.nbytes < 12e6  # about 141 m x 215 m at 0.1 m/px
    log = read_log(area.log_paths[0])
    now = log.frames[len(log.frames) // 2].timestamp_ns
    agents = agents_from_tracks(tracks_from_log(log), now, config.history_s, config.step_s, config.max_gap_s)
    assert len(agents.track_ids) > 20
    on_road = 0
    for i in range(len(agents.track_ids)):
        raster = render_raster(layer, agents, i, config)
        # 1 m beside the target's box, level with its centre: road, a lane line or another agent.
        px_per_m = config.output_px / config.extent_m
        row = int(0.75 * config.output_px)
        side = int(config.output_px / 2 + (agents.width[i] / 2 + 1.0) * px_per_m)
        on_road += raster.image[row, side].max() > 0
        assert tuple(raster.image[row, config.output_px // 2]) == config.target_bgr
    assert on_road >= 0.9 * len(agents.track_ids)
