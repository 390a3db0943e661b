import math

import numpy as np
import pytest

from core.maps.model import Junction
from core.raster import RasterConfig, RasterError, render_raster, render_static_layer
from core.raster.drawing import hue_of_heading, hue_palette
from tests.core.raster.scenes import NORTH, agents, moving_north, parked, straight_lane_graph

RED = (0, 0, 255)


def _is(image: np.ndarray, bgr) -> np.ndarray:
    return np.all(image == np.array(bgr, dtype=np.uint8), axis=-1)


@pytest.mark.parametrize("out", [224, 400])
@pytest.mark.parametrize("heading", [NORTH, 0.3, -2.0])
def test_target_is_red_at_the_expected_pixel(out, heading):
    config = RasterConfig(output_px=out)
    graph = straight_lane_graph(heading)
    target = agents([[(5.0, -3.0)] * config.history_steps], heading=heading)
    raster = render_raster(render_static_layer(graph, config), target, 0, config)
    red = _is(raster.image, RED)
    rows, cols = np.nonzero(red)
    # Pixel (r, c) covers [c, c+1) x [r, r+1): its centre is (c + 0.5, r + 0.5).
    assert (cols + 0.5).mean() == pytest.approx(out / 2, abs=0.5)
    assert (rows + 0.5).mean() == pytest.approx(0.75 * out, abs=0.5)
    assert red[int(0.75 * out), out // 2]
    # Heading up: a 4 m x 2 m box stands upright (OpenCV fills edge pixels too: up to a pixel more).
    px_per_m = out / config.extent_m
    assert (rows.max() - rows.min() + 1) == pytest.approx(4 * px_per_m, abs=2)
    assert (cols.max() - cols.min() + 1) == pytest.approx(2 * px_per_m, abs=2)


def _centreline_columns(image: np.ndarray, heading: float, config: RasterConfig) -> list[np.ndarray]:
    colour = hue_palette(config)[hue_of_heading(heading)]
    mask = _is(image, colour)
    return [np.flatnonzero(row) for row in mask]


@pytest.mark.parametrize("heading", [NORTH, 0.0, 2.4])
def test_a_lane_along_the_target_heading_renders_vertical_in_its_map_frame_colour(heading):
    config = RasterConfig()
    graph = straight_lane_graph(heading)
    # The target stands 6 m to the lane's right, heading along it, so it covers no part of the lane.
    right = np.array([math.sin(heading), -math.cos(heading)]) * 6.0
    target = agents([[tuple(right)] * config.history_steps], heading=heading)
    image = render_raster(render_static_layer(graph, config), target, 0, config).image
    lane_u = config.output_px / 2 - 6.0 * config.output_px / config.extent_m  # left of the target
    # Only the lane's side, so the target's box stays out of the measurement.
    cols = _centreline_columns(image[:, : config.output_px // 2 - 10], heading, config)
    assert all(len(c) > 0 for c in cols), "the centreline crosses the whole crop"
    centres = np.array([c.mean() + 0.5 for c in cols])
    assert np.abs(centres - lane_u).max() < 1.0
    # The road is the centreline buffered by half the width: 3.5 m wide plus the white boundary lines
    # (0.2 m, half of each outside), at every row. Columns right of the lane hold only the target.
    px_per_m = config.output_px / config.extent_m
    lane_side = image[:, : int(config.output_px / 2 - 2 * px_per_m)]
    widths = np.array([len(np.flatnonzero(row.max(axis=-1) > 0)) for row in lane_side])
    assert np.all(np.abs(widths - 3.7 * px_per_m) <= 2.5), widths  # bilinear edges add up to a pixel a side


def test_lane_colour_is_its_absolute_direction_not_relative_to_the_target():
    config = RasterConfig()
    north, east = NORTH, 0.0
    images = {}
    for heading in (north, east):
        target = agents([[(0.0, 0.0)] * config.history_steps], heading=heading)
        images[heading] = render_raster(render_static_layer(straight_lane_graph(heading), config), target, 0,
                                        config).image
    # Both crops look the same geometrically, but each lane keeps its own direction's hue.
    row = 20
    assert tuple(images[north][row, 112]) == tuple(hue_palette(config)[45])
    assert tuple(images[east][row, 112]) == tuple(hue_palette(config)[0])


def test_no_lane_colour_is_an_agent_colour():
    config = RasterConfig()
    palette = hue_palette(config).astype(int)
    assert palette[:, 0].min() > 0  # agents (yellow, red and their darker history) all have blue = 0
    # Apollo's full saturation collides: east is the target's red.
    assert tuple(hue_palette(RasterConfig(centerline_saturation=255))[0]) == (0, 0, 255)


def test_history_is_darker_with_age():
    config = RasterConfig(output_px=400)
    graph = straight_lane_graph(NORTH)
    # Boxes 0.4 m long, 0.8 m apart (8 m/s at 0.1 s): every history sample stays visible.
    trail = [moving_north(0.0, 0.0, 8.0, config), moving_north(-8.0, 5.0, 8.0, config)]
    scene = agents(trail, size=(0.4, 1.0))
    raster = render_raster(render_static_layer(graph, config), scene, 0, config)
    brightness = {}
    for who, channel in ((0, 2), (1, 1)):  # target: red channel; other agent: green of yellow
        uv = [raster.world_to_raster @ np.array([x, y, 1.0]) for x, y in trail[who]]
        brightness[who] = [int(raster.image[int(v), int(u), channel]) for u, v, _ in uv]
    for who in (0, 1):
        b = brightness[who]
        assert b[-1] == 255
        assert all(older < newer for older, newer in zip(b, b[1:], strict=False)), b
        assert b[0] > 0  # the oldest sample is dim, not black
    # Linear: the sample 0.5 s old is at 1 - 0.5 / 1.1 of full brightness.
    assert brightness[1][5] == round(255 * (1 - 0.5 / 1.1))
    # Other agents are yellow, history included: blue stays 0.
    u, v, _ = raster.world_to_raster @ np.array([*trail[1][3], 1.0])
    assert raster.image[int(v), int(u), 0] == 0 and raster.image[int(v), int(u), 1] == raster.image[int(v), int(u), 2]


def test_agents_outside_the_crop_are_skipped_without_error():
    config = RasterConfig()
    layer = render_static_layer(straight_lane_graph(NORTH), config)
    near = parked([(0.0, 0.0), (3.0, 8.0)], config)
    far = parked([(0.0, 0.0), (3.0, 8.0), (1000.0, 0.0), (0.0, -45.0), (1e12, -1e12)], config)
    a = render_raster(layer, near, 0, config).image
    b = render_raster(layer, far, 0, config).image
    assert np.array_equal(a, b)
    # An agent straddling the image edge is drawn where it is inside.
    edge = parked([(0.0, 0.0), (20.0, 0.0)], config)
    c = render_raster(layer, edge, 0, config).image
    assert _is(c[:, -3:], config.agent_bgr).any()


def test_overlapping_agents_are_filled_solid():
    config = RasterConfig(output_px=400)
    layer = render_static_layer(straight_lane_graph(NORTH), config)
    # Two others overlapping by half, and a third crossing both: one fillPoly would leave holes.
    scene = parked([(0.0, 0.0), (-8.0, 5.0), (-8.0, 7.0), (-8.0, 6.0)], config)
    scene.heading[3] = 0.0
    image = render_raster(layer, scene, 0, config).image
    m = render_raster(layer, scene, 0, config).world_to_raster
    for x, y in [(-8.0, 6.0), (-8.0, 5.5), (-8.0, 6.5), (-9.5, 6.0), (-6.5, 6.0)]:
        u, v, _ = m @ np.array([x, y, 1.0])
        assert tuple(image[int(v), int(u)]) == config.agent_bgr


def test_junctions_and_crosswalk_colours():
    config = RasterConfig()
    graph = straight_lane_graph(NORTH)
    graph.junctions["j"] = Junction("j", np.array([[-10.0, 10.0], [10.0, 10.0], [10.0, 20.0], [-10.0, 20.0]]))
    target = parked([(6.0, 0.0)], config)
    raster = render_raster(render_static_layer(graph, config), target, 0, config)
    u, v, _ = raster.world_to_raster @ np.array([-5.0, 15.0, 1.0])
    assert tuple(raster.image[int(v), int(u)]) == config.junction_bgr
    u, v, _ = raster.world_to_raster @ np.array([-5.0, 5.0, 1.0])
    assert tuple(raster.image[int(v), int(u)]) == (0, 0, 0)


def test_bad_targets_and_mismatched_inputs_are_refused():
    config = RasterConfig()
    layer = render_static_layer(straight_lane_graph(NORTH), config)
    scene = parked([(0.0, 0.0), (3.0, 3.0)], config)
    with pytest.raises(RasterError):
        render_raster(layer, scene, 2, config)
    with pytest.raises(RasterError):
        render_raster(layer, scene, -1, config)
    scene.valid[1, -1] = False
    with pytest.raises(RasterError):
        render_raster(layer, scene, 1, config)
    with pytest.raises(RasterError, match="another raster config"):
        render_raster(layer, scene, 0, RasterConfig(road_bgr=(1, 2, 3)))
    with pytest.raises(RasterError, match="another history"):
        render_raster(layer, scene, 0, RasterConfig(history_s=2.0))
    # Output size and crop mode do not change the layer: the same layer serves them.
    assert render_raster(layer, scene, 0, RasterConfig(output_px=400, resample="crop_resize")).image.shape == (
        400, 400, 3)
