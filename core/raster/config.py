"""Every number of the semantic-map raster in one frozen dataclass, recorded in model bundles so the
onboard runtime renders exactly what the model was trained on.

Defaults follow Apollo's semantic map (docs/paper-notes.md, "Semantic map raster"): a 40 m x 40 m crop at
0.1 m/px (400 px), heading up, the target 30 m below the top edge and 10 m above the bottom (more room
ahead than behind), resized to 224 px for the CNN, 1 s of history fading to black.

Lane centreline hue is the lane heading in the *map* frame, not relative to the target. The static layer
is drawn once per area and only rotated per sample, so a colour that depended on the crop's rotation
would mean re-drawing the map for every sample, which is what the static layer exists to avoid. The
consequence: in a heading-up crop a lane's colour tells its absolute direction (east = hue 0, north =
hue 45 in OpenCV's 0..179 scale, west = 90, south = 135), and its direction relative to the target comes
from its geometry. Apollo does the same.

Centrelines are drawn at saturation 160 (of 255), not Apollo's full saturation: at full saturation a lane
heading east is exactly the target's red and one heading 60 degrees north of east exactly the other
agents' yellow (the northbound Lankershim lanes are), so colour alone could not tell a lane from a car.
With saturation < 255 every lane pixel has a non-zero blue channel while agents and their history keep
blue at 0. centerline_saturation=255 reproduces Apollo's palette.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from typing import Any

from core.checks import number
from core.errors import ConfigError

BGR = tuple[int, int, int]

RESAMPLE_MODES = ("direct", "crop_resize")

# Fields that change the static layer's pixels; the others only change the per-sample crop or the agents.
_STATIC_FIELDS = (
    "resolution_m_per_px",
    "road_bgr",
    "junction_bgr",
    "crosswalk_bgr",
    "boundary_bgr",
    "boundary_px",
    "centerline_px",
    "centerline_saturation",
    "centerline_value",
    "layer_margin_m",
)


@dataclass(frozen=True, slots=True)
class RasterConfig:
    extent_m: float = 40.0  # side of the square crop
    resolution_m_per_px: float = 0.1  # of the static layer and of the full-size crop
    ahead_m: float = 30.0  # target to the top edge; extent_m - ahead_m to the bottom edge
    output_px: int = 224  # side of the returned image
    # "direct": one warp from the static layer straight to output_px. "crop_resize": warp to the
    # full-resolution crop, then area-average down to output_px (smoother, slower; bench/raster.py).
    resample: str = "direct"
    history_s: float = 1.0  # samples at 0, step_s, ..., history_s before the current time
    step_s: float = 0.1
    max_gap_s: float = 0.25  # a track gap longer than this leaves its history samples empty
    road_bgr: BGR = (64, 64, 64)
    junction_bgr: BGR = (128, 128, 128)
    crosswalk_bgr: BGR = (192, 192, 192)
    boundary_bgr: BGR = (255, 255, 255)
    boundary_px: int = 2  # line widths in static-layer pixels (resolution_m_per_px each)
    centerline_px: int = 4
    centerline_saturation: int = 160  # see the module docstring
    centerline_value: int = 255
    agent_bgr: BGR = (0, 255, 255)  # other agents: yellow
    target_bgr: BGR = (0, 0, 255)  # red
    # Border around the map geometry, so lines at the map's edge are not cut by the layer's edge.
    layer_margin_m: float = 2.0
    # 64 Mpx is 192 MB of BGR: an 800 m x 800 m area at 0.1 m/px. Larger areas are rendered as tiles
    # (render_static_layer(bounds_m=...)), as Apollo renders a base image around the ego.
    max_layer_px: int = 64_000_000

    def __post_init__(self) -> None:
        s = "raster"
        number(s, "extent_m", self.extent_m, 1.0, 500.0)
        number(s, "resolution_m_per_px", self.resolution_m_per_px, 0.01, 1.0)
        crop = self.extent_m / self.resolution_m_per_px
        if abs(crop - round(crop)) > 1e-6:
            raise ConfigError(
                f"raster.extent_m / resolution_m_per_px = {crop} must be a whole number of pixels",
                section=s, key="extent_m",
            )
        number(s, "crop_px", round(crop), 16, 4096, integer=True)
        number(s, "ahead_m", self.ahead_m, 0.0, self.extent_m, open_lo=True)
        if self.ahead_m >= self.extent_m:
            raise ConfigError("raster.ahead_m must leave room behind the target", section=s, key="ahead_m")
        # Upsampling past the full-resolution crop adds pixels but no information.
        number(s, "output_px", self.output_px, 16, round(crop), integer=True)
        if self.resample not in RESAMPLE_MODES:
            raise ConfigError(f"raster.resample must be one of {RESAMPLE_MODES}", section=s, key="resample")
        number(s, "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        # The paper's raster shows at least a second of motion; a shorter trail carries little.
        number(s, "history_s", self.history_s, 1.0, 10.0)
        steps = self.history_s / self.step_s
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError(f"raster.history_s / step_s = {steps} must be whole", section=s, key="history_s")
        number(s, "max_gap_s", self.max_gap_s, 0.0, 10.0)
        for key in ("road_bgr", "junction_bgr", "crosswalk_bgr", "boundary_bgr", "agent_bgr", "target_bgr"):
            value = getattr(self, key)
            if not isinstance(value, tuple) or len(value) != 3:
                raise ConfigError(f"raster.{key} must be three integers (B, G, R)", section=s, key=key)
            for channel in value:
                number(s, key, channel, 0, 255, integer=True)
        number(s, "boundary_px", self.boundary_px, 1, 50, integer=True)
        number(s, "centerline_px", self.centerline_px, 1, 50, integer=True)
        number(s, "centerline_saturation", self.centerline_saturation, 0, 255, integer=True)
        number(s, "centerline_value", self.centerline_value, 0, 255, integer=True)
        number(s, "layer_margin_m", self.layer_margin_m, 0.0, 1000.0)
        number(s, "max_layer_px", self.max_layer_px, 1, 2**31 - 1, integer=True)

    @property
    def crop_px(self) -> int:
        """Side of the full-resolution crop (400 at the defaults)."""
        return round(self.extent_m / self.resolution_m_per_px)

    @property
    def history_steps(self) -> int:
        """History samples per agent, the current one included (11 at the defaults: 0.0 .. 1.0 s)."""
        return round(self.history_s / self.step_s) + 1

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON types, for a bundle's metadata."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_dict(cls, data: Any) -> RasterConfig:
        """The inverse of as_dict. Unknown keys are refused (a bundle from a newer renderer); missing keys
        take the defaults, so a field added later must default to the earlier behaviour."""
        if not isinstance(data, dict):
            raise ConfigError("raster config must be an object", section="raster")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"unknown raster config keys {unknown}", section="raster", key=unknown[0])
        values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
        return cls(**values)

    def static_dict(self) -> dict[str, Any]:
        """The fields the static layer depends on."""
        full = self.as_dict()
        return {k: full[k] for k in _STATIC_FIELDS}

    def static_digest(self) -> str:
        """sha256 of static_dict: a layer records it so it is never cropped under another config."""
        return _digest(self.static_dict())


def _digest(doc: dict[str, Any]) -> str:
    # Canonical JSON: sorted keys and repr floats, so equal configs hash equally on every machine.
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()

