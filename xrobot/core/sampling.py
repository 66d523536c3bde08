"""Mini-batch index streams: epochs without replacement, balanced across domains of unequal size."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Iterator

import numpy as np

from xrobot.errors import XRobotError

if TYPE_CHECKING:
    import torch

__all__ = ["IndexStream", "draw_batches", "epoch_batches", "steps_per_epoch", "check_epoch_bounds"]


class IndexStream:
    """An endless stream of index batches over ``range(n)``, one fresh permutation per pass.

    Batches are always full: when a pass runs out mid-batch, the batch is completed from the next
    permutation. So a domain smaller than the largest one simply cycles through its data more often
    within an alignment epoch, while every sample of a pass is seen exactly once.
    """

    def __init__(self, n: int, batch: int, rng: np.random.Generator):
        self.n, self.batch, self.rng = int(n), int(batch), rng
        self._perm = rng.permutation(self.n)
        self._pos = 0

    def state_dict(self) -> dict:
        """The current pass (permutation and position): with the generator's state, enough to
        continue the stream exactly (``xrobot.methods.latent.state``)."""
        import torch  # torch only where tensors are made: configs import this module

        return {"perm": torch.from_numpy(self._perm.copy()), "pos": self._pos}

    def load_state_dict(self, state: dict) -> None:
        perm = np.asarray(state["perm"], dtype=self._perm.dtype)
        if perm.shape != (self.n,):
            raise XRobotError(f"sampler state is a pass over {perm.shape[0]} samples, this stream has {self.n}")
        self._perm, self._pos = perm.copy(), int(state["pos"])

    def next(self) -> np.ndarray:
        parts, need = [], self.batch
        while need:
            if self._pos == self.n:
                self._perm, self._pos = self.rng.permutation(self.n), 0
            take = min(need, self.n - self._pos)
            parts.append(self._perm[self._pos:self._pos + take])
            self._pos += take
            need -= take
        return parts[0] if len(parts) == 1 else np.concatenate(parts)


def draw_batches(streams: list[IndexStream], steps: int) -> np.ndarray:
    """The next ``steps`` batches of every stream at once, ``[steps, len(streams), batch]``.

    Drawn step by step and, within a step, stream by stream: the order a loop calling each
    stream's :meth:`~IndexStream.next` once per step would draw them, so every index and the shared
    generator's state afterwards are the same; only the draws come earlier. One array for many
    steps means one upload to the device for them all, instead of one per step and domain."""
    if len({s.batch for s in streams}) != 1:
        raise XRobotError(f"draw_batches needs streams of one batch size, got {[s.batch for s in streams]}")
    out = np.empty((steps, len(streams), streams[0].batch), dtype=np.int64)
    for step in range(steps):
        for d, stream in enumerate(streams):
            out[step, d] = stream.next()
    return out


def epoch_batches(streams: list[IndexStream], steps: int, device: torch.device,
                  chunk: int = 1024) -> Iterator[torch.Tensor]:
    """The ``steps`` batches of an epoch, one ``[len(streams), batch]`` index tensor on ``device``
    per step, drawn by :func:`draw_batches` and uploaded ``chunk`` steps at a time (memory stays
    bounded however long the epoch is)."""
    import torch

    for first in range(0, steps, chunk):
        yield from torch.from_numpy(draw_batches(streams, min(chunk, steps - first))).to(device)


def steps_per_epoch(n: int, batch: int, cap: int | None = None, floor: int | None = None) -> int:
    """Steps for one pass over ``n`` samples in batches of ``batch`` (last one completed), raised
    to ``floor`` (several passes over small data: batches keep coming from the stream) and then
    capped at ``cap``."""
    steps = max(1, math.ceil(n / batch))
    if floor is not None:
        steps = max(steps, floor)
    return steps if cap is None else min(steps, cap)


def check_epoch_bounds(min_steps: int | None, max_steps: int | None) -> None:
    """Validate a config's ``min_steps_per_epoch`` / ``max_steps_per_epoch`` (None or >= 1, min <= max)."""
    for name, value in (("min_steps_per_epoch", min_steps), ("max_steps_per_epoch", max_steps)):
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
            raise XRobotError(f"{name} must be None or a positive integer, got {value!r}")
    if min_steps is not None and max_steps is not None and min_steps > max_steps:
        raise XRobotError(f"min_steps_per_epoch ({min_steps}) must not exceed max_steps_per_epoch ({max_steps})")
