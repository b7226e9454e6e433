"""Benchmark: environment steps per second of lrpg.jax.minigrid against the real minigrid, one core.

For each of the paper's three MiniGrid environments, side by side in one run, with uniformly
random actions and automatic resets:

* **minigrid, 1 env**: ``lrpg.envs.make_env`` (gymnasium's checkers, ``MiniGridSymbolicObs``),
  ``env.step`` in a Python loop, ``env.reset`` at each episode's end;
* **minigrid, DummyVecEnv x8**: ``lrpg.envs.make_vec_env(n_envs=8)``, as SB3 trains (Monitor
  included), actions sampled per step in numpy;
* **jax, batch B**: ``jax.jit`` of a ``lax.scan`` over ``--steps`` steps of
  ``jax.vmap(env.step_auto_reset)`` over B environments, the actions drawn inside the program;
  compile time excluded (reported apart), the observations of every step kept (as a rollout
  buffer needs them).

The process is pinned to one core and XLA to one thread, so that both sides use one core. Run by
hand::

    .venv/bin/python benchmarks/bench_jax_minigrid.py
    .venv/bin/python benchmarks/bench_jax_minigrid.py --batches 1 64 --steps 256
"""

from __future__ import annotations

import os

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from lrpg.envs import make_env, make_vec_env  # noqa: E402
from lrpg.jax.minigrid import ENV_IDS, make  # noqa: E402


def minigrid_single(env_id: str, n_steps: int) -> float:
    env = make_env(env_id)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    n_actions = env.action_space.n
    actions = rng.integers(n_actions, size=n_steps)
    start = time.perf_counter()
    for t in range(n_steps):
        _, _, terminated, truncated, _ = env.step(int(actions[t]))
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - start)


def minigrid_vec(env_id: str, n_steps: int, n_envs: int = 8) -> float:
    venv = make_vec_env(env_id, n_envs=n_envs, seed=0)
    venv.reset()
    rng = np.random.default_rng(0)
    n_actions = venv.action_space.n
    start = time.perf_counter()
    for _ in range(n_steps // n_envs):
        venv.step(rng.integers(n_actions, size=n_envs))
    elapsed = time.perf_counter() - start
    venv.close()
    return (n_steps // n_envs) * n_envs / elapsed


def jax_rollout(env_id: str, batch: int, n_steps: int, repeats: int) -> tuple[float, float]:
    """(steps per second, compile seconds) for ``n_steps`` steps of ``batch`` environments."""
    jenv = make(env_id)
    step = jax.vmap(jenv.step_auto_reset)

    def run(key, states):
        def body(states, key):
            key_act, key_step = jax.random.split(key)
            actions = jax.random.randint(key_act, (batch,), 0, jenv.n_actions)
            states, obs, reward, terminated, truncated, _ = step(
                jax.random.split(key_step, batch), states, actions
            )
            return states, (obs, reward, terminated | truncated)

        return jax.lax.scan(body, states, jax.random.split(key, n_steps))

    key = jax.random.key(0)
    states, _ = jax.jit(jax.vmap(jenv.reset))(jax.random.split(key, batch))
    start = time.perf_counter()
    compiled = jax.jit(run).lower(key, states).compile()
    compile_seconds = time.perf_counter() - start
    states, out = compiled(key, states)  # warm-up
    jax.block_until_ready(out)
    best = np.inf
    for r in range(repeats):
        start = time.perf_counter()
        states, out = compiled(jax.random.key(r + 1), states)
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - start)
    return batch * n_steps / best, compile_seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", nargs="*", default=list(ENV_IDS))
    parser.add_argument("--batches", nargs="*", type=int, default=[1, 8, 64, 512, 4096])
    parser.add_argument("--steps", type=int, default=512, help="scan length of one JAX call")
    parser.add_argument("--minigrid-steps", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (pinned to one), "
        f"jax {jax.__version__} on {jax.devices()[0].platform}, load {os.getloadavg()[0]:.1f}"
    )
    for env_id in args.envs:
        single = minigrid_single(env_id, args.minigrid_steps)
        vec = minigrid_vec(env_id, args.minigrid_steps)
        print(f"\n{env_id}")
        print(f"  {'minigrid, 1 env':<28}{single:>12,.0f} steps/s")
        print(f"  {'minigrid, DummyVecEnv x8':<28}{vec:>12,.0f} steps/s")
        for batch in args.batches:
            steps = max(8, args.steps * 64 // max(batch, 64))  # keep big batches short
            rate, compile_seconds = jax_rollout(env_id, batch, steps, args.repeats)
            print(
                f"  {f'jax, batch {batch}':<28}{rate:>12,.0f} steps/s  "
                f"({rate / single:6.1f}x minigrid; compile {compile_seconds:.1f} s)"
            )


if __name__ == "__main__":
    main()
