"""The ``lrpg`` command. Thin: each subcommand lives beside the layer it drives.

A subcommand module exposes ``register(subparsers)``, which adds its parser and sets
``func`` (a callable taking the parsed ``argparse.Namespace`` and returning an exit code).
Modules are imported lazily so ``lrpg --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
