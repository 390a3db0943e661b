import json

import pytest

from core.errors import ConfigError
from core.raster import RasterConfig


def test_defaults_are_apollos_raster():
    c = RasterConfig()
    assert (c.extent_m, c.resolution_m_per_px, c.crop_px, c.output_px) == (40.0, 0.1, 400, 224)
    assert (c.ahead_m, c.extent_m - c.ahead_m) == (30.0, 10.0)
    # 1 s of history at 0.1 s: samples at 1.0, 0.9, ..., 0.0 s ago.
    assert c.history_steps == 11
    assert (c.road_bgr, c.junction_bgr, c.crosswalk_bgr) == ((64, 64, 64), (128, 128, 128), (192, 192, 192))
    assert (c.boundary_bgr, c.boundary_px, c.centerline_px) == ((255, 255, 255), 2, 4)
    assert (c.agent_bgr, c.target_bgr) == ((0, 255, 255), (0, 0, 255))


def test_dict_round_trip_through_json():
    c = RasterConfig(output_px=400, history_s=2.0, resample="crop_resize", road_bgr=(10, 20, 30))
    back = RasterConfig.from_dict(json.loads(json.dumps(c.as_dict())))
    assert back == c
    assert back.static_digest() == c.static_digest()


def test_from_dict_fills_missing_keys_and_refuses_unknown_ones():
    assert RasterConfig.from_dict({"output_px": 128}) == RasterConfig(output_px=128)
    with pytest.raises(ConfigError) as err:
        RasterConfig.from_dict({"output_px": 128, "resolution": 0.2})
    assert err.value.where["key"] == "resolution"
    with pytest.raises(ConfigError):
        RasterConfig.from_dict([("output_px", 128)])


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"extent_m": 40.05}, "extent_m"),  # not a whole number of pixels
        ({"output_px": 401}, "output_px"),  # larger than the full-resolution crop
        ({"output_px": 224.5}, "output_px"),
        ({"ahead_m": 40.0}, "ahead_m"),
        ({"ahead_m": 0.0}, "ahead_m"),
        ({"history_s": 0.5}, "history_s"),  # below the paper's second of history
        ({"history_s": 1.05}, "history_s"),  # not a whole number of steps
        ({"step_s": 0.0}, "step_s"),
        ({"resample": "cubic"}, "resample"),
        ({"road_bgr": (64, 64)}, "road_bgr"),
        ({"target_bgr": (0, 0, 256)}, "target_bgr"),
        ({"agent_bgr": (0, 255.5, 255)}, "agent_bgr"),
        ({"boundary_px": 0}, "boundary_px"),
        ({"resolution_m_per_px": float("nan")}, "resolution_m_per_px"),
        ({"max_layer_px": True}, "max_layer_px"),
    ],
)
def test_bad_values_are_refused_with_the_key_named(kwargs, key):
    with pytest.raises(ConfigError) as err:
        RasterConfig(**kwargs)
    assert err.value.where["key"] == key


def test_output_size_does_not_enter_the_static_digest_but_colours_do():
    base = RasterConfig()
    assert RasterConfig(output_px=400).static_digest() == base.static_digest()
    assert RasterConfig(road_bgr=(60, 60, 60)).static_digest() != base.static_digest()
    assert RasterConfig(resolution_m_per_px=0.2, output_px=200).static_digest() != base.static_digest()
