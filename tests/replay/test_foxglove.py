"""Foxglove view of the store: every JSON message decodes and conforms to its declared schema,
observations of image-like games come as foxglove.RawImage, and old files still load."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from muzero.replay.store import ARRAYS_ENCODING, GameWriter, read_games
from muzero.replay.store.foxglove import (
    PALETTE,
    RAW_IMAGE_SCHEMA,
    decode_raw_image,
    image_layout,
    observation_pixels,
    policy_entropy,
    raw_image_message,
    schema_errors,
)
from tests.replay.test_store import make_game


def _chw_game(index: int):
    """A MinAtar-like game in the games' channels-first layout: [4, 10, 10] bool planes."""
    record = make_game(index, "minatar")
    record.observations = np.ascontiguousarray(np.moveaxis(record.observations, -1, 1))
    record.game_id = f"chw-{index}"
    return record


def _messages(path: Path):
    with open(path, "rb") as f:
        yield from make_reader(f).iter_messages()


@pytest.mark.parametrize("step_records", ["light", "full"])
def test_every_json_message_conforms_to_its_schema(tmp_path: Path, step_records: str) -> None:
    records = [make_game(i, kind) for i, kind in enumerate(["tictactoe", "minatar", "pixels",
                                                            "vector"] * 2)]  # fmt: skip
    records.append(_chw_game(20))
    records[0].root_values[1] = np.nan  # written as null, which the schema must allow
    records[3].rewards[0] = np.inf
    with GameWriter(tmp_path, "a0", {}, step_records=step_records) as writer:
        for record in records:
            writer.write(record)
    (path,) = tmp_path.glob("*.mcap")
    counts: dict[str, int] = {}
    images: dict[str, list[dict]] = {}
    for schema, channel, message in _messages(path):
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/arrays":
            assert schema is None and channel.message_encoding == ARRAYS_ENCODING
            continue
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
        value = json.loads(message.data)
        declared = json.loads(schema.data)
        assert schema_errors(value, declared) == [], (channel.topic, value)
        if channel.topic == "/image":
            assert schema.name == "foxglove.RawImage"
            images.setdefault(str(message.log_time // 10**9), []).append(value)
    lengths = {r.game_id: r.length for r in records}
    assert counts["/game"] == len(records)
    assert counts["/step"] == sum(lengths.values())
    # Images for minatar [10, 10, 4], pixels [8, 8, 3] and the channels-first game only.
    image_like = [r for r in records if r.game in ("minatar", "pixels")]
    assert counts["/image"] == sum(r.length for r in image_like)
    assert read_games(path).problems == []


def test_image_messages_round_trip_the_pixels(tmp_path: Path) -> None:
    records = [make_game(1, "pixels"), _chw_game(2)]
    with GameWriter(tmp_path, "a0", {}, step_records="none") as writer:
        for record in records:
            writer.write(record)
    (path,) = tmp_path.glob("*.mcap")
    decoded = [json.loads(m.data) for _, c, m in _messages(path) if c.topic == "/image"]
    expected = [observation_pixels(o) for r in records for o in r.observations]
    assert len(decoded) == len(expected)
    for message, pixels in zip(decoded, expected, strict=True):
        np.testing.assert_array_equal(decode_raw_image(message), pixels)
        assert message["width"] == pixels.shape[1] and message["height"] == pixels.shape[0]
    # RGB frames pass through unchanged.
    np.testing.assert_array_equal(decode_raw_image(decoded[0]), records[0].observations[0])
    assert decoded[0]["encoding"] == "rgb8" and decoded[0]["step"] == 8 * 3


def test_image_option_and_step_spacing(tmp_path: Path) -> None:
    off, on = tmp_path / "off", tmp_path / "on"
    off.mkdir()
    on.mkdir()
    with GameWriter(off, "a0", {}, images=False) as writer:
        writer.write(make_game(1, "pixels"))
    game = make_game(2, "tictactoe", length=4)
    with GameWriter(on, "a0", {}, images=True, step_interval_ns=50_000_000) as writer:
        writer.write(game)
    assert not [c for _, c, _ in _messages(next(off.glob("*.mcap"))) if c.topic == "/image"]
    messages = list(_messages(next(on.glob("*.mcap"))))
    images = [json.loads(m.data) for _, c, m in messages if c.topic == "/image"]
    # A board's [3, 3, 2] planes forced on are drawn channels-first: a 3 x 2 picture.
    assert len(images) == 4 and (images[0]["height"], images[0]["width"]) == (3, 2)
    steps = [m.log_time for _, c, m in messages if c.topic == "/step"]
    assert np.all(np.diff(steps) == 50_000_000)
    ((_, _, summary),) = [x for x in messages if x[1].topic == "/game"]
    assert summary.log_time == steps[0] + 4 * 50_000_000
    assert images[1]["timestamp"] == {"sec": steps[1] // 10**9, "nsec": steps[1] % 10**9}


def test_light_step_records_carry_the_policy_entropy(tmp_path: Path) -> None:
    game = make_game(3, "vector", length=5)
    with GameWriter(tmp_path, "a0", {}) as writer:
        writer.write(game)
    steps = [json.loads(m.data) for _, c, m in _messages(next(tmp_path.glob("*.mcap")))
             if c.topic == "/step"]  # fmt: skip
    got = [s["policy_entropy"] for s in steps]
    np.testing.assert_allclose(got, policy_entropy(game.policy_targets), rtol=1e-12)
    assert policy_entropy(np.array([[0.5, 0.5, 0.0], [1.0, 0.0, 0.0]])) == pytest.approx(
        [np.log(2), 0.0]
    )


def test_image_layout_and_pixels() -> None:
    assert image_layout((2, 3, 3)) is None  # tic-tac-toe
    assert image_layout((2, 6, 7)) is None  # connect four
    assert image_layout((111, 8, 8)) is None  # chess planes: not a picture
    assert image_layout((4,)) is None
    assert image_layout((4, 10, 10)) == "chw"
    assert image_layout((10, 10, 4)) == "hwc"
    assert image_layout((84, 84)) == "hw"
    assert image_layout((3, 96, 96)) == "chw"
    planes = np.zeros((4, 8, 8), np.bool_)
    planes[2, 0, 0] = True
    planes[1, 1, 1] = planes[3, 1, 1] = True  # the higher plane draws on top
    pixels = observation_pixels(planes)
    assert pixels.shape == (8, 8, 3) and pixels.dtype == np.uint8
    assert pixels[0, 0].tolist() == PALETTE[2].tolist()
    assert pixels[1, 1].tolist() == PALETTE[3].tolist()
    assert pixels[2, 2].tolist() == [0, 0, 0]
    grey = observation_pixels(np.linspace(0, 1, 64, dtype=np.float32).reshape(1, 8, 8))
    assert grey.shape == (8, 8) and grey[0, 0] == 0 and grey[-1, -1] == 255


def test_raw_image_message_golden() -> None:
    pixels = np.array([[0, 255], [7, 8]], np.uint8)
    text = raw_image_message(pixels, 1_500_000_000, frame_id="obs")
    value = json.loads(text)
    assert value == {
        "timestamp": {"sec": 1, "nsec": 500_000_000},
        "frame_id": "obs",
        "width": 2,
        "height": 2,
        "encoding": "mono8",
        "step": 2,
        "data": base64.b64encode(bytes([0, 255, 7, 8])).decode(),
    }
    assert schema_errors(value, RAW_IMAGE_SCHEMA) == []


def test_schema_checker_catches_what_it_covers() -> None:
    schema = {
        "type": "object",
        "properties": {
            "n": {"type": "integer", "minimum": 0},
            "x": {"type": ["number", "null"]},
            "xs": {"type": "array", "items": {"type": "number"}},
            "t": {"type": "object", "properties": {"s": {"type": "integer", "maximum": 9}}},
        },
        "required": ["n"],
    }
    assert schema_errors({"n": 1, "x": None, "xs": [1, 2.5], "t": {"s": 9}}, schema) == []
    assert schema_errors({"x": 1.0}, schema) == ["$: missing required 'n'"]
    assert schema_errors({"n": True}, schema) == ["$.n: bool True is not integer"]
    assert schema_errors({"n": -1}, schema) == ["$.n: -1 < minimum 0"]
    assert schema_errors({"n": 0, "xs": [1, "a"]}, schema) == ["$.xs[1]: str 'a' is not number"]
    assert schema_errors({"n": 0, "t": {"s": 10}}, schema) == ["$.t.s: 10 > maximum 9"]
    assert schema_errors({"n": 0, "x": float("nan")}, schema) == [
        "$.x: float nan is not number or null"
    ]
    assert schema_errors([], schema) == ["$: list [] is not object"]
