"""``--method cond``: Cond registered as a method (what it does: :mod:`xrobot.methods.cond`)."""

from __future__ import annotations

import time

import numpy as np

from xrobot.errors import XRobotError
from xrobot.methods.registry import register_method
from xrobot.methods.base import Method, Trained, budget_overrides
from xrobot.methods.cond.configuration_cond import CondConfig
from xrobot.methods.cond.modeling_cond import COND_KIND, CondModel, EpisodicCond, LoadedCond

__all__ = ["CondMethod", "CondConfig", "CondModel", "LoadedCond", "EpisodicCond", "COND_KIND", "MAX_LEN"]

#: App. C.4: the longest demo and history read, per maze.
MAX_LEN = {"umaze": 250, "medium": 400}


class CondMethod(Method):
    names = ("cond",)
    # no --min-steps-per-epoch: an epoch is a pass over whole trajectories (App. C.4's 100 of them),
    # and a table protocol's floor, sized for per-sample batches, would multiply Cond's passes
    shared_options = frozenset({"align_epochs", "max_steps_per_epoch", "lr", "batch_size", "width"})
    checkpoint_kind = COND_KIND

    def training_config(self, cfg, domain, **overrides):
        if not hasattr(domain, "target_env"):
            raise XRobotError(f"--method {cfg.method} runs on `xrobot maze transfer` (the paper's Fig. 8), "
                              f"not on this domain")
        budget = budget_overrides(cfg)
        options = dict(seed=cfg.seed, device=cfg.device, max_len=MAX_LEN.get(cfg.maze, 250),
                       max_steps_per_epoch=cfg.max_steps_per_epoch)
        options.update({k: budget[k] for k in ("lr", "batch_size") if k in budget})
        if cfg.align_epochs is not None:
            options["epochs"] = cfg.align_epochs
        if cfg.width is not None:
            options["width"] = options["feedforward"] = cfg.width
        options.update(overrides)
        return CondConfig(**options).validate()

    def train(self, training) -> Trained:
        from xrobot.methods.cond.training_cond import COND_STATE_FILE, train_cond
        from xrobot.methods.rl.method_rl import STATE_DIR, episodes

        t, d, cfg = training, training.data, training.settings
        model = CondModel([d.src_proxy.state_dim, d.tgt_proxy.state_dim],
                          [d.src_proxy.action_dim, d.tgt_proxy.action_dim], t.domain.num_tasks, cfg).to(t.device)
        src, tgt, target = episodes(d.src_proxy), episodes(d.tgt_proxy), episodes(d.src_target)
        state = t.run.path / STATE_DIR
        state.mkdir(parents=True, exist_ok=True)
        start = time.time()
        hist = train_cond(model, src, [src, tgt], cfg, state / COND_STATE_FILE, progress=t.progress("cond"))
        # the demo each task is given at test time: one source demo, drawn by the seed
        rng = np.random.default_rng([cfg.seed, 4])
        demos = {}
        for s, a, k in src + target:
            demos.setdefault(k, []).append((s, a))
        model.set_demos({k: v[int(rng.integers(len(v)))] for k, v in demos.items()})
        t.finish("align", {"seconds": time.time() - start, "history": hist,
                           "demo_lengths": {str(k): int(model.demo_lengths[k]) for k in sorted(demos)}})
        return Trained(model, self.save, LoadedCond)

    def save(self, path, model, cfg, normalizers, meta=None):
        from xrobot.core.checkpoint import write_payload

        return write_payload(path, COND_KIND, 1, model, cfg, normalizers, meta)

    def load(self, payload: dict, path, device: str):
        from xrobot.core.checkpoint import restore

        return restore(payload, COND_KIND, 1, CondConfig, CondModel, LoadedCond, path, device)


register_method(CondMethod())
