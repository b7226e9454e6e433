"""Benchmark: seconds per JAX update of each method against the number of vmapped seeds.

One update (a rollout and its ``train()``) of the method's ``paper``-preset LavaGap row, with the
robust term (or SA-PPO's attack) on from the start, for each seed count, after one compiled
warm-up call; XLA's default CPU thread pool (what ``lrpg sweep --trainer jax`` uses). The ratios
between methods in one run are the result (docs/jax.md quotes them); run it on an otherwise idle
machine: a second JAX process beside it oversubscribes XLA's pool.

    .venv/bin/python benchmarks/bench_jax_update_cost.py ppo sa_ppo_k1 --seeds 1,4
    .venv/bin/python benchmarks/bench_jax_update_cost.py a2c lr_a2c_ku --seeds 1,4

``--warm-up`` times the update inside the warm-up instead (the robust term still off), and for
SA-PPO both ways the trainer can run it: with the attack computed and multiplied away (what
every update of the warm-up cost before ``OnPolicy.sa_off_through``) and with it skipped (what
``lrpg sweep --trainer jax`` runs now):

    .venv/bin/python benchmarks/bench_jax_update_cost.py ppo sa_ppo_k1 --seeds 10 --warm-up
"""

from __future__ import annotations

import argparse
import dataclasses
import time


def seconds_per_update(
    method: str, n_seeds: int, updates: int = 2, warm_up: bool = False, skip: bool = False
) -> float:
    """Mean wall time of ``updates`` updates of ``n_seeds`` agents (compilation excluded).

    :param warm_up: time updates inside the warm-up (the robust term off) instead of after it.
    :param skip: SA-PPO inside the warm-up: skip the attack (``skip_sa_attack``).
    """
    import jax

    from lrpg.experiments.config import resolve_run_config
    from lrpg.experiments.jax_trainer import check_jax_config
    from lrpg.jax.onpolicy import OnPolicy, run_updates

    config = resolve_run_config(method, "MiniGrid-LavaGapS6-v0", 0, "paper")
    # a total this small ends the warm-up before the first update: the robust term is on; one
    # this large keeps every timed update inside it
    total = 10**9 if warm_up else 3000
    train_config = dataclasses.replace(check_jax_config(config), total_timesteps=total)
    trainer = OnPolicy(train_config)
    if skip and not trainer.sa_off_through(updates * train_config.n_steps * train_config.n_envs):
        raise ValueError("the attack is skipped only in SA-PPO's warm-up (sa_ppo_k<kappa>)")
    state = trainer.init_seeds(list(range(n_seeds)))
    run = jax.jit(lambda s: run_updates(trainer, s, updates, skip))
    state, metrics = run(state)
    jax.block_until_ready(metrics)
    start = time.perf_counter()
    state, metrics = run(state)
    jax.block_until_ready(metrics)
    return (time.perf_counter() - start) / updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("methods", nargs="+", help="e.g. ppo lr_ppo_ku sa_ppo_k1 a2c")
    parser.add_argument("--seeds", default="1,4", help="comma-separated seed counts")
    parser.add_argument("--warm-up", action="store_true", help="time updates in the warm-up")
    args = parser.parse_args()
    for method in args.methods:
        ways = [False, True] if args.warm_up and method.startswith("sa_ppo") else [False]
        for n in (int(text) for text in args.seeds.split(",")):
            for skip in ways:
                seconds = seconds_per_update(method, n, warm_up=args.warm_up, skip=skip)
                label = ""
                if args.warm_up:
                    label = " (warm-up, attack skipped)" if skip else " (warm-up)"
                print(f"{method}{label}: {n} seeds, {seconds:.3f} s per update", flush=True)


if __name__ == "__main__":
    main()
