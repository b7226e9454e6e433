"""Per-call costs behind LR-PPO's joint pass and the MiniGrid CNN's max-pool (docs/performance.md).

Microbenchmarks, one torch thread, process CPU time, each figure the minimum over ``--repeats``
repetitions of ``--calls`` calls (the minimum is the least disturbed by the shared machine):

* ``maxpool``: ``nn.MaxPool2d(2)`` against :class:`lrpg.nets.MaxPool2x2` on 16 x 6 x 6 maps (the
  CNN's first pooled layer), forward without gradient and forward + backward; the outputs and
  gradients are asserted bit-identical;
* ``cnn``: the Table 2 CNN's forward pass (with autograd) and forward + backward, NCHW and with a
  channels-last input, at 8 / 64 / 128 observations;
* ``joint``: the CNN alone on ``[x, y]`` (``2n`` rows, forward + backward) against two passes
  (``n`` rows forward + backward, plus ``n`` rows without gradient for eq. 7's direction or with
  it for ``gradient="disturbed"``), at n = 64 / 256 / 1024;
* ``minibatch``: one LavaGap minibatch of 64 of a LRPPO(K_T^u, clean) model with the paper's PPO
  hyperparameters (after one 2048-step ``learn``): upstream's ``evaluate_actions`` + backward
  against the joint pass + K_T + backward, and the uniform kernel's draw;
* ``noise``: ``UniformNoise(2)`` on that minibatch against the formula it replaced (asserted to
  give the same samples bit for bit).

Usage::

    .venv/bin/python benchmarks/bench_joint_pass.py                # ~1-2 minutes
    .venv/bin/python benchmarks/bench_joint_pass.py --sections maxpool,noise --calls 50
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

SECTIONS = ("maxpool", "cnn", "joint", "minibatch", "noise")


def best_us(fn: Callable[[], Any], calls: int, repeats: int) -> float:
    """Minimum over ``repeats`` of the mean CPU time of ``calls`` calls, in microseconds."""
    fn()  # warm-up (allocations, oneDNN primitive caches)
    times = []
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(calls):
            fn()
        times.append((time.process_time() - start) / calls * 1e6)
    return min(times)


def backward(fn: Callable[[], th.Tensor]) -> Callable[[], None]:
    return lambda: fn().sum().backward()


def no_grad(fn: Callable[[], Any]) -> Callable[[], None]:
    def run() -> None:
        with th.no_grad():
            fn()

    return run


def minigrid_cnn() -> Any:
    from lrpg.nets import MiniGridCNN

    th.manual_seed(0)
    return MiniGridCNN(spaces.Box(0.0, 10.0, (3, 7, 7), np.float32))


def observations(n: int, seed: int = 0) -> th.Tensor:
    gen = th.Generator().manual_seed(seed)
    return th.randint(0, 11, (n, 3, 7, 7), generator=gen).float()


def section_maxpool(calls: int, repeats: int) -> None:
    from lrpg.nets import MaxPool2x2

    reference, ours = th.nn.MaxPool2d(2), MaxPool2x2()
    for n in (64, 128):
        x = th.relu(th.randn(n, 16, 6, 6, generator=th.Generator().manual_seed(n)))
        a, b = x.clone().requires_grad_(True), x.clone().requires_grad_(True)
        out_a, out_b = reference(a), ours(b)
        out_a.sum().backward()
        out_b.sum().backward()
        assert th.equal(out_a, out_b) and th.equal(a.grad, b.grad), "MaxPool2x2 is not exact"
        xr = x.clone().requires_grad_(True)
        for name, pool in (("nn.MaxPool2d", reference), ("MaxPool2x2", ours)):
            fwd = best_us(no_grad(lambda pool=pool, x=x: pool(x)), calls, repeats)
            fb = best_us(backward(lambda pool=pool, xr=xr: pool(xr)), calls, repeats)
            print(
                f"maxpool  {n:4d} x 16 x 6 x 6  {name:13s} fwd {fwd:7.1f} us  fwd+bwd {fb:7.1f} us"
            )


def section_cnn(calls: int, repeats: int) -> None:
    net = minigrid_cnn()
    for n in (8, 64, 128):
        x = observations(n)
        x_cl = x.contiguous(memory_format=th.channels_last)
        # rounding differences show on disturbed (non-integer) inputs, like K_T's y
        y = x + th.rand(x.shape, generator=th.Generator().manual_seed(n)) * 4.0 - 2.0
        y_cl = y.contiguous(memory_format=th.channels_last)
        diff = (net(y) - net(y_cl)).abs().max().item()
        for name, inp in (("NCHW", x), ("channels-last", x_cl)):
            fwd = best_us(lambda inp=inp: net(inp), calls, repeats)
            fb = best_us(backward(lambda inp=inp: net(inp)), calls, repeats)
            print(
                f"cnn      {n:4d} obs  {name:13s} fwd (autograd) {fwd:7.1f} us  "
                f"fwd+bwd {fb:7.1f} us   (max |NCHW - channels-last| at x + U[-2, 2]: {diff:.1e})"
            )


def section_joint(calls: int, repeats: int) -> None:
    net = minigrid_cnn()
    for n in (64, 256, 1024):
        x, y = observations(n, 0), observations(n, 1)
        both = th.cat([x, y])
        k = max(3, calls // (n // 32))  # fewer calls for the big batches
        joint = best_us(backward(lambda both=both: net(both)), k, repeats)

        def paper(x: th.Tensor = x, y: th.Tensor = y) -> None:
            out = net(x)
            with th.no_grad():
                net(y)
            out.sum().backward()

        def clean(x: th.Tensor = x, y: th.Tensor = y) -> None:
            (net(x).sum() + net(y).sum()).backward()

        print(
            f"joint    n = {n:4d}  CNN fwd+bwd on [x, y] {joint / 1e3:7.2f} ms;  two passes: "
            f"eq. 7 {best_us(paper, k, repeats) / 1e3:7.2f} ms, clean "
            f"{best_us(clean, k, repeats) / 1e3:7.2f} ms"
        )


def lavagap_minibatch() -> tuple[Any, Any]:
    sys.path.insert(0, os.path.dirname(__file__))
    import bench_training

    entry = {e.name: e for e in bench_training.ppo_group(0)}["LRPPO(K_T^u, clean)"]
    model = entry.build()
    model.learn(2048)
    return model, next(model.rollout_buffer.get(64))


def section_minibatch(calls: int, repeats: int, model: Any, data: Any) -> None:
    from lrpg.objectives import disturb
    from lrpg.policy_adapter import evaluate_actions_jointly

    policy, kt = model.policy, model.robustness
    x, actions = data.observations, data.actions.long().flatten()
    y = disturb(kt.kernel, x, policy, model._lrpg_generator)

    def upstream() -> None:
        values, log_prob, entropy = policy.evaluate_actions(x, actions)
        policy.optimizer.zero_grad()
        (values.mean() + log_prob.mean() + entropy.mean()).backward()

    def joint() -> None:
        j = evaluate_actions_jointly(policy, x, y, actions)
        loss = j.values.mean() + j.log_prob.mean() + j.entropy.mean()
        policy.optimizer.zero_grad()
        (loss + kt.loss_from_outputs(j.out_x, j.out_y).loss).backward()

    draw = best_us(lambda: disturb(kt.kernel, x, policy, model._lrpg_generator), calls, repeats)
    print(
        f"minibatch 64 obs  upstream evaluate_actions + backward {best_us(upstream, calls, repeats):7.1f} us;"
        f"  joint pass + K_T (clean) + backward {best_us(joint, calls, repeats):7.1f} us;"
        f"  noise draw {draw:5.1f} us"
    )


def section_noise(calls: int, repeats: int, data: Any) -> None:
    from lrpg.disturbances import UniformNoise
    from lrpg.disturbances.base import float_copy, sample_like

    kernel, x = UniformNoise(2.0), data.observations

    def previous(obs: th.Tensor, gen: th.Generator) -> th.Tensor:
        """UniformNoise.perturb before 2026-12-13: a copy of x and out-of-place arithmetic."""
        xx = float_copy(obs)
        return xx + (2.0 * sample_like("uniform", xx, gen) - 1.0) * kernel.bound

    g_old, g_new = th.Generator().manual_seed(0), th.Generator().manual_seed(0)
    assert all(th.equal(previous(x, g_old), kernel(x, generator=g_new)) for _ in range(20))
    old = best_us(lambda: previous(x, g_old), calls * 5, repeats)
    new = best_us(lambda: kernel(x, generator=g_new), calls * 5, repeats)
    print(
        f"noise    UniformNoise(2) on 64 obs: previous {old:5.1f} us, now {new:5.1f} us (same samples)"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sections", default=",".join(SECTIONS), help=f"subset of {SECTIONS}")
    parser.add_argument("--calls", type=int, default=100, help="calls per repetition")
    parser.add_argument("--repeats", type=int, default=9, help="repetitions (the minimum is kept)")
    args = parser.parse_args(argv)
    sections = [s.strip() for s in args.sections.split(",") if s.strip()]
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        parser.error(f"--sections: unknown {sorted(unknown)}; expected a subset of {SECTIONS}")
    if args.calls < 1 or args.repeats < 1:
        parser.error("--calls and --repeats must be >= 1")

    th.set_num_threads(1)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}, "
        f"torch {th.__version__} (1 thread); load average (1 min) {os.getloadavg()[0]:.2f}"
    )
    started = time.perf_counter()
    if "maxpool" in sections:
        section_maxpool(args.calls, args.repeats)
    if "cnn" in sections:
        section_cnn(args.calls, args.repeats)
    if "joint" in sections:
        section_joint(args.calls, args.repeats)
    if "minibatch" in sections or "noise" in sections:
        model, data = lavagap_minibatch()
        if "minibatch" in sections:
            section_minibatch(args.calls, args.repeats, model, data)
        if "noise" in sections:
            section_noise(args.calls, args.repeats, data)
    print(f"{time.perf_counter() - started:.0f} s in all")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
