"""Roll-outs under a disturbance and paired estimates of the robustness regret rho."""

from lrpg.evaluation.concurrent import evaluate_protocol
from lrpg.evaluation.regret import RegretEstimate, paired_t_interval, robustness_regret_estimate
from lrpg.evaluation.rollout import EvaluationResult, evaluate

__all__ = [
    "evaluate",
    "evaluate_protocol",
    "EvaluationResult",
    "robustness_regret_estimate",
    "RegretEstimate",
    "paired_t_interval",
]
