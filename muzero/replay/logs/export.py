"""Export one game: an animated GIF of its frames (board text or game pixels, with the numbers),
or a single-game MCAP file laid out for watching in Foxglove."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from muzero.replay.logs.frames import GameView, image_frames
from muzero.replay.store import RESERVED_METADATA_KEYS, GameWriter, StoreError

_BACKGROUND = (255, 255, 255)
_INK = (0, 0, 0)
_MARGIN = 8
_MIN_PICTURE = 160  # pixels: small frames (10x10 MinAtar) are scaled up to at least this


def _text_size(font: ImageFont.ImageFont, text: str) -> tuple[int, int]:
    lines = text.splitlines() or [""]
    width = max(int(font.getbbox(line or " ")[2]) for line in lines)
    line_height = int(font.getbbox("Ag")[3]) + 2
    return width, line_height * len(lines)


def _draw_text(draw: ImageDraw.ImageDraw, xy: tuple[int, int], text: str, font) -> None:
    line_height = int(font.getbbox("Ag")[3]) + 2
    x, y = xy
    for i, line in enumerate(text.splitlines()):
        draw.text((x, y + i * line_height), line, fill=_INK, font=font)


def _picture(pixels: np.ndarray) -> Image.Image:
    scale = max(1, -(-_MIN_PICTURE // max(pixels.shape[0], 1)))
    image = Image.fromarray(pixels, mode="L" if pixels.ndim == 2 else "RGB").convert("RGB")
    return image.resize((image.width * scale, image.height * scale), Image.Resampling.NEAREST)


def gif_frames(view: GameView) -> list[Image.Image]:
    """One RGB image per frame of the game (T + 1): the picture (image-like games) above the
    frame text, or the frame text with its board; all the same size."""
    # The bitmap font is fixed-width, so the text columns and bars line up as in a terminal.
    font = ImageFont.load_default_imagefont()
    pixels = image_frames(view.record)
    pictures: list[Image.Image | None] = []
    texts: list[str] = []
    for t in range(view.num_frames):
        if pixels is not None:
            # The final position has no observation: show the last one again.
            pictures.append(_picture(pixels[min(t, len(pixels) - 1)]))
        else:
            pictures.append(None)
        texts.append(view.frame(t, show_board=pixels is None, ascii_only=True))
    sizes = [_text_size(font, text) for text in texts]
    width = max(
        max(w for w, _ in sizes), max((p.width for p in pictures if p is not None), default=0)
    )
    picture_height = max((p.height + _MARGIN for p in pictures if p is not None), default=0)
    height = picture_height + max(h for _, h in sizes)
    frames = []
    for picture, text in zip(pictures, texts, strict=True):
        image = Image.new("RGB", (width + 2 * _MARGIN, height + 2 * _MARGIN), _BACKGROUND)
        if picture is not None:
            image.paste(picture, (_MARGIN, _MARGIN))
        _draw_text(ImageDraw.Draw(image), (_MARGIN, _MARGIN + picture_height), text, font)
        # The bitmap font is 11 px tall: doubled, the numbers read at a normal size.
        frames.append(image.resize((image.width * 2, image.height * 2), Image.Resampling.NEAREST))
    return frames


def export_gif(view: GameView, path: str | Path, fps: float = 2.0) -> Path:
    """Write the game as an animated GIF, ``fps`` frames a second, looping."""
    path = Path(path)
    frames = gif_frames(view)
    duration = max(20, int(round(1000 / fps))) if fps > 0 else 500
    try:
        frames[0].save(
            path,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=duration,
            loop=0,
        )
    except OSError as e:
        raise StoreError(f"{path}: cannot write GIF: {e.strerror or e}") from None
    return path


def export_mcap(
    view: GameView, path: str | Path, metadata: dict[str, str], fps: float = 10.0
) -> Path:
    """Write the game alone to an MCAP file for Foxglove: full ``/step`` records spaced
    1/``fps`` s apart on the timeline, ``/image`` frames for image-like games; the file is also
    a replay store segment (``muzero replay`` reads it back)."""
    path = Path(path)
    interval = int(1e9 / fps) if fps > 0 else 100_000_000
    keep = {k: v for k, v in metadata.items() if k not in RESERVED_METADATA_KEYS}
    try:
        with tempfile.TemporaryDirectory(dir=path.parent if str(path.parent) else ".") as tmp:
            with GameWriter(
                tmp, "export", keep, step_records="full", step_interval_ns=interval
            ) as writer:
                writer.write(view.record)
            (written,) = writer.finished_paths
            shutil.move(written, os.fspath(path))
    except OSError as e:
        raise StoreError(f"{path}: cannot write MCAP: {e.strerror or e}") from None
    return path
