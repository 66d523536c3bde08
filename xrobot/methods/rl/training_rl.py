"""RL in the target domain with a method's own reward (stable-baselines3's DDPG or SAC), resumable
and with a learning curve.

:class:`RewardEnv` wraps the domain's target env (its target task set on every reset): states come
out normalised with the run's target normaliser, and the reward is the method's
``reward(state, t)`` of the state reached at step ``t``, in place of the env's sparse one (success
still ends an episode, and is recorded). :func:`train_rl` runs the algorithm for
``cfg.env_steps`` steps, saving its state (model, replay buffer, curve) under ``state_dir`` every
``cfg.save_every`` steps and when interrupted, and continues from that state when it finds one.
"""

from __future__ import annotations

import json
import sys
from collections import deque
from pathlib import Path
from typing import Callable

import numpy as np

from xrobot.errors import XRobotError

__all__ = ["RewardEnv", "train_rl", "require", "tracking_reward", "curve_rise", "RL_MODEL_FILE", "RL_BUFFER_FILE",
           "RL_CURVE_FILE"]

RL_MODEL_FILE, RL_BUFFER_FILE, RL_CURVE_FILE = "rl_model.zip", "rl_buffer.pkl", "rl_curve.json"


def require(module: str, method: str):
    """``import module``, or a one-line error saying which extra installs it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise XRobotError(f"--method {method} needs {module.split('.')[0]}: install xrobot's baselines extra "
                          f"(pip install -e '.[baselines]', which scripts/setup.sh does)") from None


def _gym():
    import gymnasium

    return gymnasium


class RewardEnv(_gym().Wrapper):
    """The target env on one goal, normalised states, the method's reward (see the module doc)."""

    def __init__(self, env, goal: int, normalizer, reward: Callable[[np.ndarray, int], float]):
        super().__init__(env)
        gym = _gym()
        self.goal, self.normalizer, self.reward = int(goal), normalizer, reward
        shape = env.observation_space.shape
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape, np.float32)
        self.t = 0

    def _norm(self, obs: np.ndarray) -> np.ndarray:
        return self.normalizer.normalize(np.asarray(obs, np.float32)[None])[0].astype(np.float32)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options={**(options or {}), "goal": self.goal})
        self.t = 0
        return self._norm(obs), info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        self.t += 1
        s = self._norm(obs)
        info = {**info, "is_success": bool(info.get("success", False))}
        return s, float(self.reward(s, self.t)), terminated, truncated, info


def curve_rise(curve: list[dict], key: str = "success_rate") -> float | None:
    """How much a learning curve (:func:`train_rl`'s points) still rose at its end: the mean of
    ``key`` over the last quarter of its points minus the mean over the quarter before (at least
    one point each). Near zero, the curve has flattened at this budget; clearly above zero, more
    environment steps would still pay. None for a curve of fewer than two points."""
    if not curve or len(curve) < 2:
        return None
    q = max(1, len(curve) // 4)
    values = [float(p[key]) for p in curve]
    return float(np.mean(values[-q:]) - np.mean(values[-2 * q:-q]))


def tracking_reward(expert_features: list[np.ndarray], encode_target: Callable[[np.ndarray], np.ndarray]):
    """App. C.4's reward for CCA and IfO: ``r(s_y^t) = -mean_tau ||g(s_y^t) - f(s_x,tau^t)||^2``
    over the source domain's expert trajectories ``tau`` of the target task, given as their
    feature sequences ``f(s_x,tau)``; a trajectory shorter than ``t`` is padded with its last
    state (the paper pads its trajectories to one length). Precomputed per ``t`` as
    ``||g||^2 - 2 g.mean_f + mean ||f||^2``."""
    length = max(len(f) for f in expert_features)
    padded = np.stack([np.concatenate([f, np.repeat(f[-1:], length - len(f), 0)]) for f in expert_features])
    mean_f = padded.mean(0)
    mean_sq = (padded ** 2).sum(-1).mean(0)

    def reward(s: np.ndarray, t: int) -> float:
        g = encode_target(s)
        i = min(t, length - 1)
        return float(-(g @ g - 2 * g @ mean_f[i] + mean_sq[i]))

    reward.length = length  # type: ignore[attr-defined]
    reward.features = padded  # type: ignore[attr-defined]
    return reward


def _algorithm(cfg):
    sb3 = require("stable_baselines3", getattr(type(cfg), "METHOD", "an RL baseline"))
    return {"ddpg": sb3.DDPG, "sac": sb3.SAC}[cfg.rl_algorithm]


def _build(cfg, env, seed: int):
    from stable_baselines3.common.noise import NormalActionNoise

    algo = _algorithm(cfg)
    kwargs = dict(learning_rate=cfg.rl_lr, buffer_size=min(cfg.buffer_size, cfg.env_steps),
                  learning_starts=min(cfg.learning_starts, cfg.env_steps // 2), batch_size=cfg.rl_batch_size,
                  tau=cfg.tau, gamma=cfg.gamma, train_freq=1, gradient_steps=1,
                  policy_kwargs={"net_arch": list(cfg.actor_hidden)}, seed=seed, device="cpu", verbose=0)
    if cfg.rl_algorithm == "ddpg" and cfg.action_noise > 0:
        n = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), cfg.action_noise * np.ones(n))
    return algo("MlpPolicy", env, **kwargs)


