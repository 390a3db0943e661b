import math

import numpy as np
import pytest

from core.raster import RasterConfig, raster_to_world_points, world_to_raster_points
from core.raster.transforms import raster_from_world


@pytest.mark.parametrize("out", [224, 400])
@pytest.mark.parametrize("heading", [0.0, 0.7, math.pi / 2, -2.5, math.pi])
def test_crop_edges_land_on_the_image_edges(out, heading):
    config = RasterConfig(output_px=out)
    target = np.array([123.4, -56.7])
    m = raster_from_world(target, heading, config)
    fwd = np.array([math.cos(heading), math.sin(heading)])
    left = np.array([-fwd[1], fwd[0]])
    points = np.array([target, target + 30 * fwd, target - 10 * fwd, target + 20 * left, target - 20 * left])
    uv = world_to_raster_points(m, points)
    expected = [(out / 2, 0.75 * out), (out / 2, 0.0), (out / 2, out), (0.0, 0.75 * out), (out, 0.75 * out)]
    np.testing.assert_allclose(uv, expected, atol=1e-9)


def test_north_up_crop_keeps_east_to_the_right():
    m = raster_from_world(np.zeros(2), math.pi / 2, RasterConfig(output_px=400))
    u, v = world_to_raster_points(m, np.array([5.0, 2.0]))
    # 0.1 m/px at 400 px: east is +u, north is -v.
    assert (u, v) == pytest.approx((200 + 50, 300 - 20))


def test_world_raster_world_round_trip_is_within_a_pixel():
    rng = np.random.default_rng(1)
    config = RasterConfig()
    for _ in range(20):
        target = rng.uniform(-3000, 3000, 2)
        m = raster_from_world(target, rng.uniform(-math.pi, math.pi), config)
        world = target + rng.uniform(-25, 25, (50, 2))
        uv = world_to_raster_points(m, world)
        back = raster_to_world_points(m, uv)
        px = np.linalg.norm(back - world, axis=1) * config.output_px / config.extent_m
        assert px.max() < 1e-6  # far below the 1 px a consumer can tolerate
        # And the other way: integer pixel corners survive the trip.
        grid = rng.integers(0, config.output_px, (50, 2)).astype(float)
        np.testing.assert_allclose(world_to_raster_points(m, raster_to_world_points(m, grid)), grid, atol=1e-6)
