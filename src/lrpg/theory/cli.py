"""``lrpg theory``: Theorem 1 and Problem 1 at work on small exact DOMDPs.

Prints one table per DOMDP (Appendix A's examples, a DOMDP whose optimal policy is not robust,
and a random DOMDP chosen by ``--seed --states --actions``). Rows are policies (optimal,
uniform constant, a fixed point of ``<., T>``, the tabular LRPG result and the exact solution
of Problem 1 by direct constrained optimisation, the oracle LRPG must match); columns are
``J``, ``rho``, ``max |D|``, ``K_T`` and membership in ``Pi-bar``, ``Pi_T``, ``Pi_D`` and
``Pi_0``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from lrpg.theory import examples
from lrpg.theory.domdp import DOMDP, FloatArray
from lrpg.theory.planning import optimal_policy, optimal_value
from lrpg.theory.problem1 import Problem1Solution, solve_problem1
from lrpg.theory.sets import classify, fixed_point_dimension, fixed_point_projection
from lrpg.theory.tabular_lrpg import tabular_lrpg


def register(subparsers: Any) -> None:
    """Add the ``theory`` subcommand to the ``lrpg`` parser."""
    parser = subparsers.add_parser(
        "theory",
        help="exact tabular theory: robust policy sets (Theorem 1) and tabular LRPG (Problem 1)",
        description=__doc__,
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random DOMDP")
    parser.add_argument("--states", type=_positive, default=6, help="states of the random DOMDP")
    parser.add_argument("--actions", type=_positive, default=3, help="actions of the random DOMDP")
    parser.add_argument("--gamma", type=float, default=0.9, help="discount factor of all DOMDPs")
    parser.add_argument(
        "--blocks",
        type=_positive,
        default=2,
        help="closed classes of the random DOMDP's noise kernel (1 = irreducible T)",
    )
    parser.add_argument(
        "--tolerance",
        type=float,
        default=0.01,
        help="LRPG tolerance relative to |J*| (epsilon = tolerance * |J*|)",
    )
    parser.add_argument("--iterations", type=_positive, default=2000, help="LRPG iterations")
    parser.add_argument(
        "--parameterisation",
        choices=("direct", "softmax"),
        default="direct",
        help="LRPG policy parameterisation (direct = projected onto the simplex)",
    )
    parser.set_defaults(func=run)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def _number(value: float) -> str:
    # rounding noise such as -1e-15 prints as 0.0000, not -0.0000
    return f"{0.0 if abs(value) < 5e-5 else value:.4f}"


def _yes(flag: bool) -> str:
    return "[green]yes[/green]" if flag else "[red]no[/red]"


def policy_table(
    title: str,
    mdp: DOMDP,
    policies: Sequence[tuple[str, FloatArray]],
) -> Table:
    """One table: each policy's ``J``, ``rho``, ``max |D|``, ``K_T`` and set memberships."""
    table = Table(title=title, title_justify="left", caption_justify="left")
    table.add_column("policy")
    for column in ("J", "rho", "max|D|", "K_T"):
        table.add_column(column, justify="right")
    for column in ("Pi-bar", "Pi_T", "Pi_D", "Pi_0"):
        table.add_column(column, justify="center")
    for name, pi in policies:
        member = classify(mdp, pi)
        table.add_row(
            name,
            _number(member.J),
            _number(member.rho),
            _number(member.max_abs_disadvantage),
            _number(member.k_t),
            _yes(member.constant),
            _yes(member.fixed_point),
            _yes(member.zero_disadvantage),
            _yes(member.maximally_robust),
        )
    return table


@dataclass(frozen=True)
class Problem1Rows:
    """What :func:`standard_policies` computed for one DOMDP, besides the rows."""

    j_star: float
    epsilon: float
    lrpg: FloatArray
    oracle: Problem1Solution


