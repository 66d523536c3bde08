"""Detecting MuJoCo's silent state resets.

When contacts go unstable MuJoCo finds "Nan, Inf or huge value in QACC", resets the whole state to
the model's reference pose (the cube jumps to the origin) and carries on, printing a warning and
writing MUJOCO_LOG.TXT into the working directory. The only reliable signal is the warning counter
in ``MjData.warning``; an episode in which it moved is never kept as a demonstration and is reported
separately in evaluation.
"""

from __future__ import annotations

import mujoco

__all__ = ["UNSTABLE_WARNINGS", "instability_count"]

UNSTABLE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                     mujoco.mjtWarning.mjWARN_BADQVEL)


def instability_count(data: mujoco.MjData) -> int:
    """How many times MuJoCo has reset ``data`` for a bad state since its last ``mj_resetData``."""
    return int(sum(data.warning[w].number for w in UNSTABLE_WARNINGS))
