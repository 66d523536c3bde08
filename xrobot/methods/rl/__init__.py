"""What the paper's RL-adapted baselines (CCA, IfO, XIRL) share: their RL options
(:class:`RLOptions`), the reward env and the resumable stable-baselines3 loop
(:mod:`~xrobot.methods.rl.training_rl`), the checkpointed model (:class:`TrackingModel`: the
alignment's maps and the RL actor) and the registered method's shape (:class:`RLBaselineMethod`)."""

from xrobot.methods.rl.configuration_rl import RL_ALGORITHMS, RLOptions
from xrobot.methods.rl.method_rl import STATE_DIR, RLBaselineMethod, config_dict, encoder_fn, episodes
from xrobot.methods.rl.modeling_rl import SOURCE, TARGET, Actor, LoadedTracking, TrackingModel, mlp

__all__ = ["RLOptions", "RL_ALGORITHMS", "RLBaselineMethod", "STATE_DIR", "episodes", "encoder_fn", "config_dict",
           "Actor", "TrackingModel", "LoadedTracking", "mlp", "SOURCE", "TARGET"]
