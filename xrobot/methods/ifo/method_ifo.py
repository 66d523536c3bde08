"""``--method ifo``: IfO registered as a method (what it does: :mod:`xrobot.methods.ifo`)."""

from __future__ import annotations

import numpy as np

from xrobot.methods.registry import register_method
from xrobot.methods.ifo.configuration_ifo import IfOConfig
from xrobot.methods.ifo.modeling_ifo import IFO_KIND, IfOModel, LoadedIfO
from xrobot.methods.rl.method_rl import RLBaselineMethod, learned_map_budget, encoder_fn, episodes

__all__ = ["IfOMethod", "IfOConfig", "IfOModel", "LoadedIfO", "IFO_KIND"]


class IfOMethod(RLBaselineMethod):
    names = ("ifo",)
    shared_options = frozenset({"align_epochs", "max_steps_per_epoch", "min_steps_per_epoch", "lr",
                         "batch_size", "width"})
    checkpoint_kind = IFO_KIND
    config_cls, model_cls, loaded_cls = IfOConfig, IfOModel, LoadedIfO

    def config_options(self, cfg, domain) -> dict:
        """The run's budget options apply to the translation model (RL keeps App. C.4's DDPG)."""
        return learned_map_budget(cfg, ("lr", "batch_size"))

    def align(self, training, model) -> dict:
        from xrobot.methods.ifo.training_ifo import matched_states, train_translation

        d, cfg = training.data, training.settings
        rng = np.random.default_rng([cfg.seed, 1])
        compare = None if d.src_proxy.state_dim == d.tgt_proxy.state_dim else (lambda s, _: s[:, :2])
        x, y, record = matched_states([(s, k) for s, _, k in episodes(d.src_proxy)],
                                      [(s, k) for s, _, k in episodes(d.tgt_proxy)], rng, cfg.pairs_per_task,
                                      compare)
        record["matched_states"] = int(len(x))
        record["history"] = train_translation(model, x, y, cfg, progress=training.progress("ifo translation"))
        return record

    def reward(self, training, model):
        from xrobot.methods.rl.training_rl import tracking_reward

        f = encoder_fn(model, 0)
        return tracking_reward([f(s) for s, _, _ in episodes(training.data.src_target)], encoder_fn(model, 1))


register_method(IfOMethod())
