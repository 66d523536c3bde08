"""GAMA (Kim et al. 2020), the paper's main zero-shot baseline, as a registered method
(:mod:`xrobot.methods.gama`: direct state and action maps between the domains)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from xrobot.methods.registry import register_method
from xrobot.methods.base import Method, Trained, budget_overrides

__all__ = ["GamaMethod"]


class GamaMethod(Method):
    """GAMA's four phases (dynamics, source policy, maps, adaptation) through the same pipeline."""

    names = ("gama",)
    shared_options = frozenset({"lam", "task_conditioned_disc", "preset", "align_epochs", "adapt_epochs",
                         "max_steps_per_epoch", "min_steps_per_epoch", "lr", "batch_size", "width"})

    @property
    def checkpoint_kind(self) -> str:
        from xrobot.methods.gama.checkpoint_gama import GAMA_KIND

        return GAMA_KIND

    def training_config(self, cfg: Any, domain: Any, **overrides: Any):
        """GAMA with the budget and policy capacity the method has on this domain.

        The source policy copies the preset's common policy (layers, width, activation) and every
        phase gets the preset's epoch counts, so ``ours`` and ``gama`` differ in how they transfer,
        not in capacity or training length. Learning rate and batch size stay GAMA's (App. C.4)
        unless given; maps, discriminator and dynamics model keep dail's sizes."""
        from xrobot.methods.latent import AlignConfig
        from xrobot.methods.gama import GamaConfig

        budget = budget_overrides(cfg)
        preset = AlignConfig.preset(cfg.preset or domain.default_preset, **budget).validate()
        options = dict(lam=cfg.lam, seed=cfg.seed, device=cfg.device,
                       task_conditioned_disc=cfg.task_conditioned_disc,
                       max_steps_per_epoch=cfg.max_steps_per_epoch, min_steps_per_epoch=cfg.min_steps_per_epoch,
                       dynamics_epochs=preset.align_epochs, policy_epochs=preset.align_epochs,
                       align_epochs=preset.align_epochs, adapt_epochs=preset.adapt_epochs,
                       policy_hidden=(preset.hidden,) * preset.policy_layers, policy_activation=preset.activation)
        options.update({k: budget[k] for k in ("lr", "batch_size") if k in budget})
        options.update(overrides)
        return GamaConfig(**options).validate()

    def train(self, training) -> Trained:
        from xrobot.methods.gama import LoadedGama, per_phase_progress, phase_records, save_gama, train_gama

        t, data = training, training.data
        start = time.time()
        model, hist = train_gama(data.src_proxy, data.tgt_proxy, data.src_target, num_tasks=t.domain.num_tasks,
                                 cfg=t.settings, progress=per_phase_progress(lambda p: t.progress(f"gama {p}")))
        for name, record in phase_records(hist, time.time() - start).items():
            t.finish(name, record)
        sps = hist["align"].get("samples_per_s", [])
        t.metrics["throughput"] = {"align_samples_per_s": float(np.mean(sps)) if sps else 0.0}
        return Trained(model, save_gama, LoadedGama)

    def load(self, payload: dict, path: Any, device: str):
        from xrobot.methods.gama import load_gama_payload

        return load_gama_payload(payload, path, device)


register_method(GamaMethod())
