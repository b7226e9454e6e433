"""``lrpg train``, ``lrpg sweep``, ``lrpg evaluate``, ``lrpg reevaluate`` and ``lrpg report``:
argument parsing only.

Every subcommand turns its arguments into a call of :mod:`~lrpg.experiments.runner`,
:mod:`~lrpg.experiments.train`, :mod:`~lrpg.experiments.reevaluate` or
:mod:`~lrpg.experiments.report`; configuration errors are
printed as one line (``error: ...``) with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from lrpg.cli import EXIT_INTERRUPTED


def _seeds(text: str) -> list[int]:
    """``0-2`` -> [0, 1, 2]; ``0,3,7`` -> [0, 3, 7]; anything else is a ``ValueError`` that
    names ``--seeds``."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                low, high = (int(bound) for bound in part.split("-", 1))
                if low > high:
                    raise ValueError(f"the range {part!r} is empty (its first seed is larger)")
                seeds.extend(range(low, high + 1))
            elif part:
                seeds.append(int(part))
        except ValueError as error:
            reason = str(error) if "range" in str(error) else f"{part!r} is not an integer"
            raise ValueError(
                f"--seeds {text!r}: {reason}; expected integers >= 0 and ranges LOW-HIGH "
                "separated by commas (e.g. 0-9 or 0,3,7)"
            ) from None
    if not seeds:
        raise ValueError(f"--seeds {text!r} names no seed (e.g. 0-9 or 0,3,7)")
    return seeds


