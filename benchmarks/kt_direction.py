"""Which K_T gradient makes a *network* policy robust: eq. 7 (``gradient="clean"``) or the
authors' code (``gradient="disturbed"``)?

Trains vanilla PPO and LR-PPO with each direction on ``LavaCorridor`` (the learning test's
settings: 30k steps, 8 envs, one torch thread) for a few seeds, and prints the clean return, the
return under the training kernel U[-0.5, 0.5] (200 episodes, common random numbers) and K_T on a
fixed batch of noisy observations. The results are quoted in ``docs/algorithms.md``.

    .venv/bin/python benchmarks/kt_direction.py            # seeds 0 and 1, ~3 minutes
"""

from __future__ import annotations

import argparse

import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from lrpg.algorithms.ppo import LRPPO
from lrpg.disturbances import UniformNoise
from lrpg.evaluation import evaluate
from lrpg.objectives import KT
from lrpg.toy_envs import LavaCorridor

SETTINGS = dict(n_steps=32, batch_size=64, n_epochs=4, learning_rate=3e-3, ent_coef=0.01)
BOUND = 0.5


def k_t_on_fixed_batch(model: PPO) -> float:
    """K_T of eq. 6 on every corridor cell, each disturbed 50 times with a fixed generator."""
    env = LavaCorridor()
    cells = th.eye(env.observation_space.shape[0]).repeat(50, 1)
    generator = th.Generator().manual_seed(0)
    with th.no_grad():
        return KT(UniformNoise(BOUND)).loss(model.policy, cells, generator=generator).value


def corridor_model(method: str, seed: int) -> PPO:
    """The untrained model of ``method``: ``"vanilla"`` (PPO) or LR-PPO with that K_T
    ``gradient`` (``"clean"`` or ``"disturbed"``), on 8 corridor environments."""
    env = make_vec_env(LavaCorridor, n_envs=8, seed=seed)
    if method == "vanilla":
        return PPO("MlpPolicy", env, seed=seed, device="cpu", **SETTINGS)
    return LRPPO(
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        robustness=KT(UniformNoise(BOUND), gradient=method),
        **SETTINGS,
    )


def run(method: str, seed: int, steps: int) -> dict[str, float]:
    model = corridor_model(method, seed)
    model.learn(steps)
    clean = evaluate(model, LavaCorridor(), n_episodes=1, seed=0).mean
    noisy = evaluate(model, LavaCorridor, UniformNoise(BOUND), n_episodes=200, seed=0).mean
    return {"clean": clean, "noisy": noisy, "k_t": k_t_on_fixed_batch(model)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--steps", type=int, default=30_000)
    args = parser.parse_args()
    th.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"LavaCorridor, PPO, {args.steps} steps, U[-{BOUND}, {BOUND}]; seeds {seeds}")
    print("| method | clean return | return under noise | K_T (fixed noisy batch) |")
    print("|---|---|---|---|")
    for method in ("vanilla", "clean", "disturbed"):
        results = [run(method, seed, args.steps) for seed in seeds]
        cells = [
            " / ".join(f"{r[key]:.2f}" if key != "k_t" else f"{r[key]:.3f}" for r in results)
            for key in ("clean", "noisy", "k_t")
        ]
        label = "PPO" if method == "vanilla" else f'LR-PPO, gradient="{method}"'
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
