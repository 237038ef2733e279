"""Foxglove-facing pieces of the replay store: observation images, RawImage messages, and a
small JSON-schema checker for the subset of JSON Schema the store's schemas use.

Image-like observations
-----------------------
``image_layout(shape)`` decides whether one observation (no step axis) is a picture:

- ``[H, W]`` with H, W >= 8: one grey channel;
- ``[C, H, W]`` (the games' channels-first convention, tried first) with H, W >= 8 and
  1 <= C <= 32;
- ``[H, W, C]`` with H, W >= 8 and C <= 4 (e.g. raw gymnasium frames).

Board games (tic-tac-toe [2, 3, 3], connect four [2, 6, 7]) are not image-like: their boards are
shown as text by the viewer, and Foxglove gets their ``/step`` plots only. More than 32 planes
(chess's 111) are feature stacks, not pictures.

Pixels: 3 channels are RGB, 1 channel is grey (``mono8``); any other channel count (MinAtar's
object planes) is drawn with a fixed palette, each pixel taking the colour of the highest-index
plane that is set, on black. bool is 0/255, floats in [0, 1] are scaled by 255, anything else is
clipped to [0, 255].
"""

from __future__ import annotations

import base64
import math
from typing import Any

import numpy as np

MAX_IMAGE_CHANNELS = 32
MIN_IMAGE_SIDE = 8

# A colour per plane (matplotlib's tab10, then lighter variants), for planes-to-RGB rendering.
PALETTE = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [188, 189, 34],
        [23, 190, 207],
        [250, 250, 250],
        [174, 199, 232],
        [255, 187, 120],
        [152, 223, 138],
        [255, 152, 150],
        [197, 176, 213],
        [196, 156, 148],
    ],
    dtype=np.uint8,
)

# foxglove.RawImage as published in foxglove/schemas (jsonschema/RawImage.json); `data` is the
# base64 text of the bytes, which is how JSON-encoded Foxglove messages carry byte arrays.
RAW_IMAGE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.RawImage",
    "description": "A raw image",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
            },
            "description": "Timestamp of image",
        },
        "frame_id": {"type": "string", "description": "Frame of reference for the image"},
        "width": {"type": "integer", "minimum": 0, "description": "Image width"},
        "height": {"type": "integer", "minimum": 0, "description": "Image height"},
        "encoding": {"type": "string", "description": "Encoding of the raw image data"},
        "step": {"type": "integer", "minimum": 0, "description": "Byte length of a single row"},
        "data": {"type": "string", "contentEncoding": "base64", "description": "Raw image data"},
    },
}


def image_layout(shape: tuple[int, ...]) -> str | None:
    """'hw', 'chw' or 'hwc' for an image-like observation shape (no step axis), else None."""
    shape = tuple(int(s) for s in shape)
    if len(shape) == 2:
        return "hw" if min(shape) >= MIN_IMAGE_SIDE else None
    if len(shape) != 3:
        return None
    c, h, w = shape
    if min(h, w) >= MIN_IMAGE_SIDE and 1 <= c <= MAX_IMAGE_CHANNELS:
        return "chw"
    h, w, c = shape
    if min(h, w) >= MIN_IMAGE_SIDE and 1 <= c <= 4:
        return "hwc"
    return None


def _to_uint8(x: np.ndarray) -> np.ndarray:
    if x.dtype == np.bool_:
        return x.astype(np.uint8) * 255
    if x.dtype == np.uint8:
        return x
    if x.dtype.kind == "f":
        finite = np.nan_to_num(x.astype(np.float64))
        if finite.size and finite.min() >= 0.0 and finite.max() <= 1.0:
            finite = finite * 255.0
        return np.clip(np.rint(finite), 0, 255).astype(np.uint8)
    return np.clip(x, 0, 255).astype(np.uint8)


def observation_pixels(observation: np.ndarray, layout: str | None = None) -> np.ndarray | None:
    """One observation as pixels: [H, W] uint8 (grey) or [H, W, 3] uint8 (RGB); None if no image.

    ``layout`` overrides the detection (e.g. ``"chw"`` to draw a small board's planes).
    """
    layout = layout or image_layout(observation.shape)
    return None if layout is None else frame_pixels(observation[None], layout)[0]


