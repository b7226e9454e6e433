"""Benchmark: environment steps per second of the JAX trainer against SB3, end to end.

The paper's LavaGap PPO row (Table 6: 8 environments x 256 steps = 2048 per rollout, 10 epochs
of minibatches of 64, the Table 2 CNN, Adam), as ``lrpg train --preset paper`` resolves it, for
``--updates`` rollouts per agent (environment, rollout and update together), side by side and
interleaved in one run (``--rounds`` rounds; the best round of each is reported, the load
average printed):

* **SB3, 1 process**: ``build_model`` + ``model.learn`` in a fresh process, torch on one thread
  (the ``sb3`` trainer: one process per agent); the time inside ``model.train`` (the update) is
  measured apart from the rest (``collect_rollouts``: MiniGrid's Python step and the policy's
  forward passes);
* **SB3, aggregate**: as many such processes at once as there are cores (what 10 agents get on
  this machine, one process per agent);
* **JAX, N agents** (N = 1 and 10): the trainer's compiled program (``lax.scan`` over updates of
  ``vmap`` over the N seeds, :func:`lrpg.jax.onpolicy.train`'s program), XLA on one thread;
  compile time reported apart; the rollout alone (``OnPolicy.rollout``) timed too.

FLOPs: XLA's own count (``cost_analysis()``) of the network's forward pass and of one minibatch's
loss gradient, per environment step (:func:`network_flops`), against the measured rate (the FLOP limit: steps/s at this core's peak, 2 AVX-512 FMA units
x 16 float32 lanes x 2 FLOP x the clock).

    .venv/bin/python benchmarks/bench_jax_trainer.py                  # ~3 minutes on 2 cores
    .venv/bin/python benchmarks/bench_jax_trainer.py --updates 2 --rounds 1
"""

from __future__ import annotations

import os

os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import argparse  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from multiprocessing import get_context  # noqa: E402

ENV_ID = "MiniGrid-LavaGapS6-v0"


def _config(seed: int, steps: int) -> dict:
    from lrpg.experiments.config import resolve_run_config

    return resolve_run_config("ppo", ENV_ID, seed, "paper", [f"n_timesteps={steps}"])


def sb3_run(seed: int, steps: int) -> dict:
    """One SB3 agent for ``steps`` steps in this process: wall, CPU and update seconds."""
    import torch

    from lrpg.experiments.train import build_model, make_train_env

    torch.set_num_threads(1)
    config = _config(seed, steps)
    env = make_train_env(config, None)
    model = build_model(config, env)
    update_seconds = [0.0]
    train = model.train

    def timed_train() -> None:
        start = time.perf_counter()
        train()
        update_seconds[0] += time.perf_counter() - start

    model.train = timed_train
    start, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - start
    env.close()
    return {
        "steps": model.num_timesteps,
        "wall": wall,
        "cpu": time.process_time() - cpu,
        "update": update_seconds[0],
    }


def _warm_up(_: int = 0) -> None:
    import stable_baselines3  # noqa: F401

    import lrpg.experiments.train  # noqa: F401


def _sb3_round(pool: ProcessPoolExecutor, processes: int, steps: int) -> dict:
    start = time.perf_counter()
    results = list(pool.map(sb3_run, range(processes), [steps] * processes))
    wall = time.perf_counter() - start
    return {
        "steps_per_s": sum(r["steps"] for r in results) / wall,
        "per_process": [r["steps"] / r["wall"] for r in results],
        "update_fraction": sum(r["update"] for r in results) / sum(r["wall"] for r in results),
    }


def _flops(fn, *args) -> float:  # noqa: ANN001
    import jax

    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"])


def network_flops(trainer) -> float:  # noqa: ANN001
    """The network's FLOPs per environment step, XLA's count: the rollout's forward pass plus
    ``n_epochs`` passes of the loss's forward and backward over the step's row (counted on one
    minibatch, outside the loops, whose bodies XLA's count of the whole program leaves out)."""
    import jax
    import jax.numpy as jnp

    from lrpg.jax import losses

    c = trainer.config
    net = trainer.net
    params = net.init(jax.random.key(0))
    rows = c.batch_size
    obs = jnp.zeros((rows, *trainer.env.observation_shape), jnp.float32)
    zeros = jnp.zeros((rows,), jnp.float32)
    batch = losses.Batch(obs, jnp.zeros((rows,), jnp.int32), zeros, zeros, zeros, zeros)
    grad = jax.grad(lambda p: losses.loss(net, p, batch, c.loss)[0])
    forward = _flops(lambda p: net.apply(p, obs), params) / rows
    update = _flops(grad, params) / rows
    return forward + c.epochs * update


