"""One run lifecycle for every experiment family: a domain supplies its data, evaluator and
report rows, a method (:mod:`xrobot.methods`) its training phases, and :func:`run_pipeline` does
the rest (run directory, status, resume, ``--align-from``, metrics, report)."""

from xrobot.pipeline.options import TRAINING_OPTIONS, EvaluationOptions, RunOptions, TrainingOptions
from xrobot.pipeline.run import (Domain, DomainArrays, Training, check_evaluation_options, check_run_options,
                                 run_name, run_pipeline, run_state)

__all__ = ["TrainingOptions", "RunOptions", "EvaluationOptions", "TRAINING_OPTIONS", "Domain", "DomainArrays", "Training",
           "run_pipeline", "run_name", "run_state", "check_run_options", "check_evaluation_options"]
