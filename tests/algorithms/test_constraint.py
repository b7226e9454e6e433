"""The lexicographic constraint binds (issue "The bound must bind"): on a task where robustness
costs return, a strong robust term is held back by lambda so that the return stays within the
tolerance of the reference, a larger tolerance buys more robustness, and with lambda frozen the
same run breaks the bound.

The probe is :class:`lrpg.toy_envs.SignMatch` (J* = 10, a constant policy gets 5) with uniform
noise of bound 3, which swamps the sign: the most robust policy ignores the observation. The
robust pressure is strong (beta1 = 0.05, beta2 = 1: the robust term weighs 20 times the actor loss
while lambda is 0). Each run is seeded; the numbers in the comments were measured with these seeds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from lrpg import KT, LRA2C, LRPPO, UniformNoise
from lrpg.lexicographic import LexicographicConfig
from lrpg.toy_envs import SignMatch

STEPS = 30_000
LATE = 0.7  # the returns of episodes that end after 70% of the steps: the constrained phase
SIGNS = th.tensor([[1.0], [-1.0]])


class EpisodeReturns(BaseCallback):
    """Every finished episode's return with the step at which it ended."""

    def __init__(self) -> None:
        super().__init__()
        self.ends: list[tuple[int, float]] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self.ends.append((self.num_timesteps, float(info["episode"]["r"])))
        return True

    def late_mean(self) -> float:
        return float(np.mean([r for t, r in self.ends if t > LATE * STEPS]))


def train(algo: str, tolerance: float, eta: float, seed: int = 0) -> tuple[Any, EpisodeReturns]:
    th.set_num_threads(1)
    env = make_vec_env(SignMatch, n_envs=8, seed=seed)
    common: dict[str, Any] = dict(
        learning_rate=3e-3,
        seed=seed,
        device="cpu",
        stats_window_size=20,
        robustness=KT(UniformNoise(3.0)),
        lexicographic=dict(beta1=0.05, beta2=1.0, tolerance=tolerance, eta=eta),
    )
    if algo == "ppo":
        model = LRPPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=4, **common)
    else:
        model = LRA2C("MlpPolicy", env, n_steps=8, **common)
    returns = EpisodeReturns()
    model.learn(STEPS, callback=returns)
    return model, returns


def k_t(model: Any, n: int = 4000) -> float:
    """K_T under the design kernel, with a fixed noise draw."""
    generator = th.Generator().manual_seed(0)
    obs = SIGNS.repeat(n, 1)
    noisy = obs + 6.0 * th.rand(obs.shape, generator=generator) - 3.0
    with th.no_grad():
        pi_x = model.policy.get_distribution(obs).distribution.probs
        pi_y = model.policy.get_distribution(noisy).distribution.probs
    return float((0.5 * (pi_x - pi_y).pow(2).sum(dim=1)).mean())


@pytest.mark.parametrize("algo", ["ppo", "a2c"])
def test_the_bound_holds_at_two_tolerances_and_breaks_with_lambda_frozen(algo: str) -> None:
    """Pass bars: with lambda active, the mean return of the late episodes is within 0.3 (3% of
    J*, the sampling noise of K1's 20-episode estimate) of ``(1 - tolerance) * k1_hat`` at both
    tolerances; with ``eta = 0`` it is at least 2 below; the larger tolerance is spent (late
    mean at least 1.5 lower) on robustness (K_T at most 0.9 of K_T at 5%). Measured (PPO / A2C):
    late means 9.51 / 9.52 at 5% (bound 9.5) and 6.97 / 7.04 at 30% (bound 7), 5.64 / 5.47
    frozen; K_T of the final policy 0.31 / 0.16 at 5% against 0.04 / 0.12 at 30%."""
    strict, strict_returns = train(algo, tolerance=0.05, eta=1.0)
    loose, loose_returns = train(algo, tolerance=0.3, eta=1.0)
    frozen, frozen_returns = train(algo, tolerance=0.05, eta=0.0)
    for model in (strict, loose, frozen):
        assert model.lexicographic_state.k1_hat == pytest.approx(10.0, abs=0.3)  # J* = 10
    bound = {tol: (1 - tol) * 10.0 for tol in (0.05, 0.3)}
    # the numbers quoted in the docstring and docs/algorithms.md (shown with `pytest -s`)
    print(
        f"{algo}: late means {strict_returns.late_mean():.2f} / {loose_returns.late_mean():.2f} "
        f"/ {frozen_returns.late_mean():.2f} (5% / 30% / frozen); "
        f"K_T {k_t(strict):.3f} / {k_t(loose):.3f}"
    )
    assert strict_returns.late_mean() >= bound[0.05] - 0.3
    assert loose_returns.late_mean() >= bound[0.3] - 0.3
    assert frozen_returns.late_mean() <= bound[0.05] - 2.0
    assert frozen.lexicographic_state.lam == 0.0
    assert strict.lexicographic_state.lam > 0.0 or strict_returns.late_mean() >= bound[0.05]
    assert loose_returns.late_mean() <= strict_returns.late_mean() - 1.5
    assert k_t(loose) < 0.9 * k_t(strict)


