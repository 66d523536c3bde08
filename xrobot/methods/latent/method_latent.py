"""The paper's method (``ours``, ``ours-s``): a latent space aligned on both domains' proxy tasks,
then a common policy adapted on the source domain's target task (:mod:`xrobot.methods.latent`)."""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from xrobot.methods.registry import register_method
from xrobot.methods.base import Method, Trained, budget_overrides
from xrobot.methods.latent.configuration_latent import METHODS, AnchorOptions, LatentOptions

__all__ = ["LatentMethod", "throughput"]


class LatentMethod(Method):
    """``ours`` (the decoder reads the latent action) and ``ours-s`` (it also reads the state)."""

    names = METHODS
    option_classes = (LatentOptions, AnchorOptions)
    run_options = frozenset({"align_from"})
    resumable = True

    @property
    def checkpoint_kind(self) -> str:
        from xrobot.methods.latent.checkpoint_latent import CHECKPOINT_KIND

        return CHECKPOINT_KIND

    def training_config(self, cfg: Any, domain: Any, **overrides: Any):
        from xrobot.methods.latent.configuration_latent import AlignConfig

        # its own options by their one declaration (those the domain's run config offers)
        options = {f.name: getattr(cfg, f.name) for cls in self.option_classes for f in dataclasses.fields(cls)
                   if hasattr(cfg, f.name)}
        options.update(method=cfg.method, lam=cfg.lam, seed=cfg.seed, device=cfg.device,
                       task_conditioned_disc=cfg.task_conditioned_disc,
                       max_steps_per_epoch=cfg.max_steps_per_epoch, min_steps_per_epoch=cfg.min_steps_per_epoch)
        options.update(domain.method_settings())
        if cfg.tanh_latents:  # the preset's choice otherwise (Maze-D/MR's are bounded already)
            options["tanh_components"] = True
        if cfg.latent_action_dim is not None:
            options["latent_action_dim"] = cfg.latent_action_dim
        options.update(budget_overrides(cfg))
        options.update(overrides)
        return AlignConfig.preset(cfg.preset or domain.default_preset, **options).validate()

    def train(self, training) -> Trained:
        """Align on both domains' proxy tasks (or take the alignment a resumed run or
        ``--align-from`` left: ``training.aligned``), then adapt on the source's target task. The
        model as alignment left it is saved to ``aligned.pt`` for ``--align-from``."""
        from xrobot import __version__
        from xrobot.methods.latent import (ALIGN_STATE_FILE, LatentPolicyModel, adapt, align, alignment_phase,
                                           resumed_alignment_record, reused_alignment_record, save_alignment,
                                           save_checkpoint, saved_align_epochs)
        from xrobot.core.checkpoint import LoadedPolicy

        t, settings, data = training, training.settings, training.data
        if t.aligned is None:
            model = LatentPolicyModel([data.src_proxy.state_dim, data.tgt_proxy.state_dim],
                                      [data.src_proxy.action_dim, data.tgt_proxy.action_dim],
                                      t.domain.num_tasks, settings)
            state = t.run.path / ALIGN_STATE_FILE  # per-epoch state: an interrupted run resumes from it
            resumed_epochs = saved_align_epochs(state)
            start = time.time()
            hist = align(model, self.alignment_data(data), settings, progress=t.progress("align"),
                         state_file=state)
            record = alignment_phase(hist, time.time() - start, resumed_epochs)
            t.metrics["throughput"] = throughput(model, hist, t.device)
            save_alignment(t.run.aligned, model, settings, t.normalizers, t.domain.alignment_meta(data.layouts),
                           record, throughput=t.metrics["throughput"], xrobot_version=__version__)
            state.unlink(missing_ok=True)  # aligned.pt holds everything the rest of the run needs
        else:
            model = t.aligned.model.to(t.device)
            record = (reused_alignment_record(t.aligned, t.cfg.align_from) if t.cfg.align_from
                      else resumed_alignment_record(t.aligned))
            if "throughput" in t.aligned.meta:
                t.metrics["throughput"] = t.aligned.meta["throughput"]
        t.finish("align", record)
        t.domain.after_alignment(t, model)
        start = time.time()
        hist = adapt(model, self.adaptation_data(data), settings, progress=t.progress("adapt"))
        t.finish("adapt", {"seconds": time.time() - start, "history": hist})
        return Trained(model, save_checkpoint, LoadedPolicy)

    def alignment_data(self, data) -> list:
        """What the alignment trains on, one DomainData per domain: both domains' proxy tasks."""
        return [data.src_proxy, data.tgt_proxy]

    def adaptation_data(self, data):
        """What the common policy adapts on: the source domain's target-task demos."""
        return data.src_target

    def unfinished_alignment(self, run, settings, alignment: dict, announce: bool = False):
        """If ``run`` holds an unfinished run (interrupted, killed, or failed after alignment), its
        finished alignment to continue from (``aligned.pt``, loaded), or None with its interrupted
        alignment (``align_state.pt``) left for ``align`` to continue; either refused, naming the
        fields, if made with other options than ``settings`` and ``alignment``
        (:func:`~xrobot.methods.latent.checkpoint_latent.resumable_alignment`). None for a new or
        finished run."""
        import sys

        from xrobot.methods.latent.checkpoint_latent import resumable_alignment
        from xrobot.methods.latent.state import ALIGN_STATE_FILE

        if run.read_status().get("state") in (None, "complete"):
            return None
        aligned = resumable_alignment(run.path, settings, alignment)
        what = ("its finished alignment (aligned.pt)" if aligned is not None else
                "its interrupted alignment (align_state.pt)" if (run.path / ALIGN_STATE_FILE).exists() else None)
        if announce and what:
            print(f"continuing the unfinished run {run.path} from {what}", file=sys.stderr)
        return aligned

    def load(self, payload: dict, path: Any, device: str):
        from xrobot.methods.latent import AlignConfig, LatentPolicyModel
        from xrobot.core.checkpoint import LoadedPolicy
        from xrobot.methods.latent.checkpoint_latent import FORMAT_VERSION
        from xrobot.core.checkpoint import restore

        return restore(payload, self.checkpoint_kind, FORMAT_VERSION, AlignConfig, LatentPolicyModel,
                       LoadedPolicy, path, device)


def throughput(model, align_history: dict, device) -> dict:
    """Alignment samples/s beside the machine's float32 matmul rate, measured in the same run."""
    from xrobot.methods.latent import matmul_gflops, training_flops_per_sample

    sps = float(np.mean(align_history["samples_per_s"])) if align_history.get("samples_per_s") else 0.0
    flops = training_flops_per_sample(model)
    gflops = matmul_gflops(device)
    return {"device": str(device), "align_samples_per_s": sps, "matmul_gflops": gflops,
            "training_gflops": sps * flops / 1e9, "flops_per_sample": flops}


register_method(LatentMethod())
