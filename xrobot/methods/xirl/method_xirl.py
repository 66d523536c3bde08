"""``--method xirl``: XIRL registered as a method (what it does: :mod:`xrobot.methods.xirl`)."""

from __future__ import annotations

from xrobot.errors import XRobotError
from xrobot.methods.registry import register_method
from xrobot.methods.rl.method_rl import RLBaselineMethod, learned_map_budget, encoder_fn, episodes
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
        return learned_map_budget(cfg, ("lr",))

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
