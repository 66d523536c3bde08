"""H.264 mp4 videos (yuv420p, so every browser plays them) and frame captions."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["write_mp4", "caption"]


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
    with av.open(str(tmp), mode="w") as container:
        stream = container.add_stream("libx264", rate=int(round(fps)))
        stream.width, stream.height = w - w % 2, h - h % 2
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast", "movflags": "+faststart"}
        for frame in frames:
            img = np.ascontiguousarray(frame[: stream.height, : stream.width, :3])
            container.mux(stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")))
        container.mux(stream.encode())
    os.replace(tmp, path)
    return path


def caption(frame: np.ndarray, text: str, color: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """``frame`` with ``text`` drawn on a dark band at the top."""
    import cv2

    out = np.array(frame, copy=True)
    h, w = out.shape[:2]
    band = max(14, h // 14)
    out[:band] = (out[:band] * 0.35).astype(out.dtype)
    scale = band / 30.0
    # shrink long captions to fit the frame's width
    width = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0]
    if width > w - 8:
        scale *= (w - 8) / width
    cv2.putText(out, text, (4, int(band * 0.75)), cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)
    return out