class JaxAgents:
    """N agents' compiled ``updates``-rollout program and rollout-only program."""

    def __init__(self, n_agents: int, updates: int) -> None:
        import jax

        from lrpg.experiments.train import build_model, make_train_env
        from lrpg.jax.onpolicy import OnPolicy, TrainConfig

        config = _config(0, 2048 * updates)
        env = make_train_env(config, None)
        model = build_model(config, env)
        env.close()
        self.config = TrainConfig.from_sb3(model, ENV_ID, config.n_timesteps)
        trainer = OnPolicy(self.config)
        self.n_agents, self.updates = n_agents, updates
        self.steps = n_agents * updates * self.config.n_steps * self.config.n_envs
        start = time.perf_counter()
        self.state = jax.block_until_ready(trainer.init_seeds(range(n_agents)))

        def run(state):  # noqa: ANN001, ANN202
            return jax.lax.scan(
                lambda s, _: jax.vmap(trainer.update)(s), state, None, length=updates
            )

        def rollouts(state):  # noqa: ANN001, ANN202
            def one(s, _):  # noqa: ANN001, ANN202
                s, traj = jax.vmap(lambda a: trainer.rollout(a, a.key))(s)
                return s, traj.rewards.sum()

            return jax.lax.scan(one, state, None, length=updates)

        self.program = jax.jit(run).lower(self.state).compile()
        self.compile_seconds = time.perf_counter() - start
        self.rollout_program = jax.jit(rollouts).lower(self.state).compile()
        self.flops_per_step = network_flops(trainer)

    def time(self) -> tuple[float, float]:
        """Seconds for the whole program and for its rollouts alone."""
        import jax

        start = time.perf_counter()
        jax.block_until_ready(self.program(self.state))
        whole = time.perf_counter() - start
        start = time.perf_counter()
        jax.block_until_ready(self.rollout_program(self.state))
        return whole, time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--updates", type=int, default=4, help="rollouts of 2048 steps per agent")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--agents", type=int, nargs="+", default=[1, 10])
    parser.add_argument("--cores", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--peak-ghz", type=float, default=2.6, help="the core's clock (GHz)")
    args = parser.parse_args()
    import jax

    steps = 2048 * args.updates
    print(f"jax {jax.__version__}, {jax.devices()[0]}, {os.cpu_count()} cores")
    print(f"load average at start: {os.getloadavg()}")
    agents = {}
    for n in args.agents:
        agents[n] = JaxAgents(n, args.updates)
        print(
            f"JAX {n:2d} agent(s): compile {agents[n].compile_seconds:.1f} s, "
            f"{agents[n].flops_per_step / 1e6:.2f} MFLOP per env step (XLA's count)"
        )
    best: dict[str, dict] = {}

    def keep(name: str, result: dict) -> None:
        if name not in best or result["steps_per_s"] > best[name]["steps_per_s"]:
            best[name] = result

    context = get_context("spawn")
    with (
        ProcessPoolExecutor(1, mp_context=context) as one,
        ProcessPoolExecutor(args.cores, mp_context=context) as many,
    ):
        # start the workers and import torch and SB3 there, outside the timed runs
        one.submit(_warm_up).result()
        list(many.map(_warm_up, range(args.cores)))
        for round_ in range(args.rounds):
            keep("sb3 x1", _sb3_round(one, 1, steps))
            for n, program in agents.items():
                whole, rollout = program.time()
                keep(
                    f"jax x{n}",
                    {
                        "steps_per_s": program.steps / whole,
                        "rollout_fraction": rollout / whole,
                    },
                )
            keep(f"sb3 x{args.cores} processes", _sb3_round(many, args.cores, steps))
            print(f"round {round_ + 1}: load average {os.getloadavg()}")
    print(f"load average at end: {os.getloadavg()}")
    base = best["sb3 x1"]["steps_per_s"]
    peak = 2 * 16 * 2 * args.peak_ghz * 1e9  # FLOP/s of one core at float32 FMA peak
    print(f"\n{'trainer':24s} {'steps/s':>9s} {'vs SB3 x1':>10s}  where the time goes")
    for name, result in best.items():
        if name.startswith("sb3"):
            where = f"update {result['update_fraction']:.0%} of each process's time"
        else:
            flops = agents[int(name.split(" x")[1])].flops_per_step
            achieved = flops * result["steps_per_s"]
            where = (
                f"rollout {result['rollout_fraction']:.0%}; {achieved / 1e9:.1f} GFLOP/s = "
                f"{achieved / peak:.1%} of one core's peak (limit {peak / flops:,.0f} steps/s)"
            )
        print(
            f"{name:24s} {result['steps_per_s']:9,.0f} {result['steps_per_s'] / base:9.2f}x  "
            f"{where}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
