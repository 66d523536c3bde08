"""The shared-feature baseline (``--method shared-features``): BC on the grip site's world position
and the gripper's opening, trained on the source robot's target-task demos and run unchanged on
the target robot, with no alignment (:mod:`xrobot.methods.shared_features.modeling_shared_features`). A table's
calibration row: what a policy gets without the alignment."""

from __future__ import annotations

import time
from typing import Any

from xrobot.errors import XRobotError
from xrobot.methods.registry import register_method
from xrobot.methods.base import Method, Trained, budget_overrides

__all__ = ["SharedFeaturesMethod"]


class SharedFeaturesMethod(Method):
    """BC on features both robots measure alike; the robot domain under OSC control only."""

    names = ("shared-features",)
    shared_options = frozenset({"preset", "align_epochs", "adapt_epochs", "max_steps_per_epoch", "min_steps_per_epoch",
                         "lr", "batch_size", "width"})

    @property
    def checkpoint_kind(self) -> str:
        from xrobot.methods.shared_features.modeling_shared_features import SHARED_FEATURES_KIND

        return SHARED_FEATURES_KIND

    def check_run(self, cfg: Any) -> None:
        """Refuse a run this method cannot serve (a one-line error naming the flag)."""
        if getattr(cfg, "controller", None) is None:
            raise XRobotError(f"--method {cfg.method} reads the robots' grip site and gripper: it runs on "
                              f"the robot (xrobot transfer), not on this domain")
        if cfg.controller != "osc":
            raise XRobotError(f"--method {cfg.method} runs one command on both robots: --controller osc, "
                              f"got --controller {cfg.controller}")

    def training_config(self, cfg: Any, domain: Any, **overrides: Any):
        """The preset's common policy (layers, width, activation, learning rate, batch), trained for
        as many epochs as the method's two phases together (alignment + adaptation), so the
        baseline gets at least the method's BC budget on the target task."""
        from xrobot.methods.latent import AlignConfig
        from xrobot.methods.shared_features.modeling_shared_features import SharedFeatureConfig

        self.check_run(cfg)
        preset = AlignConfig.preset(cfg.preset or domain.default_preset, **budget_overrides(cfg)).validate()
        options = dict(hidden=preset.hidden, layers=preset.policy_layers, activation=preset.activation, lr=preset.lr,
                       batch_size=preset.batch_size, epochs=preset.align_epochs + preset.adapt_epochs,
                       max_steps_per_epoch=cfg.max_steps_per_epoch, min_steps_per_epoch=cfg.min_steps_per_epoch,
                       seed=cfg.seed, device=cfg.device)
        options.update(overrides)
        return SharedFeatureConfig(**options).validate()

    def train(self, training) -> Trained:
        from xrobot.methods.shared_features.modeling_shared_features import (GRIPPER_KEY, LoadedSharedFeatures,
                                                                             SharedFeatureModel,
                                                                             gripper_opening_map,
                                                                             save_shared_features,
                                                                             standardised_maps,
                                                                             train_shared_features)

        t, raw, data = training, training.raw, training.data
        layouts = [raw.layouts["src"], raw.layouts["tgt"]]
        # each robot's opening from its own proxy-task demos (the target robot has no others); the
        # gripper command is the last action component (robosuite: -1 open, +1 close)
        openings = [gripper_opening_map(arr.states[:, lay.slices()[GRIPPER_KEY]], arr.actions[:, -1],
                                        arr.episode_starts)
                    for arr, lay in ((raw.src_proxy, layouts[0]), (raw.tgt_proxy, layouts[1]))]
        model = SharedFeatureModel([data.src_proxy.state_dim, data.tgt_proxy.state_dim],
                                   [data.src_proxy.action_dim, data.tgt_proxy.action_dim], t.domain.num_tasks,
                                   t.settings)
        model.set_feature_maps(standardised_maps(layouts, t.normalizers, openings, data.src_target.states))
        start = time.time()
        hist = train_shared_features(model, data.src_target, t.settings, progress=t.progress("shared-feature BC"))
        t.finish("bc", {"seconds": time.time() - start, "history": hist,
                        "gripper_opening": [{"weights": w.tolist(), "offset": c} for w, c in openings]})
        return Trained(model, save_shared_features, LoadedSharedFeatures)

    def load(self, payload: dict, path: Any, device: str):
        from xrobot.methods.shared_features.modeling_shared_features import load_shared_features_payload

        return load_shared_features_payload(payload, path, device)


register_method(SharedFeaturesMethod())
