"""The ``lrpg`` command. Thin: each subcommand lives beside the layer it drives.

A subcommand module exposes ``register(subparsers)``, which adds its parser and sets
``func`` (a callable taking the parsed ``argparse.Namespace`` and returning an exit code).
Modules are imported lazily so ``lrpg --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from lrpg import __version__

# modules that contribute subcommands, in the order they appear in --help
SUBCOMMAND_MODULES: tuple[str, ...] = (
    "lrpg.theory.cli",
    "lrpg.experiments.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lrpg",
        description=(
            "Bounded robustness in RL via lexicographic objectives (LRPG): exact tabular "
            "theory, robust training on Stable-Baselines3 and the paper's experiments."
        ),
    )
    parser.add_argument("--version", action="version", version=f"lrpg {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as error:
            # only skip a layer that is not installed, never hide a broken import inside it
            if error.name is None or not module_name.startswith(error.name):
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    return int(args.func(args) or 0)


#: the exit code after Ctrl-C (128 + SIGINT, as shells report it)
EXIT_INTERRUPTED = 130


def entry() -> None:
    """The ``lrpg`` console script (and ``python -m lrpg``): :func:`main`, then exit.

    After Ctrl-C (exit code 130) the process ends at once, skipping the interpreter's exit
    handlers: they would wait for work already interrupted, such as a JAX cell's compiled call
    still in flight (up to one chunk of updates, minutes for SA-PPO; its result is not kept)
    or the process pool's bookkeeping. What resuming relies on (markers, models, checkpoints)
    is written atomically before that point, an interrupted run's other files are archived
    and redone on resume anyway, and the run locks are released by the kernel.
    """
    code = main()
    if code == EXIT_INTERRUPTED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
