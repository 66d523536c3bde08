"""The shape every RL-adapted baseline (CCA, IfO, XIRL) shares as a registered method.

    align   the method's own state correspondence, from the proxy tasks' demos (no RL); saved to
            ``method_state/alignment.pt`` so an interrupted run does not redo it
    adapt   RL in the target domain on the target task with the method's reward
            (:func:`~xrobot.methods.rl.training_rl.train_rl`; resumes from ``method_state/``)

The checkpoint is the alignment's maps and the RL actor (:class:`TrackingModel`), plain tensors.
The domain supplies the env: ``domain.target_env()`` (the maze's target domain on its target goal).
"""

from __future__ import annotations

import dataclasses
import json
import time
from typing import Any, Callable

import numpy as np

from xrobot.errors import XRobotError
from xrobot.methods.base import Method, Trained

__all__ = ["RLBaselineMethod", "STATE_DIR", "episodes", "encoder_fn"]

#: A run directory's folder of a baseline's training state (alignment, RL model, buffer, curve).
STATE_DIR = "method_state"


def episodes(data) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """``(states, actions, task)`` of each episode of a :class:`~xrobot.core.data.DomainData`."""
    if data.episode_starts is None:
        raise XRobotError(f"domain {data.domain}: this baseline needs trajectories (DomainData.episode_starts)")
    bounds = list(np.asarray(data.episode_starts, dtype=np.int64)) + [len(data)]
    return [(data.states[a:b], data.actions[a:b], int(data.tasks[a])) for a, b in zip(bounds[:-1], bounds[1:])
            if b > a]


def encoder_fn(model, domain: int) -> Callable[[np.ndarray], np.ndarray]:
    """``model.encode`` on numpy (normalised) states of ``domain``, without gradients."""
    import torch

    def encode(s: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            x = torch.as_tensor(np.asarray(s, np.float32), device=model.device)
            single = x.ndim == 1
            z = model.encode(x.reshape(1, -1) if single else x, domain).cpu().numpy()
        return z[0] if single else z

    return encode


class RLBaselineMethod(Method):
    """A baseline aligned without RL and adapted by RL. Subclasses set the class attributes, the
    config class (``config_cls``) and implement :meth:`config_options`, :meth:`align` and
    :meth:`reward`."""

    config_cls: type = object
    loaded_cls: type = object
    #: the run options that map to config fields: run option -> config field
    run_fields: dict[str, str] = {"env_steps": "env_steps"}

    # -- config ----------------------------------------------------------------------------------
    def check_domain(self, cfg: Any, domain: Any) -> None:
        """Refuse a domain without an RL env (the robot) or a setting the method does not serve."""
        if not hasattr(domain, "target_env"):
            raise XRobotError(f"--method {cfg.method} adapts by RL in the maze's target domain: it runs on "
                              f"`xrobot maze transfer`, not on this domain")

    def config_options(self, cfg: Any, domain: Any) -> dict:
        """The config's fields a run sets beyond :attr:`run_fields` (seed and device are set here)."""
        return {}

    def training_config(self, cfg: Any, domain: Any, **overrides: Any):
        self.check_domain(cfg, domain)
        options = dict(seed=cfg.seed, device=cfg.device)
        options.update({field: getattr(cfg, name) for name, field in self.run_fields.items()
                        if getattr(cfg, name, None) is not None})
        options.update(self.config_options(cfg, domain))
        options.update(overrides)
        return self.config_cls(**options).validate()

    # -- training --------------------------------------------------------------------------------
    def new_model(self, training):
        d = training.data
        return self.model_cls(*_dims(d), training.domain.num_tasks, training.settings)

    def align(self, training, model) -> dict:
        """Fit ``model``'s state maps on the proxy tasks' (normalised) demos; returns the phase record."""
        raise NotImplementedError

    def reward(self, training, model) -> Callable[[np.ndarray, int], float]:
        """The RL reward ``r(normalised target state, t)`` for the target task."""
        raise NotImplementedError

    def train(self, training) -> Trained:
        import torch

        from xrobot.methods.rl.training_rl import RewardEnv, train_rl

        t = training
        state = t.run.path / STATE_DIR
        state.mkdir(parents=True, exist_ok=True)
        model = self.new_model(t).to(t.device)
        saved = state / "alignment.pt"
        if saved.exists():  # an interrupted run: its alignment stands (same options: the pipeline checked)
            blob = torch.load(saved, map_location="cpu", weights_only=True)
            model.load_state_dict(blob["model_state"])
            record = {**json.loads(blob["record_json"]), "resumed": True}
        else:
            start = time.time()
            record = self.align(t, model)
            record["seconds"] = time.time() - start
            torch.save({"model_state": {k: v.detach().cpu() for k, v in model.state_dict().items()},
                        "record_json": json.dumps(record)}, saved)
        t.finish("align", record)
        model.eval()
        reward = self.reward(t, model)
        env = RewardEnv(t.domain.target_env(), t.cfg.target_goal, t.normalizers[1], reward)
        try:
            sb3_model, rl_record = train_rl(t.settings, env, state, seed=t.settings.seed, progress=t.cfg.progress,
                                            desc=f"{self.names[0]} {t.settings.rl_algorithm}")
        finally:
            env.close()
        model.actor.copy_from(sb3_model)
        t.finish("adapt", rl_record)
        return Trained(model, self.save, self.loaded_cls)

    # -- checkpoint ------------------------------------------------------------------------------
    def save(self, path, model, cfg, normalizers, meta=None):
        from xrobot.core.checkpoint import write_payload

        return write_payload(path, self.checkpoint_kind, 1, model, cfg, normalizers, meta)

    def load(self, payload: dict, path: Any, device: str):
        from xrobot.core.checkpoint import restore

        return restore(payload, self.checkpoint_kind, 1, self.config_cls, self.model_cls, self.loaded_cls, path,
                       device)


def _dims(data) -> tuple[list[int], list[int]]:
    return ([data.src_proxy.state_dim, data.tgt_proxy.state_dim],
            [data.src_proxy.action_dim, data.tgt_proxy.action_dim])


def config_dict(cfg) -> dict:
    """Plain JSON-able dict of a config dataclass (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}


def learned_map_budget(cfg, keys: tuple[str, ...] = ("lr",)) -> dict:
    """The run's budget options as the options of a method's learned map (IfO's translation model,
    XIRL's embedding): ``keys`` of the explicit budget (learning rate, batch size), the alignment
    epochs as its epochs, the width as both hidden layers, and the steps per epoch; the RL keeps
    its own (App. C.4)."""
    from xrobot.methods.base import budget_overrides

    budget = budget_overrides(cfg)
    out = {k: budget[k] for k in keys if k in budget}
    if cfg.align_epochs is not None:
        out["epochs"] = cfg.align_epochs
    if cfg.width is not None:
        out["hidden"] = (cfg.width, cfg.width)
    out.update(max_steps_per_epoch=cfg.max_steps_per_epoch, min_steps_per_epoch=cfg.min_steps_per_epoch)
    return out
