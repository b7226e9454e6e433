"""Roll-outs under a disturbance and paired estimates of the robustness regret rho."""

from lrpg.evaluation.regret import RegretEstimate, paired_t_interval, robustness_regret_estimate
from lrpg.evaluation.results import EvaluationResult
from lrpg.evaluation.rollout import evaluate, evaluate_protocol

__all__ = [
    "evaluate",
    "evaluate_protocol",
    "EvaluationResult",
    "robustness_regret_estimate",
    "RegretEstimate",
    "paired_t_interval",
]
