"""The flat state vector the policies see, and the observation keys it is made of.

Per robot, in this order (robosuite observation keys, ``robot0_`` prefix):

    joint_pos_cos (n) | joint_pos_sin (n) | joint_vel (n) | eef_pos (3) | eef_quat (4, xyzw)
    | gripper_qpos (g) | gripper_qvel (g)

Sawyer (n=7, g=2): 32 dims; UR5e (n=6, Robotiq85 g=6): 37 dims, as in the paper (App. C.1). With
``object_state`` the cube's ``cube_pos (3) | cube_quat (4) | gripper_to_cube_pos (3)`` follow. The
layout is stored with every dataset and checkpoint so a mismatch is caught, not silently trained on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ["PROPRIO_KEYS", "OBJECT_KEYS", "ANCHOR_KEY", "StateLayout"]

PROPRIO_KEYS = (
    "robot0_joint_pos_cos",
    "robot0_joint_pos_sin",
    "robot0_joint_vel",
    "robot0_eef_pos",
    "robot0_eef_quat",
    "robot0_gripper_qpos",
    "robot0_gripper_qvel",
)
OBJECT_KEYS = ("cube_pos", "cube_quat", "gripper_to_cube_pos")
#: The block every robot measures alike: the grip site's position in the world frame (the cube's
#: positions are the same for every robot). The anchor of ``--anchor-weight``, and what
#: ``xrobot diagnose`` reads out of the latents.
ANCHOR_KEY = "robot0_eef_pos"


@dataclass(frozen=True)
class StateLayout:
    """Names and sizes of the blocks of a flat state vector."""

    keys: tuple[str, ...]
    sizes: tuple[int, ...]

    @classmethod
    def from_obs(cls, obs: Mapping[str, np.ndarray], object_state: bool = False) -> "StateLayout":
        return cls.of_keys(obs, PROPRIO_KEYS + (OBJECT_KEYS if object_state else ()))

    @classmethod
    def of_keys(cls, obs: Mapping[str, np.ndarray], keys: tuple[str, ...]) -> "StateLayout":
        """The layout of ``keys`` (in that order), each block as large as ``obs`` holds it."""
        return cls(tuple(keys), tuple(int(np.size(obs[k])) for k in keys))

    @property
    def dim(self) -> int:
        return sum(self.sizes)

    def flatten(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """One flat float32 state from an observation dict (or a dict of [T, size] arrays)."""
        parts = [np.asarray(obs[k], dtype=np.float32) for k in self.keys]
        return np.concatenate(parts, axis=-1)

    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for key, size in zip(self.keys, self.sizes):
            out[key] = slice(start, start + size)
            start += size
        return out

    def to_json(self) -> str:
        return json.dumps({"keys": list(self.keys), "sizes": list(self.sizes)})

    @classmethod
    def from_json(cls, text: str) -> "StateLayout":
        d = json.loads(text)
        return cls(tuple(d["keys"]), tuple(int(s) for s in d["sizes"]))
