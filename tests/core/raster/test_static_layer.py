import hashlib

import numpy as np
import pytest

from core.errors import ConfigError
from core.maps.model import Crosswalk
from core.raster import (
    RasterConfig,
    StaticLayer,
    StaticLayerCorrupt,
    StaticLayerTooLarge,
    render_raster,
    render_static_layer,
    static_layer_key,
)
from core.raster.drawing import map_primitives
from core.raster.vector_baseline import render_vector_baseline
from core.sim import demo_map
from tests.core.raster.scenes import NORTH, agents, moving_north, parked, straight_lane_graph

SHA = hashlib.sha256(b"map.json").hexdigest()


def test_cache_round_trip_gives_byte_identical_rasters():
    config = RasterConfig()
    graph = straight_lane_graph(0.4)
    graph.crosswalks["c"] = Crosswalk("c", np.array([[-2.0, 3.0], [2.0, 3.0], [2.0, 6.0], [-2.0, 6.0]]))
    fresh = render_static_layer(graph, config)
    loaded = StaticLayer.from_bytes(fresh.to_bytes())
    assert np.array_equal(loaded.image, fresh.image)
    assert np.array_equal(loaded.world_to_layer, fresh.world_to_layer)  # exact, not approximately
    assert loaded.config_digest == fresh.config_digest
    scene = agents([moving_north(0.0, 0.0, 5.0, config), moving_north(3.0, 4.0, 7.0, config)], heading=[0.4, 0.5])
    for target in (0, 1):
        a = render_raster(fresh, scene, target, config)
        b = render_raster(loaded, scene, target, config)
        assert a.image.tobytes() == b.image.tobytes()
        assert np.array_equal(a.world_to_raster, b.world_to_raster)


def test_corrupt_bytes_are_refused():
    blob = render_static_layer(straight_lane_graph(NORTH), RasterConfig()).to_bytes()
    for bad in (b"", b"PNG" + blob, blob[:40], blob[:-200], blob.replace(b'"format": 1', b'"format": 9')):
        with pytest.raises(StaticLayerCorrupt):
            StaticLayer.from_bytes(bad)


def test_layer_key_is_stable_and_depends_only_on_the_map_and_the_layers_fields():
    key = static_layer_key(SHA, RasterConfig())
    assert key == static_layer_key(SHA, RasterConfig.from_dict(RasterConfig().as_dict()))
    assert len(key) == 64
    assert static_layer_key(SHA, RasterConfig(output_px=400, history_s=3.0)) == key
    assert static_layer_key(SHA, RasterConfig(centerline_px=6)) != key
    assert static_layer_key(hashlib.sha256(b"other").hexdigest(), RasterConfig()) != key
    with pytest.raises(ConfigError):
        static_layer_key("not-a-hash", RasterConfig())


def test_layer_covers_the_map_at_the_raster_resolution():
    config = RasterConfig()
    layer = render_static_layer(straight_lane_graph(NORTH, length_m=200.0, width_m=4.0), config)
    # 4 m wide road plus 2 m margins, 200 m long plus margins, at 0.1 m/px.
    rows, cols = layer.image.shape[:2]
    assert (rows, cols) == (2040, 80)
    assert layer.nbytes == rows * cols * 3


def test_too_large_an_area_is_refused_and_can_be_rendered_in_tiles():
    config = RasterConfig(max_layer_px=1_000_000)
    graph = demo_map()  # about 575 m x 325 m: 18.7 Mpx at 0.1 m/px
    with pytest.raises(StaticLayerTooLarge) as err:
        render_static_layer(graph, config)
    assert err.value.where["max_layer_px"] == 1_000_000
    tile = render_static_layer(graph, config, bounds_m=(-50.0, -50.0, 50.0, 50.0))
    assert tile.image.shape == (1000, 1000, 3)
    # The tile lies on the full layer's pixel grid: the same pixels where both cover the area.
    full = render_static_layer(graph, RasterConfig(), bounds_m=(-60.0, -60.0, 60.0, 60.0))
    assert np.mean(full.image[100:1100, 100:1100] == tile.image) > 0.999
    with pytest.raises(ConfigError):
        render_static_layer(graph, config, bounds_m=(0.0, 0.0, -1.0, 5.0))


def test_vector_baseline_draws_the_same_scene_as_the_static_crop():
    config = RasterConfig()
    graph = demo_map()
    layer = render_static_layer(graph, config, bounds_m=(-80.0, -80.0, 80.0, 80.0))
    prims = map_primitives(graph)
    scene = parked([(2.0, -20.0), (-1.5, -10.0), (5.0, 15.0)], config, heading=[NORTH, NORTH, 0.0])
    for target in range(3):
        crop = render_raster(layer, scene, target, config).image
        vector = render_vector_baseline(prims, scene, target, config).image
        # Same geometry, drawn at another scale: nearly every pixel is on or off the map in both.
        assert np.mean((crop.max(axis=-1) > 0) == (vector.max(axis=-1) > 0)) > 0.97
        assert np.array_equal(np.all(crop == (0, 0, 255), axis=-1), np.all(vector == (0, 0, 255), axis=-1))
