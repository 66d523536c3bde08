"""H.264 mp4 videos (yuv420p, so every browser plays them) and captions for the videos a person
watches (a strip below the camera image; data set videos carry none)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["write_mp4", "caption", "top_level_boxes"]


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float = 20.0) -> Path:
    """Write RGB uint8 frames (H, W, 3; H and W even) as an H.264 mp4. Writes to a temporary name
    first so an interrupted write never leaves a truncated video under the final name."""
    import av

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not len(frames):
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    tmp = path.with_name(path.stem + ".partial.mp4")
    # faststart is the mp4 muxer's option (a stream ignores it): the index (moov) is moved
    # before the frames, so a browser can play the file while it downloads
    with av.open(str(tmp), mode="w", format="mp4", container_options={"movflags": "+faststart"}) as container:
        stream = container.add_stream("libx264", rate=int(round(fps)))
        stream.width, stream.height = w - w % 2, h - h % 2
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast"}
        for frame in frames:
            img = np.ascontiguousarray(frame[: stream.height, : stream.width, :3])
            container.mux(stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        container.mux(stream.encode())
    os.replace(tmp, path)
    return path


def top_level_boxes(path: str | os.PathLike) -> list[str]:
    """The mp4 file's top-level box types in file order (``moov`` before ``mdat``: it streams)."""
    boxes, data = [], Path(path).read_bytes()
    at = 0
    while at + 8 <= len(data):
        size, kind = int.from_bytes(data[at:at + 4], "big"), data[at + 4:at + 8].decode("latin-1")
        if size == 1:  # 64-bit size follows
            size = int.from_bytes(data[at + 8:at + 16], "big")
        elif size == 0:  # to the end of the file
            size = len(data) - at
        boxes.append(kind)
        at += max(size, 8)
    return boxes


def caption(frame: np.ndarray, text: str, color: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """``frame`` with a dark strip added below it that carries ``text``: the camera image itself is
    left as it was (no pixel of it is drawn on), so a frame of a captioned video is still the raw
    render above the strip. For videos a person watches (evaluation reports), never for the frames
    of a data set: a policy trained on captioned pixels could read the task from the text."""
    import cv2

    image = np.asarray(frame)
    h, w = image.shape[:2]
    band = max(16, h // 12)
    band += band % 2  # H.264 in yuv420p needs an even height
    strip = np.full((band, w) + image.shape[2:], 24, dtype=image.dtype)
    scale = band / 32.0
    # shrink long captions to fit the frame's width
    width = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]
    if width > w - 8:
        scale *= (w - 8) / width
    cv2.putText(strip, text, (4, int(band * 0.72)), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)
    return np.concatenate([image, strip], axis=0)
