"""Learning curves of the JAX trainer against SB3, for one method on one MiniGrid environment.

Both trainers train ``--seeds`` agents with the run config ``lrpg train`` resolves for
``--method`` (default ``ppo``; any on-policy method: ``a2c``, ``lr_ppo_ku``, ``lr_a2c_kd``,
``sa_ppo_k1``, ...) on ``--env`` (default ``MiniGrid-LavaGapS6-v0``) with preset ``paper``
(every hyperparameter of the paper's row, the method's robustness settings) and the ``--set``
overrides, but for ``--steps`` environment steps each:

* **SB3**: ``build_model`` + ``model.learn`` (the ``sb3`` trainer's model and environments),
  one process per agent, ``--workers`` at a time; the curve is ``rollout/ep_rew_mean`` after each
  rollout (SB3's logger);
* **JAX**: :func:`lrpg.jax.onpolicy.train` on ``TrainConfig.from_sb3`` of the same model, all
  seeds in one vmapped program; the curve is the same statistic (``Metrics.ep_rew_mean``).

Per agent two numbers: the **final return** (the mean of ``ep_rew_mean`` over the last 10% of
the rollouts) and the **area under the curve** (the mean of ``ep_rew_mean`` over all rollouts,
0 before the first episode ended). Each is compared between the trainers with a two-sided
Mann-Whitney U test and a two-sided permutation test of the difference of means (all
relabellings for small samples). **Pass bar**: no test rejects at the 5% level, i.e. the two
trainers' learning curves are statistically indistinguishable at this sample size; the script
exits 1 otherwise. Run by hand (a few minutes on 2 cores)::

    .venv/bin/python benchmarks/compare_jax_sb3_curves.py --seeds 5 --steps 49152
    .venv/bin/python benchmarks/compare_jax_sb3_curves.py --method sa_ppo_k1 --seeds 5 --steps 49152
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np


@dataclass(frozen=True)
class Setup:
    """What both trainers train: the method, the environment, the budget and the overrides."""

    method: str = "ppo"
    env_id: str = "MiniGrid-LavaGapS6-v0"
    steps: int = 49152
    overrides: tuple[str, ...] = field(default_factory=tuple)

    def config(self, seed: int):
        from lrpg.experiments.config import resolve_run_config

        overrides = [f"n_timesteps={self.steps}", *self.overrides]
        return resolve_run_config(self.method, self.env_id, seed, "paper", overrides)


def sb3_curve(seed: int, setup: Setup) -> list[float]:
    """One SB3 agent's ``rollout/ep_rew_mean`` after each rollout (NaN before an episode)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from lrpg.experiments.train import build_model, make_train_env

    torch.set_num_threads(1)
    config = setup.config(seed)
    env = make_train_env(config, None)
    model = build_model(config, env)
    curve: list[float] = []

    class Curve(BaseCallback):
        def _on_rollout_end(self) -> None:
            buffer = self.model.ep_info_buffer
            curve.append(float(np.mean([e["r"] for e in buffer])) if buffer else float("nan"))

        def _on_step(self) -> bool:
            return True

    model.learn(total_timesteps=setup.steps, callback=Curve())
    env.close()
    return curve


def jax_curves(seeds: list[int], setup: Setup) -> np.ndarray:
    """The JAX agents' ``ep_rew_mean`` after each rollout, ``(n_rollouts, n_seeds)``."""
    from lrpg.experiments.train import build_model, make_train_env
    from lrpg.jax.onpolicy import TrainConfig, train

    config = setup.config(seeds[0])
    env = make_train_env(config, None)
    model = build_model(config, env)
    env.close()
    _, metrics = train(TrainConfig.from_sb3(model, setup.env_id, setup.steps), seeds)
    return np.asarray(metrics.ep_rew_mean)


