"""Rollouts of trained policies on a robot, success rates, how far failed episodes got, and
off-screen video; and the offline diagnosis of a run's latent space (``xrobot diagnose``)."""

from xrobot.evaluate.diagnose import (NEAR_CUBE, action_error, diagnose_run, fit_latent_probe, gripper_belief,
                                      summary_row)
from xrobot.evaluate.rollout import (OUTCOMES, REACH_RADIUS, EpisodeResult, EvalConfig, EvalResult, eval_seed,
                                     evaluate_policy)

__all__ = ["EpisodeResult", "EvalConfig", "EvalResult", "eval_seed", "evaluate_policy", "OUTCOMES", "REACH_RADIUS",
           "NEAR_CUBE", "action_error", "diagnose_run", "fit_latent_probe", "gripper_belief", "summary_row"]
