"""XIRL (Zakka et al. 2022; the paper's App. B.5 / C.4) as a registered method, ``--method xirl``.

    align   an embedding phi of both domains' states trained with TCC (cycle-back classification)
            on pairs of same-task proxy demos, one from each domain
    adapt   SAC in the target domain on the target task (App. C.4: 800k steps, lr 3e-4), reward
            ``-||phi(s) - goal|| / kappa``, the goal the mean embedding of the source's target-task
            demos' last states

Maze2D-O only, as in the paper: XIRL aligns states only, so Maze2D-OA is the same problem for it.
Not zero-shot: the adaptation interacts with the target domain (``--env-steps``).
"""

from __future__ import annotations

from xrobot.errors import XRobotError
from xrobot.methods.registry import register_method
from xrobot.methods.base import budget_overrides
from xrobot.methods.rl.method_rl import RLBaselineMethod, encoder_fn, episodes
from xrobot.methods.xirl.configuration_xirl import XIRLConfig
from xrobot.methods.xirl.modeling_xirl import XIRL_KIND, LoadedXIRL, XIRLModel, tcc_loss

__all__ = ["XIRLMethod", "XIRLConfig", "XIRLModel", "LoadedXIRL", "XIRL_KIND", "tcc_loss"]

SETTINGS = ("O",)


class XIRLMethod(RLBaselineMethod):
    names = ("xirl",)
    shared_options = frozenset({"align_epochs", "max_steps_per_epoch", "min_steps_per_epoch", "lr", "width"})
    checkpoint_kind = XIRL_KIND
    config_cls, model_cls, loaded_cls = XIRLConfig, XIRLModel, LoadedXIRL

    def check_domain(self, cfg, domain) -> None:
        super().check_domain(cfg, domain)
        if cfg.setting not in SETTINGS:
            raise XRobotError(f"--method xirl runs on setting O only (the paper's Table 6: XIRL aligns states only, "
                              f"so OA is O for it), got --setting {cfg.setting}; valid settings: {', '.join(SETTINGS)}")

    def config_options(self, cfg, domain) -> dict:
        """The run's budget options apply to the TCC embedding (RL keeps App. C.4's SAC)."""
        budget = budget_overrides(cfg)
        out = {"lr": budget["lr"]} if "lr" in budget else {}
        if cfg.align_epochs is not None:
            out["epochs"] = cfg.align_epochs
        if cfg.width is not None:
            out["hidden"] = (cfg.width, cfg.width)
        out.update(max_steps_per_epoch=cfg.max_steps_per_epoch, min_steps_per_epoch=cfg.min_steps_per_epoch)
        return out

    def align(self, training, model) -> dict:
        from xrobot.methods.xirl.training_xirl import train_tcc

        d = training.data
        hist = train_tcc(model, [(s, k) for s, _, k in episodes(d.src_proxy)],
                         [(s, k) for s, _, k in episodes(d.tgt_proxy)], training.settings,
                         progress=training.progress("xirl tcc"))
        return {"history": hist}

    def reward(self, training, model):
        from xrobot.methods.xirl.training_xirl import goal_reward

        demos = [s for s, _, _ in episodes(training.data.src_target)]
        return goal_reward(encoder_fn(model, 1), demos, training.settings.kappa_fraction)


register_method(XIRLMethod())