def scores(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per agent (columns): final return (last 10% of rollouts) and area under the curve."""
    filled = np.nan_to_num(curves, nan=0.0)
    tail = max(1, curves.shape[0] // 10)
    return filled[-tail:].mean(axis=0), filled.mean(axis=0)


def permutation_p(a: np.ndarray, b: np.ndarray, draws: int = 20000, seed: int = 0) -> float:
    """Two-sided permutation p-value of ``mean(a) - mean(b)`` (exact for small samples)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    pooled = np.concatenate([a, b])
    observed = abs(a.mean() - b.mean()) * (1 - 1e-9)
    n = len(a)
    if len(pooled) <= 16:
        splits = [list(c) for c in itertools.combinations(range(len(pooled)), n)]
    else:
        rng = np.random.default_rng(seed)
        splits = [rng.permutation(len(pooled))[:n] for _ in range(draws)]
    hits = 0
    for index in splits:
        mask = np.zeros(len(pooled), bool)
        mask[list(index)] = True
        hits += abs(pooled[mask].mean() - pooled[~mask].mean()) >= observed
    return hits / len(splits)


def main() -> int:
    from scipy.stats import mannwhitneyu

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--method", default="ppo")
    parser.add_argument("--env", default="MiniGrid-LavaGapS6-v0")
    parser.add_argument("--set", action="append", default=[], metavar="[ALGO:]KEY=VALUE")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=49152)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--alpha", type=float, default=0.05)
    parser.add_argument("--json", default=None, help="write the curves and tests here")
    args = parser.parse_args()
    seeds = list(range(args.seeds))
    setup = Setup(args.method, args.env, args.steps, tuple(args.set))
    setup.config(seeds[0])  # a bad method, environment or override fails here, before training
    print(f"{setup}; load average at start: {os.getloadavg()}")
    start = time.perf_counter()
    jax_result = jax_curves(seeds, setup)
    jax_seconds = time.perf_counter() - start
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        sb3_result = np.asarray(list(pool.map(sb3_curve, seeds, [setup] * len(seeds)))).T
    sb3_seconds = time.perf_counter() - start
    print(f"load average at end: {os.getloadavg()}")
    print(
        f"JAX {jax_seconds:.0f} s (all seeds, one program), SB3 {sb3_seconds:.0f} s "
        f"({args.workers} processes)"
    )
    passed = True
    report: dict = {
        "method": setup.method,
        "env_id": setup.env_id,
        "steps": setup.steps,
        "overrides": list(setup.overrides),
        "seeds": seeds,
        "seconds": {"jax": jax_seconds, "sb3": sb3_seconds},
        "tests": {},
    }
    for name, jax_score, sb3_score in zip(
        ("final return", "area under the curve"),
        scores(jax_result),
        scores(sb3_result),
        strict=True,
    ):
        u = mannwhitneyu(jax_score, sb3_score, alternative="two-sided")
        p_perm = permutation_p(jax_score, sb3_score)
        ok = u.pvalue >= args.alpha and p_perm >= args.alpha
        passed &= ok
        print(
            f"{name:22s} JAX {np.median(jax_score):.3f} [{jax_score.min():.3f}, "
            f"{jax_score.max():.3f}]  SB3 {np.median(sb3_score):.3f} [{sb3_score.min():.3f}, "
            f"{sb3_score.max():.3f}]  Mann-Whitney p={u.pvalue:.3f}  permutation p={p_perm:.3f}"
            f"  {'ok' if ok else 'DIFFERENT'}"
        )
        report["tests"][name] = {
            "jax": jax_score.tolist(),
            "sb3": sb3_score.tolist(),
            "mann_whitney_p": float(u.pvalue),
            "permutation_p": p_perm,
        }
    for label, curves in (("JAX", jax_result), ("SB3", sb3_result)):
        median = np.nanmedian(np.nan_to_num(curves, nan=0.0), axis=1)
        points = np.linspace(0, len(median) - 1, 6).astype(int)
        print(f"median curve {label}: " + ", ".join(f"{median[i]:.2f}" for i in points))
    if args.json:
        report["curves"] = {"jax": jax_result.tolist(), "sb3": sb3_result.tolist()}
        with open(args.json, "w") as handle:
            json.dump(report, handle, indent=1)
    print("PASS" if passed else "FAIL", f"(bar: every p >= {args.alpha})")
    return 0 if passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