def frame_pixels(observations: np.ndarray, layout: str) -> np.ndarray:
    """Pixels of T observations at once: [T, H, W] or [T, H, W, 3] uint8 (see the module doc)."""
    if layout == "hw":
        return _to_uint8(observations)
    hwc = np.moveaxis(observations, 1, -1) if layout == "chw" else observations
    channels = hwc.shape[-1]
    if channels == 1:
        return _to_uint8(hwc[..., 0])
    if channels == 3:
        return np.ascontiguousarray(_to_uint8(hwc))
    # Planes: the colour of the last plane that is set, so later planes draw on top.
    active = hwc != 0
    index = np.where(active.any(-1), channels - 1 - np.argmax(active[..., ::-1], axis=-1), -1)
    rgb = PALETTE[np.maximum(index, 0) % len(PALETTE)]
    rgb[index < 0] = 0
    return rgb


def raw_image_message(pixels: np.ndarray, log_time_ns: int, frame_id: str = "observation") -> str:
    """A foxglove.RawImage JSON message of pixels [H, W] (mono8) or [H, W, 3] (rgb8)."""
    height, width = int(pixels.shape[0]), int(pixels.shape[1])
    encoding = "mono8" if pixels.ndim == 2 else "rgb8"
    step = width * (1 if pixels.ndim == 2 else 3)
    data = base64.b64encode(np.ascontiguousarray(pixels, dtype=np.uint8).tobytes()).decode()
    sec, nsec = divmod(int(log_time_ns), 1_000_000_000)
    return (
        f'{{"timestamp":{{"sec":{sec},"nsec":{nsec}}},"frame_id":"{frame_id}",'
        f'"width":{width},"height":{height},"encoding":"{encoding}","step":{step},'
        f'"data":"{data}"}}'
    )


def decode_raw_image(message: dict[str, Any]) -> np.ndarray:
    """Pixels [H, W] or [H, W, 3] uint8 back from a decoded foxglove.RawImage JSON message."""
    data = base64.b64decode(message["data"])
    height, width, step = message["height"], message["width"], message["step"]
    if len(data) != height * step:
        raise ValueError(f"RawImage data has {len(data)} bytes, expected {height} x {step}")
    channels = {"mono8": 1, "rgb8": 3}[message["encoding"]]
    pixels = np.frombuffer(data, np.uint8).reshape(height, width * channels)
    return pixels.reshape(height, width) if channels == 1 else pixels.reshape(height, width, 3)


def policy_entropy(policy: np.ndarray) -> np.ndarray:
    """Shannon entropy in nats of each row of policies [T, A] -> [T] float64 (0 log 0 = 0)."""
    p = np.asarray(policy, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(p > 0, -p * np.log(p), 0.0)
    return terms.sum(axis=-1)


_JSON_TYPES: dict[str, tuple[type, ...]] = {
    "object": (dict,),
    "array": (list,),
    "string": (str,),
    "boolean": (bool,),
    "null": (type(None),),
    "integer": (int,),
    "number": (int, float),
}


def _is_type(value: Any, name: str) -> bool:
    if name in ("integer", "number") and isinstance(value, bool):
        return False  # JSON true is not a number, though Python's bool is an int
    if name == "number" and isinstance(value, float) and not math.isfinite(value):
        return False
    return isinstance(value, _JSON_TYPES[name])


def schema_errors(value: Any, schema: dict[str, Any], where: str = "$") -> list[str]:
    """Every way ``value`` breaks ``schema``; [] when it conforms.

    Covers the JSON Schema keywords the store's schemas use: type (one or a list), properties,
    required, items, minimum, maximum. Unknown keywords are ignored, as the standard says.
    """
    errors: list[str] = []
    kinds = schema.get("type")
    if kinds is not None:
        kinds = [kinds] if isinstance(kinds, str) else list(kinds)
        if not any(_is_type(value, k) for k in kinds):
            return [f"{where}: {type(value).__name__} {value!r:.40} is not {' or '.join(kinds)}"]
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{where}: missing required {key!r}")
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                errors.extend(schema_errors(value[key], sub, f"{where}.{key}"))
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            errors.extend(schema_errors(item, schema["items"], f"{where}[{i}]"))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{where}: {value} < minimum {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{where}: {value} > maximum {schema['maximum']}")
    return errors
