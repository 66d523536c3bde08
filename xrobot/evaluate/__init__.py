"""Rollouts of trained policies on a robot, success rates, how far failed episodes got, and
off-screen video."""

from xrobot.evaluate.rollout import (OUTCOMES, REACH_RADIUS, EpisodeResult, EvalConfig, EvalResult, eval_seed,
                                     evaluate_policy)

__all__ = ["EpisodeResult", "EvalConfig", "EvalResult", "eval_seed", "evaluate_policy", "OUTCOMES", "REACH_RADIUS"]