def _names(text: str, option: str = "--methods") -> list[str]:
    """A comma-separated list; one that names nothing is a ``ValueError`` naming ``option``."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise ValueError(f"{option} {text!r} names nothing; expected comma-separated names")
    return names


def _guard(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def wrapped(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except ValueError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(
                "interrupted: no further run was started; finished runs are kept and the "
                "interrupted ones are redone when the same command is run again",
                file=sys.stderr,
            )
            return EXIT_INTERRUPTED

    return wrapped


def _add_config_args(parser: argparse.ArgumentParser) -> None:
    from lrpg.experiments.config import presets

    parser.add_argument(
        "--preset",
        default="quick",
        help=f"a preset of configs/presets.yaml: {', '.join(presets())} (default: quick)",
    )
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="[ALGO:]KEY=VALUE",
        help="override a hyperparameter (n_timesteps=2048, ppo:n_epochs=4, "
        "policy_kwargs.net_arch=[32,32]) or protocol.KEY / noise.KEY / method_options.KEY",
    )


#: the torch devices ``--device`` accepts (``auto``: CUDA when torch sees a GPU, else the CPU)
DEVICES: tuple[str, ...] = ("cpu", "cuda", "auto")


def _add_device_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--device",
        choices=DEVICES,
        default=None,
        help="torch device to train on, recorded in each run's config as hyperparams.device "
        "(default: cpu; auto: CUDA when available). Evaluation runs on the CPU",
    )


def _with_device(args: argparse.Namespace) -> list[str]:
    """The overrides with ``--device`` as ``device=<value>`` and ``--trainer jax`` as
    ``trainer=jax`` (validated like any override; ``sb3``, the default, is not recorded, so
    that the configs of earlier runs stay as they were)."""
    overrides = list(args.overrides)
    if args.device is not None:
        overrides.append(f"device={args.device}")
    if getattr(args, "trainer", "sb3") != "sb3":
        overrides.append(f"trainer={args.trainer}")
    return overrides


#: ``--trainer``: SB3 (the reference) or the JAX loop (lrpg.experiments.jax_trainer)
TRAINER_CHOICES: tuple[str, ...] = ("sb3", "jax")


def _add_trainer_arg(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trainer",
        choices=TRAINER_CHOICES,
        default="sb3",
        help="sb3 (default) or jax: PPO/A2C/LRPG/SA-PPO on the MiniGrid environments trained in JAX "
        "(pip install 'lrpg[jax]'; a sweep trains each cell's seeds in one program), exported "
        "to the same model.zip and evaluated alike; recorded as hyperparams.trainer",
    )


def _train(args: argparse.Namespace) -> int:
    from lrpg.experiments.config import resolve_run_config
    from lrpg.experiments.runner import run_name
    from lrpg.experiments.train import execute_run

    config = resolve_run_config(args.method, args.env, args.seed, args.preset, _with_device(args))
    path = args.run_dir or f"runs/{run_name(args.method, args.env, args.seed)}"
    result = execute_run(config, path, progress=not args.no_progress)
    print(f"{result['status']}: {result['run']}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from lrpg.experiments.runner import SweepSpec, run_sweep
    from lrpg.experiments.tolerances import parse_tolerances

    spec = SweepSpec(
        preset=args.preset,
        methods=_names(args.methods, "--methods") if args.methods is not None else [],
        envs=_names(args.envs, "--envs") if args.envs is not None else [],
        seeds=_seeds(args.seeds) if args.seeds is not None else [],
        overrides=_with_device(args),
        tolerances=parse_tolerances(args.tolerances) if args.tolerances is not None else [],
    )
    results = run_sweep(
        args.out,
        spec,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        allow_changes=args.allow_changes,
        progress=not args.no_progress,
    )
    counts: dict[str, int] = {}
    for result in results:
        counts[result["status"]] = counts.get(result["status"], 0) + 1
    print(", ".join(f"{n} {status}" for status, n in sorted(counts.items())) + f" ({args.out})")
    return 1 if counts.get("failed") else 0


def _evaluate(args: argparse.Namespace) -> int:
    from lrpg.experiments.run_config import RunConfig
    from lrpg.experiments.rundir import TRAINED_MARKER, RunDir
    from lrpg.experiments.train import execute_run

    run = RunDir(args.run_dir)
    if run.state not in ("trained", "done"):
        raise ValueError(f"{args.run_dir!r} holds no trained model (state: {run.state})")
    try:
        config = RunConfig.from_dict(run.read_config())
    except ValueError as error:
        raise ValueError(f"{str(run.config_path)!r}: {error}") from None
    problems = run.damaged(TRAINED_MARKER)
    if problems and not args.trust:
        raise ValueError(
            f"{args.run_dir!r}: {'; '.join(problems)}. Refusing to load a model this run did not "
            "write. `lrpg sweep` retrains such a run; `--trust` loads it with SB3's own loader, "
            "which runs any code stored in the file: only for files from a source you trust."
        )
    result = execute_run(config, run.path, progress=not args.no_progress, trust=args.trust)
    print(f"{result['status']}: {result['run']}")
    return 0


def _reevaluate(args: argparse.Namespace) -> int:
    from lrpg.experiments.reevaluate import reevaluate

    results = reevaluate(args.dirs, args.out, args.overrides or [], progress=not args.no_progress)
    for result in results:
        print(f"{result['status']}: {result['run']}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from lrpg.experiments.report import build_report, incomplete_runs

    report = build_report(args.dirs, out=args.out, reps=args.reps, plots=not args.no_plots)
    print(report["markdown"])
    left_out = incomplete_runs(args.dirs)
    if left_out:
        names = ", ".join(run.path.name for run in left_out[:3])
        more = f" and {len(left_out) - 3} more" if len(left_out) > 3 else ""
        print(
            f"note: {len(left_out)} run(s) without a DONE marker (in training or not yet "
            f"evaluated) are not in this report: {names}{more}",
            file=sys.stderr,
        )
    return 0


def register(subparsers: Any) -> None:
    """Add the experiment subcommands to the ``lrpg`` parser."""
    train = subparsers.add_parser("train", help="train and evaluate one run")
    train.add_argument("--method", required=True, help="e.g. ppo, lr_ppo_ku, sa_ppo_k1, lr_a2c_kd")
    train.add_argument("--env", required=True, help="e.g. MiniGrid-LavaGapS6-v0")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--run-dir", default=None, help="default: runs/<env>__<method>__s<seed>")
    train.add_argument("--no-progress", action="store_true")
    _add_config_args(train)
    _add_device_arg(train)
    _add_trainer_arg(train)
    train.set_defaults(func=_guard(_train))

    sweep = subparsers.add_parser("sweep", help="methods x environments x seeds, resumable")
    sweep.add_argument("--out", required=True, help="sweep directory (resumed when it exists)")
    sweep.add_argument(
        "--methods", help="comma-separated (default: the preset's); sa_ppo = all kappas"
    )
    sweep.add_argument("--envs", help="comma-separated environment ids (default: the preset's)")
    sweep.add_argument("--seeds", help="e.g. 0-9 or 0,1,2 (default: the preset's)")
    sweep.add_argument(
        "--tolerances",
        help="e.g. 0.01,0.05,0.3: each lexicographic method (lr_*) runs once per tolerance "
        "(method_options.lexicographic.tolerance), named <method>-tol<t>; others run once",
    )
    sweep.add_argument("--backend", choices=("local", "ray"), default="local")
    sweep.add_argument(
        "--workers", type=int, default=None, help="parallel runs (default: CPU cores)"
    )
    sweep.add_argument("--address", default=None, help="Ray cluster address (ray backend)")
    sweep.add_argument(
        "--allow-changes",
        action="store_true",
        help="reuse a sweep directory whose config differs (changed runs are moved aside, not lost)",
    )
    sweep.add_argument("--no-progress", action="store_true")
    _add_config_args(sweep)
    _add_device_arg(sweep)
    _add_trainer_arg(sweep)
    sweep.set_defaults(func=_guard(_sweep))

    evaluate = subparsers.add_parser(
        "evaluate", help="run the evaluation protocol on a trained run"
    )
    evaluate.add_argument("run_dir")
    evaluate.add_argument("--no-progress", action="store_true")
    evaluate.add_argument(
        "--trust",
        action="store_true",
        help="load model.zip and vecnormalize.pkl with SB3's loaders, which unpickle them and so "
        "run any code stored in them (for runs from before the pickle-free format, or foreign "
        "models, from a source you trust); without it nothing is unpickled",
    )
    evaluate.set_defaults(func=_guard(_evaluate))

    reevaluate = subparsers.add_parser(
        "reevaluate",
        help="score the trained runs of sweeps again under a changed protocol, into --out",
    )
    reevaluate.add_argument("dirs", nargs="+", help="sweep (or run) directories, not written to")
    reevaluate.add_argument("--out", required=True, help="directory of the re-evaluated runs")
    reevaluate.add_argument(
        "--set",
        dest="overrides",
        action="append",
        metavar="protocol.KEY=VALUE",
        help="a protocol change, e.g. protocol.deterministic=false (repeatable; only protocol.*)",
    )
    reevaluate.add_argument("--no-progress", action="store_true")
    reevaluate.set_defaults(func=_guard(_reevaluate))

    report = subparsers.add_parser("report", help="tables and plots from sweep directories")
    report.add_argument("dirs", nargs="+", help="sweep (or run) directories")
    report.add_argument("--out", default=None, help="default: <first dir>/report")
    report.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    report.add_argument("--no-plots", action="store_true")
    report.set_defaults(func=_guard(_report))