def train_rl(cfg, env, state_dir: str | Path, seed: int, progress: bool = True, desc: str = "rl"):
    """Run ``cfg.rl_algorithm`` on ``env`` (a :class:`RewardEnv`) until ``cfg.env_steps`` steps,
    resuming from ``state_dir`` when an earlier, interrupted call left its state there.

    Returns ``(model, record)``: the stable-baselines3 model and the phase record, whose
    ``learning_curve`` has, every ``cfg.log_every`` steps, ``env_steps``, ``episodes``,
    ``success_rate`` and ``episode_return`` (means over the last ``cfg.curve_window`` finished
    episodes) and ``seconds``."""
    import time

    from xrobot.report import progress_bar

    state_dir = Path(state_dir)
    state_dir.mkdir(parents=True, exist_ok=True)
    model_file, buffer_file, curve_file = (state_dir / f for f in (RL_MODEL_FILE, RL_BUFFER_FILE, RL_CURVE_FILE))
    algo = _algorithm(cfg)
    if model_file.exists() and curve_file.exists():
        model = algo.load(model_file, env=env, device="cpu")
        if buffer_file.exists():
            model.load_replay_buffer(buffer_file)
        saved = json.loads(curve_file.read_text())
        resumed_at = int(model.num_timesteps)
        if progress:
            print(f"{desc}: resuming from {state_dir} at {resumed_at} environment steps", file=sys.stderr)
    else:
        model, saved, resumed_at = _build(cfg, env, seed), {"curve": [], "returns": [], "successes": [],
                                                              "seconds": 0.0}, 0
    curve: list[dict] = saved["curve"]
    returns = deque(saved["returns"], maxlen=cfg.curve_window)
    successes = deque(saved["successes"], maxlen=cfg.curve_window)
    episodes = [int(curve[-1]["episodes"]) if curve else 0]
    start, before = time.time(), float(saved["seconds"])
    bar = progress_bar(cfg.env_steps, desc, "step", progress)
    bar.update(resumed_at)

    def save() -> None:
        model.save(model_file)
        model.save_replay_buffer(buffer_file)
        curve_file.write_text(json.dumps({"curve": curve, "returns": list(returns), "successes": list(successes),
                                          "seconds": before + time.time() - start}))

    record = CurveRecorder(cfg, bar, curve, returns, successes, episodes[0], before + 0.0, start, save)

    remaining = cfg.env_steps - resumed_at
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=record, reset_num_timesteps=False)
    except KeyboardInterrupt:
        save()  # the steps taken so far, for the rerun to continue from
        raise
    finally:
        bar.close()
    save()
    return model, {"seconds": before + time.time() - start, "env_steps": int(model.num_timesteps),
                   "resumed_at": resumed_at, "algorithm": cfg.rl_algorithm, "learning_curve": curve,
                   "history": {"success_rate": [p["success_rate"] for p in curve],
                               "episode_return": [p["episode_return"] for p in curve],
                               "env_steps": [p["env_steps"] for p in curve]}}


class CurveRecorder:
    """An RL run's per-step bookkeeping, called by stable-baselines3 after every environment step
    with the algorithm's locals (its callable-callback form): episode returns and successes, the
    learning curve every ``cfg.log_every`` steps, the progress bar, a save every ``cfg.save_every``."""

    def __init__(self, cfg, bar, curve: list[dict], returns: deque, successes: deque, episodes: int,
                 seconds_before: float, start: float, save: Callable[[], None]):
        self.cfg, self.bar, self.curve, self.returns, self.successes = cfg, bar, curve, returns, successes
        self.episodes, self.seconds_before, self.start, self.save = episodes, seconds_before, start, save
        self.current = 0.0

    def __call__(self, locals_: dict, globals_: dict) -> bool:
        import time

        cfg = self.cfg
        self.current += float(locals_["rewards"][0])
        if locals_["dones"][0]:
            self.returns.append(self.current)
            self.successes.append(float(locals_["infos"][0].get("is_success", False)))
            self.episodes += 1
            self.current = 0.0
        n = locals_["self"].num_timesteps
        self.bar.update(1)
        if n % cfg.log_every == 0 or n == cfg.env_steps:
            point = {"env_steps": n, "episodes": self.episodes,
                     "success_rate": float(np.mean(self.successes)) if self.successes else 0.0,
                     "episode_return": float(np.mean(self.returns)) if self.returns else 0.0,
                     "seconds": self.seconds_before + time.time() - self.start}
            self.curve.append(point)
            self.bar.set_postfix({"success": f"{point['success_rate']:.2f}", "return": f"{point['episode_return']:.3g}"})
        if n % cfg.save_every == 0:
            self.save()
        return True
