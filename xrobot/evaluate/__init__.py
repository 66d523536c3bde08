"""Rollouts of trained policies on a robot, success rates and off-screen video."""

from xrobot.evaluate.rollout import EpisodeResult, EvalConfig, EvalResult, eval_seed, evaluate_policy

__all__ = ["EpisodeResult", "EvalConfig", "EvalResult", "eval_seed", "evaluate_policy"]
