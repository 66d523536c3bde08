"""``--method cca``: CCA registered as a method (what it does: :mod:`xrobot.methods.cca`)."""

from __future__ import annotations

import numpy as np

from xrobot.methods.registry import register_method
from xrobot.methods.cca.configuration_cca import CCAConfig
from xrobot.methods.cca.modeling_cca import CCA_KIND, CCAModel, LoadedCCA, n_components
from xrobot.methods.rl.method_rl import RLBaselineMethod, encoder_fn, episodes

__all__ = ["CCAMethod", "CCAConfig", "CCAModel", "LoadedCCA", "CCA_KIND"]


class CCAMethod(RLBaselineMethod):
    names = ("cca",)
    shared_options = frozenset()  # and --env-steps, a maze option that names the RL baselines
    checkpoint_kind = CCA_KIND
    config_cls, model_cls, loaded_cls = CCAConfig, CCAModel, LoadedCCA

    def align(self, training, model) -> dict:
        from xrobot.methods.cca.training_cca import fit_cca, paired_sequences

        d, cfg = training.data, training.settings
        rng = np.random.default_rng([cfg.seed, 1])
        x, y = paired_sequences([(s, k) for s, _, k in episodes(d.src_proxy)],
                                [(s, k) for s, _, k in episodes(d.tgt_proxy)], rng)
        maps, record = fit_cca(x, y, n_components(model.state_dims, cfg.components), cfg.max_rows, cfg.max_iter,
                               rng)
        model.set_maps(maps)
        return record

    def reward(self, training, model):
        from xrobot.methods.rl.training_rl import tracking_reward

        f = encoder_fn(model, 0)
        return tracking_reward([f(s) for s, _, _ in episodes(training.data.src_target)], encoder_fn(model, 1))


register_method(CCAMethod())