def test_lambda_moves_once_per_applied_optimiser_step_with_target_kl() -> None:
    """``target_kl`` stops minibatches before their optimiser step: the surrogate K1 of those
    steps never reaches lambda or the reference (before the fix: 9 lambda steps for 5 applied)."""
    model = LRPPO(
        "MlpPolicy",
        make_vec_env(SignMatch, n_envs=2, seed=0),
        n_steps=32,
        batch_size=16,
        n_epochs=4,
        target_kl=1e-6,
        seed=0,
        device="cpu",
        robustness=KT(UniformNoise(3.0)),
        lexicographic=LexicographicConfig.authors_code(warmup_fraction=0.0, window=1000),
    )
    applied = []
    step = model.policy.optimizer.step

    def counting_step(*args: Any, **kwargs: Any) -> Any:
        applied.append(model.num_timesteps)
        return step(*args, **kwargs)

    model.policy.optimizer.step = counting_step  # type: ignore[method-assign]
    model.learn(64 * 5)
    planned = 5 * 4 * (64 // 16)
    assert 5 <= len(applied) < planned  # early stopping happened, one step per update at least
    state = model.lexicographic_state
    assert len(state.history) == len(applied)  # one K1 per applied step
    assert state.n_updates == len(applied) - 1  # the first only sets the reference


@pytest.mark.slow
def test_lr_sac_holds_the_bound_on_the_continuous_probe() -> None:
    """LR-SAC on ``SignMatch(continuous=True)`` (reward ``(1 + a * sign) / 2``, J* = 10), 4000
    steps, lambda stepped once per finished episode. Pass bars as above: late mean within 0.3 of
    the bound with lambda active at 5% and 30%, at least 2 below it with ``eta = 0``. Measured
    (seed 0): 9.24 (bound 8.97), 6.55 (bound 6.40), 6.33 frozen (bound 8.69)."""
    from lrpg import LRSAC

    steps = 4000
    late: dict[tuple[float, float], tuple[float, float]] = {}
    for tolerance, eta in ((0.05, 1.0), (0.3, 1.0), (0.05, 0.0)):
        th.set_num_threads(1)
        env = make_vec_env(SignMatch, n_envs=1, seed=0, env_kwargs={"continuous": True})
        model = LRSAC(
            "MlpPolicy",
            env,
            learning_rate=3e-3,
            learning_starts=100,
            batch_size=64,
            buffer_size=10_000,
            seed=0,
            device="cpu",
            stats_window_size=10,
            policy_kwargs={"net_arch": [32, 32]},
            robustness=KT(UniformNoise(3.0)),
            lexicographic=dict(beta1=0.05, beta2=1.0, tolerance=tolerance, eta=eta),
        )
        returns = EpisodeReturns()
        model.learn(steps, callback=returns)
        ends = [r for t, r in returns.ends if t > LATE * steps]
        bound = (1 - tolerance) * model.lexicographic_state.k1_hat
        late[(tolerance, eta)] = (float(np.mean(ends)), bound)
    print(f"LR-SAC (late mean, bound): {late}")  # the docstring's numbers, with `pytest -s`
    for key in ((0.05, 1.0), (0.3, 1.0)):
        mean, bound = late[key]
        assert mean >= bound - 0.3, (key, mean, bound)
    mean, bound = late[(0.05, 0.0)]
    assert mean <= bound - 2.0, (mean, bound)
