"""IfO (the paper's App. C.4: Gupta et al. 2017 / Liu et al. 2018's context translation) as a
registered method, ``--method ifo``.

    align   random same-task demo pairs, one per domain, matched by DTW; encoders f, g and decoders
            trained on the matched states (shared feature, translation, reconstruction)
    adapt   DDPG in the target domain on the target task, reward
            ``-mean_tau ||g(s_y^t) - f(s_x,tau^t)||^2`` over the source's target-task demos

DTW compares the two demos' (normalised) states directly where the domains' states have one size
(Maze2D, Maze-D); on Maze-MR (point vs ant) it compares each state's first two normalised
components, its x-y position (our choice: the paper does not say what its DTW compared there).
On Maze2D the target's axes are swapped (and negated on OA), so DTW on the states themselves pairs
them by how their components evolve over time rather than by what they mean: the paper's literal
protocol, whose IfO alignment is its worst (Table 1: MSE 3.6-4.7). Gupta et al.'s refinement
(DTW again in the learnt feature space) is not in the paper's description and not done here.
Not zero-shot: the adaptation interacts with the target domain (``--env-steps``; paper 200k).
"""

from __future__ import annotations

import numpy as np

from xrobot.methods.registry import register_method
from xrobot.methods.base import budget_overrides
from xrobot.methods.ifo.configuration_ifo import IfOConfig
from xrobot.methods.ifo.modeling_ifo import IFO_KIND, IfOModel, LoadedIfO
from xrobot.methods.rl.method_rl import RLBaselineMethod, encoder_fn, episodes

__all__ = ["IfOMethod", "IfOConfig", "IfOModel", "LoadedIfO", "IFO_KIND"]


class IfOMethod(RLBaselineMethod):
    names = ("ifo",)
    shared_options = frozenset({"align_epochs", "max_steps_per_epoch", "min_steps_per_epoch", "lr",
                         "batch_size", "width"})
    checkpoint_kind = IFO_KIND
    config_cls, model_cls, loaded_cls = IfOConfig, IfOModel, LoadedIfO

    def config_options(self, cfg, domain) -> dict:
        """The run's budget options apply to the translation model (RL keeps App. C.4's DDPG)."""
        budget = budget_overrides(cfg)
        out = {k: budget[k] for k in ("lr", "batch_size") if k in budget}
        if cfg.align_epochs is not None:
            out["epochs"] = cfg.align_epochs
        if cfg.width is not None:
            out["hidden"] = (cfg.width, cfg.width)
        out.update(max_steps_per_epoch=cfg.max_steps_per_epoch, min_steps_per_epoch=cfg.min_steps_per_epoch)
        return out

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
