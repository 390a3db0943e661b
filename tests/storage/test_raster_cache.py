import numpy as np

from core.logs.tracks import tracks_from_log
from core.raster import RasterConfig, agents_from_tracks, render_raster
from core.sim import demo_map, simulate


def test_the_cached_layer_renders_the_same_raster_as_a_fresh_one(test_home, tmp_path):
    from storage.blobs import LocalBlobStore
    from storage.raster_cache import static_layer

    blobs = LocalBlobStore(tmp_path / "blobs")
    graph, config = demo_map(), RasterConfig()
    fresh = static_layer(blobs, "ab" * 32, graph, config)
    assert len(blobs.list("raster/static")) == 1
    cached = static_layer(blobs, "ab" * 32, graph, config)
    np.testing.assert_array_equal(cached.image, fresh.image)
    tracks = tracks_from_log(simulate(3, duration_s=8.0))
    t = int(next(iter(tracks.values())).timestamps_ns[40])
    agents = agents_from_tracks(tracks, t, config.history_s, config.step_s)
    a = render_raster(fresh, agents, 0, config)
    b = render_raster(cached, agents, 0, config)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.world_to_raster, b.world_to_raster)
    # Another output size shares the layer (the key covers only what changes the layer's pixels).
    static_layer(blobs, "ab" * 32, graph, RasterConfig(output_px=400))
    assert len(blobs.list("raster/static")) == 1
