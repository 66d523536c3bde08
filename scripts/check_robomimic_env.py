"""Check a robot demo file with robomimic's own environment code: the env that robomimic rebuilds
from the file's ``env_args`` (as its rollouts and ``dataset_states_to_obs.py`` do) replays every
demo, and its resets place the cube at the file's tasks only.

robomimic 0.3.0, the newest release on PyPI, imports ``mujoco_py`` in ``robomimic.envs.env_robosuite``
and so cannot build robosuite 1.5 envs; its current source (0.5.0 at the time of writing) can.
Run this in xrobot's environment with a checkout of robomimic's source first on the path (its own
dependencies beyond xrobot's are not needed for this)::

    git clone https://github.com/ARISE-Initiative/robomimic /tmp/robomimic-src
    PYTHONPATH=/tmp/robomimic-src python scripts/check_robomimic_env.py data/UR5e_osc.hdf5

For each demo: ``EnvUtils.create_env_from_metadata(env_meta=env_args)``, ``reset_to({"states":
states[0], "model": model_file})``, the stored actions stepped; the largest deviation of the
env's state from the stored states (0 expected), robomimic's ``is_success``, and its ``object``
observation against the file's. Then ``--resets`` plain resets, each cube position matched to a
task. Exit status 1 on any mismatch.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("demo_file", help="an xrobot robot demo file (xrobot collect)")
    p.add_argument("--resets", type=int, default=12, help="plain resets to check the cube's position on")
    args = p.parse_args(argv)

    import h5py
    import numpy as np
    import robomimic

    import xrobot.arm.envs.lift  # noqa: F401  registers XLift with robosuite
    from xrobot.arm.envs.tasks import NUM_TASKS, block_xy

    print(f"robomimic {robomimic.__version__} from {robomimic.__file__}")
    try:
        import robomimic.envs.env_robosuite  # noqa: F401  (what create_env_from_metadata builds)
        import robomimic.utils.env_utils as EnvUtils
        import robomimic.utils.obs_utils as ObsUtils
    except ImportError as e:
        print(f"FAILED: robomimic's env code does not import ({e}); robomimic 0.3.0 needs mujoco_py, "
              f"use robomimic's current source")
        return 1
    failures = 0
    ObsUtils.initialize_obs_modality_mapping_from_dict(
        {"low_dim": ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]})
    with h5py.File(args.demo_file, "r") as f:
        meta = json.loads(f["data"].attrs["env_args"])
        tasks = meta["env_kwargs"].get("task_ids")
        held = sorted({int(f["data"][d].attrs["task_id"]) for d in f["data"]})
        print(f"env_args: env {meta['env_name']}, task_ids {tasks}; the file holds tasks {held}")
        if tasks != held:
            print("MISMATCH: env_args do not name the file's tasks")
            failures += 1
        env = EnvUtils.create_env_from_metadata(env_meta=meta, render=False, render_offscreen=False,
                                                use_image_obs=False)
        for name in f["data"]:
            g = f["data"][name]
            states, actions = g["states"][()], g["actions"][()]
            env.reset()
            obs = env.reset_to({"states": states[0], "model": g.attrs["model_file"]})
            deviation = 0.0
            for t, action in enumerate(actions):
                deviation = max(deviation, float(np.abs(env.get_state()["states"] - states[t]).max()))
                obs, _, _, _ = env.step(action)
            success = bool(env.is_success()["task"])
            same_object = np.allclose(obs["object"], g["next_obs/object"][-1], atol=1e-8)
            ok = deviation == 0.0 and success and same_object
            failures += not ok
            print(f"{name}: {len(actions)} steps, largest state deviation {deviation:g}, success {success}, "
                  f"object observation {'equal' if same_object else 'DIFFERENT'}{'' if ok else '  MISMATCH'}")
    seen = []
    for _ in range(args.resets):
        env.reset()
        xy = env.env.cube_pos()[:2] - env.env.table_offset[:2]
        near = [k for k in range(NUM_TASKS) if np.allclose(xy, block_xy(k), atol=0.01)]
        seen.append(near[0] if len(near) == 1 else None)
    strays = [k for k in seen if k not in held]
    failures += bool(strays)
    print(f"{args.resets} resets placed the cube at tasks {sorted(set(k for k in seen if k is not None))}"
          f"{'' if not strays else f'  MISMATCH: {strays} not in the file'}")
    print("OK" if not failures else f"FAILED: {failures} mismatches")
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