def standard_policies(
    mdp: DOMDP, tolerance: float, iterations: int, parameterisation: str = "direct"
) -> tuple[list[tuple[str, FloatArray]], Problem1Rows]:
    """Optimal, uniform, fixed-point projection of ``pi*``, LRPG and the Problem 1 oracle."""
    pi_star = optimal_policy(mdp)
    j_star = optimal_value(mdp)
    epsilon = tolerance * abs(j_star)
    result = tabular_lrpg(
        mdp,
        epsilon,
        n_iterations=iterations,
        parameterisation=parameterisation,  # type: ignore[arg-type]
    )
    oracle = solve_problem1(mdp, epsilon)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    policies = [
        ("optimal pi*", pi_star),
        ("uniform (constant)", uniform),
        ("fixed point E pi*", fixed_point_projection(pi_star, mdp.T)),
        ("tabular LRPG", result.policy),
        ("Problem 1 oracle", oracle.policy),
    ]
    return policies, Problem1Rows(j_star, epsilon, result.policy, oracle)


def _caption(mdp: DOMDP, rows: Problem1Rows) -> str:
    lrpg = classify(mdp, rows.lrpg)
    return (
        f"J* = {rows.j_star:.4f}, LRPG epsilon = {rows.epsilon:.4f}, gamma = {mdp.gamma}, "
        f"dim fixed points of T = {fixed_point_dimension(mdp.T)}\n"
        f"Problem 1 (min K_T s.t. J >= J* - epsilon): LRPG - oracle: "
        f"K_T {lrpg.k_t - rows.oracle.K_T:+.1e}, J {lrpg.J - rows.oracle.J:+.1e}; "
        f"oracle multiplier {rows.oracle.multiplier:.4f}"
    )


def run(args: argparse.Namespace) -> int:
    """Print the tables; returns 0."""
    if not args.tolerance >= 0.0:
        raise SystemExit(f"lrpg theory: --tolerance = {args.tolerance}: expected >= 0")
    console = Console(width=max(Console().width, 100))
    console.print(
        "[bold]lrpg theory[/bold]: exact values on small DOMDPs. Theorem 1: "
        "Pi-bar ⊆ Pi_T ⊆ Pi_D ⊆ Pi_0 for every row. rho = J(pi) - J(<pi,T>); "
        "LRPG keeps J >= J* - epsilon and minimises K_T there (Problem 1), as the oracle does.\n"
    )
    example2_mdp = examples.appendix_a("example2", gamma=args.gamma)
    non_constant = np.array([[0.9, 0.1], [0.3, 0.7]])
    cases: list[tuple[str, DOMDP, list[tuple[str, FloatArray]]]] = [
        (
            "Appendix A, Example 1, R1 (Pi_D = Pi_0 = Pi: every policy max. robust)",
            examples.appendix_a("R1", gamma=args.gamma),
            [("non-constant pi", non_constant)],
        ),
        (
            "Appendix A, Example 1, R2 (non-constant policies are not max. robust)",
            examples.appendix_a("R2", gamma=args.gamma),
            [("non-constant pi", non_constant)],
        ),
        (
            "Appendix A, Example 2 (Pi_D strictly inside Pi_0)",
            example2_mdp,
            [("Example 2 pi", examples.example2_policy())],
        ),
        (
            "Conflicting actions (pi* not robust; LRPG trades epsilon for robustness)",
            examples.conflicting_actions(gamma=args.gamma),
            [],
        ),
        (
            f"Random DOMDP (seed {args.seed}, {args.states} states, {args.actions} actions, "
            f"{args.blocks} kernel blocks)",
            examples.random_domdp(
                args.seed,
                args.states,
                args.actions,
                gamma=args.gamma,
                kernel_blocks=min(args.blocks, args.states),
            ),
            [],
        ),
    ]
    for title, mdp, extra in cases:
        policies, rows = standard_policies(
            mdp, args.tolerance, args.iterations, args.parameterisation
        )
        table = policy_table(title, mdp, policies + extra)
        table.caption = _caption(mdp, rows)
        console.print(table)
        console.print()
    return 0
