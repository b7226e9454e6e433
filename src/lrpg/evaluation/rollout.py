"""Evaluate an SB3 model under observation disturbances: one condition, or a whole protocol.

``evaluate(model, env, perturbation)`` is SB3's ``evaluate_policy`` with what the paper's
protocol needs (disturbed inputs in the space the policy sees, common random numbers, seeded
noise per wave: :mod:`lrpg.evaluation.engine`). ``evaluate_protocol(model, env, protocol)`` runs
all conditions of a protocol (Table 4: clean, T1, T2, T_adv^{0.5, 1, 2}) side by side, so their
tails overlap and attacks that differ only in their radius share one batched call. Both are the
same roll-out loop (:func:`lrpg.evaluation.engine.run_conditions`): ``evaluate`` is a protocol of
one condition, so a condition evaluated alone with ``n_envs`` slots gives exactly the returns of
the same condition in a protocol with ``envs_per_condition = n_envs`` (merged attacks aside).

Episodes run in waves of ``n_envs`` (per condition); ``n_envs=1`` is the one-episode-at-a-time
loop.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from lrpg.disturbances.base import Perturbation, check_nonnegative_int, check_positive_int
from lrpg.evaluation.engine import Conditions, run_conditions
from lrpg.evaluation.results import EvaluationResult, condition_label
from lrpg.evaluation.slots import EnvLike, as_vec_env

__all__ = ["EnvLike", "EvaluationResult", "condition_label", "evaluate", "evaluate_protocol"]


def evaluate(
    model: Any,
    env: EnvLike,
    perturbation: Perturbation | None = None,
    n_episodes: int = 50,
    seed: int = 0,
    *,
    deterministic: bool = True,
    n_envs: int | None = None,
    perturbation_seed: int | None = None,
    progress_bar: bool = False,
) -> EvaluationResult:
    """Run ``n_episodes`` episodes of ``model`` with its input disturbed by ``perturbation``.

    :param model: an SB3 model (PPO, A2C, SAC and subclasses) or any object with SB3's
        ``predict(obs, state, episode_start, deterministic)``; attacks also need ``.policy``.
    :param env: a VecEnv (its VecNormalize, if any, is used frozen), a ``gym.Env``, or a
        factory returning either; factories are called ``n_envs`` times and the envs closed.
    :param perturbation: the disturbance (``None``: clean evaluation).
    :param n_episodes: number of episodes.
    :param seed: episode ``i`` is reset with seed ``seed + i``.
    :param deterministic: use the policy's mode (SB3's default for evaluation). With
        ``False`` the action sampling is seeded per wave too, without touching torch's global
        random state.
    :param n_envs: number of parallel envs when ``env`` is a factory (default
        ``min(n_episodes, 16)``).
    :param perturbation_seed: seed of the disturbance's stream (default ``seed``).
    :param progress_bar: show a tqdm bar over episodes.
    :raises ValueError: on bad arguments, an environment whose observations do not have the
        model's shape, and observations containing NaN or an infinity.
    """
    n_episodes = check_positive_int("n_episodes", n_episodes)
    seed = check_nonnegative_int("seed", seed)
    if perturbation is not None and not isinstance(perturbation, Perturbation):
        raise ValueError(
            f"perturbation must be a lrpg Perturbation or None, got {type(perturbation).__name__}"
        )
    label = condition_label(perturbation)
    venv, created = as_vec_env(env, n_envs, n_episodes)
    try:
        conditions = Conditions(model, {label: perturbation}, venv.num_envs)
        results = run_conditions(
            model,
            venv,
            conditions,
            n_episodes,
            seed,
            deterministic,
            perturbation_seed=perturbation_seed,
            progress_bar=progress_bar,
        )
    finally:
        if created:
            venv.close()
    return results[label]


def evaluate_protocol(
    model: Any,
    env: VecEnv | Callable[[int], VecEnv],
    protocol: Mapping[str, Perturbation | None],
    n_episodes: int = 50,
    seed: int = 0,
    *,
    deterministic: bool = True,
    envs_per_condition: int | None = None,
    perturbation_seed: int | None = None,
    progress_bar: bool = False,
) -> dict[str, EvaluationResult]:
    """Evaluate ``model`` under every condition of ``protocol`` in one vectorised roll-out.

    :param model: an SB3 model (or an object with SB3's ``predict``).
    :param env: a VecEnv whose ``num_envs`` is a multiple of ``len(protocol)`` (slot group ``c``
        runs condition ``c``; several conditions need a DummyVecEnv, whose slots can be seeded
        one by one), or a function ``n_envs -> VecEnv`` (e.g.
        ``lambda n: make_vec_env(env_id, n_envs=n)``), called with
        ``len(protocol) * envs_per_condition`` and closed afterwards.
    :param protocol: condition name -> perturbation (None: clean), e.g.
        :func:`lrpg.disturbances.evaluation_protocol`.
    :param envs_per_condition: group size when ``env`` is a function (default ``n_episodes``).
    :returns: condition name -> :class:`EvaluationResult`, in the protocol's order.

    Other arguments as :func:`evaluate`.
    """
    n_episodes = check_positive_int("n_episodes", n_episodes)
    if not protocol:
        raise ValueError("protocol must name at least one condition, got an empty mapping")
    seed = check_nonnegative_int("seed", seed)
    n_conditions = len(protocol)
    created = not isinstance(env, VecEnv)
    if created:
        size = check_positive_int("envs_per_condition", envs_per_condition or n_episodes)
        venv = env(n_conditions * size)
    else:
        venv = env
        if venv.num_envs % n_conditions:
            raise ValueError(
                f"the VecEnv has {venv.num_envs} envs, not a multiple of the {n_conditions} conditions"
            )
        size = venv.num_envs // n_conditions
    try:
        conditions = Conditions(model, protocol, size)
        return run_conditions(
            model,
            venv,
            conditions,
            n_episodes,
            seed,
            deterministic,
            perturbation_seed=perturbation_seed,
            progress_bar=progress_bar,
        )
    finally:
        if created:
            venv.close()
