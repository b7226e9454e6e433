"""The paper's facts, in one place: environments, kernel sizes, conditions, methods and tables.

Everything below the experiments layer takes these as explicit arguments (a kernel's bound, an
attack's radius, a list of conditions); this module is where the numbers of the paper live.

================================  ============================================================
fact                              source
================================  ============================================================
environment ids and families      Section 6 (MiniGrid LavaGap, LavaCrossing, DynamicObstacles;
                                  MountainCar, LunarLander, BipedalWalker), Appendix C
uniform bounds b of T~^u (= T1)   Appendix C (2 LavaGap/DynamicObstacles, 1.5 LavaCrossing,
                                  0.1 MountainCar/LunarLander, 0.05 BipedalWalker)
Gaussian std of T~^g (= T2)       Appendix C, "N(0, 0.5)" on MiniGrid; half the bound on the
                                  continuous tasks (the authors' code; docs/design-notes.md)
adversarial radii of T_adv^eps    Appendix C.1 "Extended Results" (eps in {0.5, 1, 2}, L2,
                                  MiniGrid only)
conditions of the protocol        Section 6 / Appendix C: clean (the empty-set row), T1, T2,
                                  T_adv_<eps>
methods, columns and labels       Tables 1 and 4 and Appendix C's tables (PPO, LR-PPO(K_T^u),
                                  LR-PPO(K_T^g), SA-PPO; A2C, LR-A2C(K_T^u/K_T^g/K_D); SAC,
                                  LR-SAC(K_T^u/K_T^g))
table layouts                     Table 1 (discrete), Appendix C.1 (adversarial), Table 4
                                  (continuous)
reported scores (median ± std)    Appendix C.1's extended table (which holds Table 1's rows)
                                  and Table 4, in ``configs/paper_results.yaml``
================================  ============================================================

A condition name becomes a disturbance in exactly one function, :func:`perturbation`; the
training kernels (:func:`design_kernel`), the protocol (:func:`evaluation_protocol`,
:func:`lrpg.experiments.protocol.build_perturbation`) and the methods' robustness terms
(:meth:`lrpg.experiments.methods.MethodSpec.algorithm_kwargs`) all go through it.

This module imports nothing heavy at import time (the disturbances are imported when built), so
the library's user-facing defaults (``lrpg.disturbances.evaluation_protocol``,
``SAPPO(attack_eps=None)``) can look their numbers up here.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from typing import Any

# ----------------------------------------------------------------------------------------------
# environments (Section 6, Appendix C)
# ----------------------------------------------------------------------------------------------

MINIGRID_ENV_IDS: tuple[str, ...] = (
    "MiniGrid-LavaGapS6-v0",
    "MiniGrid-LavaCrossingS9N1-v0",
    "MiniGrid-Dynamic-Obstacles-6x6-v0",
)
CONTINUOUS_ENV_IDS: tuple[str, ...] = (
    "MountainCarContinuous-v0",
    "LunarLanderContinuous",
    "BipedalWalker-v3",
)
PAPER_ENV_IDS: tuple[str, ...] = MINIGRID_ENV_IDS + CONTINUOUS_ENV_IDS

#: short names of the environments (table headers, plot titles, file names)
ENV_SHORT: dict[str, str] = {
    "MiniGrid-LavaGapS6-v0": "LavaGap",
    "MiniGrid-LavaCrossingS9N1-v0": "LavaCrossing",
    "MiniGrid-Dynamic-Obstacles-6x6-v0": "DynamicObstacles",
    "MountainCarContinuous-v0": "MountainCar",
    "LunarLanderContinuous": "LunarLander",
    "BipedalWalker-v3": "BipedalWalker",
    "lrpg/SignMatch-v0": "SignMatch",
    "lrpg/LavaCorridor-v0": "LavaCorridor",
}


def env_stem(env_id: str) -> str:
    """The short name of an environment in file names (``lrpg/SignMatch-v0`` -> ``SignMatch``;
    an unknown namespaced id keeps its name with ``/`` as ``-``)."""
    return ENV_SHORT.get(env_id, env_id).replace("/", "-")


# ----------------------------------------------------------------------------------------------
# kernel sizes (Appendix C)
# ----------------------------------------------------------------------------------------------

#: Linf bound b of the uniform kernel T~^u per environment family (Appendix C). Environment ids
#: are matched by family, so ``"MiniGrid-LavaGapS6-v0"`` and ``"LunarLanderContinuous"`` both work.
PAPER_UNIFORM_BOUNDS: dict[str, float] = {
    "LavaGap": 2.0,
    "Dynamic-Obstacles": 2.0,
    "LavaCrossing": 1.5,
    "MountainCar": 0.1,
    "LunarLander": 0.1,
    "BipedalWalker": 0.05,
}

#: Standard deviation of the Gaussian kernel T~^g, "N(0, 0.5)" in the paper (DESIGN.md); the
#: MiniGrid tasks use it.
PAPER_GAUSSIAN_STD: float = 0.5

#: Standard deviation of T~^g on the continuous tasks: half the uniform bound, the scale of the
#: authors' released code (its Gaussian noise is ``N(0, 0.5)`` times the bound). The paper's
#: N(0, 0.5) on normalised observations would be 5 to 10 times the uniform bounds there, while its
#: Table 4 shows T2 no harsher than T1 (evidence and decision: docs/design-notes.md).
CONTINUOUS_GAUSSIAN_STD: dict[str, float] = {
    "MountainCar": 0.05,
    "LunarLander": 0.05,
    "BipedalWalker": 0.025,
}

#: Radii of the KL attack T_adv^eps (Appendix C.1, Table 4's extended results; L2 ball).
PAPER_ADVERSARIAL_EPS: tuple[float, ...] = (0.5, 1.0, 2.0)

#: Kernel sizes of the toy probe tasks of :mod:`lrpg.toy_envs` (not the paper's): gymnasium id ->
#: (Linf bound b of T~^u, standard deviation of T~^g). SignMatch's observation is +-1: noise of
#: bound 3 (std 1.5) swamps the sign, so robustness costs return there.
TOY_KERNELS: dict[str, tuple[float, float]] = {
    "lrpg/SignMatch-v0": (3.0, 1.5),
}

#: Families whose protocol includes the adversarial rows (the paper attacks MiniGrid only).
ADVERSARIAL_FAMILIES: frozenset[str] = frozenset({"LavaGap", "Dynamic-Obstacles", "LavaCrossing"})


def env_family(env_id: str) -> str:
    """The key of :data:`PAPER_UNIFORM_BOUNDS` that ``env_id`` belongs to."""
    matches = [family for family in PAPER_UNIFORM_BOUNDS if family.lower() in env_id.lower()]
    if len(matches) != 1:
        raise ValueError(
            f"env_id {env_id!r} is not one of the paper's environments; expected an id "
            f"containing one of {sorted(PAPER_UNIFORM_BOUNDS)}"
        )
    return matches[0]


def kernel_sizes(env_id: str) -> tuple[float, float]:
    """``(uniform bound b, Gaussian std)`` for ``env_id``: the paper's (Appendix C; on the
    continuous tasks the std of :data:`CONTINUOUS_GAUSSIAN_STD`), or :data:`TOY_KERNELS`' for a
    toy task."""
    if env_id in TOY_KERNELS:
        return TOY_KERNELS[env_id]
    family = env_family(env_id)
    return PAPER_UNIFORM_BOUNDS[family], CONTINUOUS_GAUSSIAN_STD.get(family, PAPER_GAUSSIAN_STD)


@dataclass(frozen=True)
class NoiseSizes:
    """The sizes of a run's noise kernels (a run config's ``noise`` section): the uniform bound
    ``b`` of T~^u / T1 and the standard deviation of T~^g / T2."""

    uniform_bound: float
    gaussian_std: float

    def as_dict(self) -> dict[str, float]:
        """The ``noise`` section as YAML holds it."""
        return {"uniform_bound": self.uniform_bound, "gaussian_std": self.gaussian_std}


def paper_noise(env_id: str) -> NoiseSizes:
    """The kernel sizes of ``env_id`` (:func:`kernel_sizes`)."""
    bound, std = kernel_sizes(env_id)
    return NoiseSizes(uniform_bound=bound, gaussian_std=std)


def sappo_attack_eps(env_id: str) -> float:
    """SA-PPO's attack radius on ``env_id``: the uniform-noise bound, "eps equal to the noise
    bound" (Appendix C).

    :raises ValueError: when ``env_id`` is not one of the paper's environments.
    """
    return PAPER_UNIFORM_BOUNDS[env_family(env_id)]


# ----------------------------------------------------------------------------------------------
# the conditions of the protocol (Section 6, Appendix C)
# ----------------------------------------------------------------------------------------------

ATTACK_PREFIX = "T_adv_"

#: table row labels of the conditions (Markdown, LaTeX)
CONDITION_LABELS: dict[str, tuple[str, str]] = {
    "clean": ("∅", r"$\emptyset$"),
    "T1": ("T1", r"$T_1$"),
    "T2": ("T2", r"$T_2$"),
}

#: the condition each training kernel T~ equals (T1 = T~^u, T2 = T~^g)
DESIGN_KERNEL_CONDITIONS: dict[str, str] = {"uniform": "T1", "gaussian": "T2"}


def attack_eps(name: str) -> float:
    """The radius of a ``T_adv_<eps>`` condition."""
    if not name.startswith(ATTACK_PREFIX):
        raise ValueError(f"condition {name!r} is not an attack (expected T_adv_<eps>)")
    text = name[len(ATTACK_PREFIX) :]
    try:
        eps = float(text)
    except ValueError:
        raise ValueError(f"condition {name!r}: {text!r} is not a number") from None
    if not eps > 0 or eps == float("inf"):
        raise ValueError(f"condition {name!r}: eps must be a finite number > 0, got {eps}")
    return eps


def condition_label(name: str, latex: bool = False) -> str:
    """The row label of a condition (``T_adv_2`` -> ``T_adv^2``)."""
    if name in CONDITION_LABELS:
        return CONDITION_LABELS[name][int(latex)]
    eps = attack_eps(name)
    return f"$T_{{adv}}^{{{eps:g}}}$" if latex else f"T_adv^{eps:g}"


def validate_conditions(conditions: Any) -> None:
    """Refuse unknown condition names (``clean``, ``T1``, ``T2`` or ``T_adv_<eps>``)."""
    if not isinstance(conditions, list) or not conditions:
        raise ValueError(f"protocol.conditions must be a non-empty list, got {conditions!r}")
    for name in conditions:
        if not isinstance(name, str) or (
            name not in CONDITION_LABELS and not name.startswith(ATTACK_PREFIX)
        ):
            raise ValueError(
                f"protocol.conditions: {name!r} is unknown; expected clean, T1, T2 or T_adv_<eps>"
            )
        if name.startswith(ATTACK_PREFIX):
            attack_eps(name)
    if len(set(conditions)) != len(conditions):
        raise ValueError(f"protocol.conditions has duplicates: {conditions!r}")


def paper_conditions(env_id: str, adversarial: bool | None = None) -> list[str]:
    """The paper's conditions for ``env_id``, in table order: clean, T1, T2 and, when
    ``adversarial`` (None: on MiniGrid, as in the paper), ``T_adv_0.5``, ``T_adv_1``, ``T_adv_2``."""
    family = None if env_id in TOY_KERNELS else env_family(env_id)
    names = ["clean", "T1", "T2"]
    if adversarial is None:
        adversarial = family in ADVERSARIAL_FAMILIES
    if adversarial:
        names += [f"{ATTACK_PREFIX}{eps:g}" for eps in PAPER_ADVERSARIAL_EPS]
    return names


def perturbation(name: str, noise: NoiseSizes, attack: Mapping[str, Any] | None = None) -> Any:
    """The :class:`~lrpg.disturbances.Perturbation` of a condition: ``clean`` -> None, ``T1`` ->
    ``UniformNoise(noise.uniform_bound)``, ``T2`` -> ``GaussianNoise(noise.gaussian_std)``,
    ``T_adv_<eps>`` -> ``KLAttack(eps, **attack)``. The one place a condition name becomes a
    disturbance."""
    from lrpg.disturbances import GaussianNoise, KLAttack, UniformNoise

    if name == "clean":
        return None
    if name == "T1":
        return UniformNoise(noise.uniform_bound)
    if name == "T2":
        return GaussianNoise(noise.gaussian_std)
    return KLAttack(attack_eps(name), **dict(attack or {}))


def design_kernel(env_id: str, kind: str = "uniform") -> Any:
    """The training kernel T~ for ``env_id``: ``"uniform"`` (T~^u) or ``"gaussian"`` (T~^g)."""
    noise = paper_noise(env_id)  # validates the id
    if kind not in DESIGN_KERNEL_CONDITIONS:
        raise ValueError(f"kind must be 'uniform' or 'gaussian', got {kind!r}")
    return perturbation(DESIGN_KERNEL_CONDITIONS[kind], noise)


def evaluation_protocol(
    env_id: str,
    adversarial: bool | None = None,
    attack_kwargs: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The paper's evaluation conditions for ``env_id``, in table order.

    Keys: ``"clean"`` (None), ``"T1"``, ``"T2"`` and, when ``adversarial``, ``"T_adv_0.5"``,
    ``"T_adv_1"``, ``"T_adv_2"`` (:class:`~lrpg.disturbances.KLAttack`, L2, SGLD).

    :param adversarial: include the attack rows; None follows the paper (MiniGrid only).
    :param attack_kwargs: extra arguments for :class:`KLAttack` (``norm``, ``steps``, ...).
    """
    noise = paper_noise(env_id)
    return {
        name: perturbation(name, noise, attack_kwargs)
        for name in paper_conditions(env_id, adversarial)
    }


# ----------------------------------------------------------------------------------------------
# methods and tables (Tables 1 and 4, Appendix C)
# ----------------------------------------------------------------------------------------------

#: the methods of the tables: (name, algorithm family, Markdown label, LaTeX label,
#: ``module:Class``, robustness kind of :data:`lrpg.experiments.methods.ROBUSTNESS_KINDS`)
PAPER_METHODS: tuple[tuple[str, str, str, str, str, str | None], ...] = (
    ("ppo", "ppo", "PPO", "PPO", "stable_baselines3:PPO", None),
    (
        "lr_ppo_ku",
        "ppo",
        "LR-PPO(K_T^u)",
        r"LR$_{\text{PPO}}$$(K^u_{T})$",
        "lrpg.algorithms.ppo:LRPPO",
        "KT_uniform",
    ),
    (
        "lr_ppo_kg",
        "ppo",
        "LR-PPO(K_T^g)",
        r"LR$_{\text{PPO}}$$(K^g_{T})$",
        "lrpg.algorithms.ppo:LRPPO",
        "KT_gaussian",
    ),
    ("a2c", "a2c", "A2C", "A2C", "stable_baselines3:A2C", None),
    (
        "lr_a2c_ku",
        "a2c",
        "LR-A2C(K_T^u)",
        r"LR$_{\text{A2C}}$$(K^u_{T})$",
        "lrpg.algorithms.a2c:LRA2C",
        "KT_uniform",
    ),
    (
        "lr_a2c_kg",
        "a2c",
        "LR-A2C(K_T^g)",
        r"LR$_{\text{A2C}}$$(K^g_{T})$",
        "lrpg.algorithms.a2c:LRA2C",
        "KT_gaussian",
    ),
    (
        "lr_a2c_kd",
        "a2c",
        "LR-A2C(K_D)",
        r"LR$_{\text{A2C}}$$(K_D)$",
        "lrpg.algorithms.a2c:LRA2C",
        "KD_uniform",
    ),
    ("sac", "sac", "SAC", "SAC", "stable_baselines3:SAC", None),
    (
        "lr_sac_ku",
        "sac",
        "LR-SAC(K_T^u)",
        r"LR$_{\text{SAC}}$ $(K^u_{T})$",
        "lrpg.algorithms.sac:LRSAC",
        "KT_uniform",
    ),
    (
        "lr_sac_kg",
        "sac",
        "LR-SAC(K_T^g)",
        r"LR$_{\text{SAC}}$ $(K^g_{T})$",
        "lrpg.algorithms.sac:LRSAC",
        "KT_gaussian",
    ),
)

#: SA-PPO's column (one per table; the best kappa per entry, Appendix C) and its labels
SA_PPO_COLUMN: str = "sa_ppo"
SA_PPO_LABELS: tuple[str, str] = ("SA-PPO", "SA-PPO")

#: column order of the tables, per family (the paper's order)
TABLE_COLUMNS: dict[str, tuple[str, ...]] = {
    "ppo": ("ppo", "lr_ppo_ku", "lr_ppo_kg", SA_PPO_COLUMN),
    "a2c": ("a2c", "lr_a2c_ku", "lr_a2c_kg", "lr_a2c_kd"),
    "sac": ("sac", "lr_sac_ku", "lr_sac_kg"),
}


@dataclass(frozen=True)
class TableLayout:
    """One of the paper's tables: which environments, conditions and method families."""

    name: str
    title: str
    envs: tuple[str, ...]
    conditions: tuple[str, ...]
    families: tuple[str, ...]


LAYOUTS: tuple[TableLayout, ...] = (
    TableLayout(
        "table1",
        "Table 1: reward of LRPG and baselines on discrete control tasks",
        MINIGRID_ENV_IDS,
        ("clean", "T1", "T2", "T_adv_2"),
        ("ppo", "a2c"),
    ),
    TableLayout(
        "adversarial",
        "Extended results (Appendix C.1): adversarial disturbances",
        MINIGRID_ENV_IDS,
        ("clean", "T1", "T2", "T_adv_0.5", "T_adv_1", "T_adv_2"),
        ("ppo", "a2c"),
    ),
    TableLayout(
        "table4",
        "Table 4: reward of LRPG and baselines on continuous control tasks",
        CONTINUOUS_ENV_IDS,
        ("clean", "T1", "T2"),
        ("ppo", "sac"),
    ),
)


# ----------------------------------------------------------------------------------------------
# the scores the paper reports (Appendix C.1's extended table, Table 4)
# ----------------------------------------------------------------------------------------------

PAPER_RESULTS_FILE = "paper_results.yaml"

#: half the last printed digit of the paper's entries (two decimals throughout): a reported 0.95
#: stands for any median in [0.945, 0.955]
PAPER_ROUNDING: float = 0.005


@dataclass(frozen=True)
class PaperScore:
    """One entry of the paper's tables: the median over its agents ± the std across them."""

    median: float
    std: float


@functools.cache
def paper_scores() -> dict[tuple[str, str, str], PaperScore]:
    """The paper's reported entries, ``(env_id, condition, column) -> PaperScore``: every
    MiniGrid entry of Appendix C.1's extended table (Table 1's entries are the same numbers)
    and every entry of Table 4, as transcribed in ``configs/paper_results.yaml``.

    :raises ValueError: when the file names an environment, condition or column the tables do
        not have, or an entry is not ``[median, std]`` with std >= 0 (a damaged install).
    """
    import yaml

    text = resources.files("lrpg.experiments").joinpath("configs", PAPER_RESULTS_FILE).read_text()
    columns = {column for family in TABLE_COLUMNS.values() for column in family}
    scores: dict[tuple[str, str, str], PaperScore] = {}
    for env_id, rows in yaml.safe_load(text).items():
        if env_id not in PAPER_ENV_IDS:
            raise ValueError(f"{PAPER_RESULTS_FILE}: {env_id!r} is not one of the paper's envs")
        for condition, entries in rows.items():
            validate_conditions([condition])
            for column, value in entries.items():
                if column not in columns:
                    raise ValueError(f"{PAPER_RESULTS_FILE}: unknown column {column!r}")
                if not (isinstance(value, list) and len(value) == 2 and float(value[1]) >= 0):
                    raise ValueError(
                        f"{PAPER_RESULTS_FILE}: {env_id} {condition} {column}: expected "
                        f"[median, std >= 0], got {value!r}"
                    )
                scores[(env_id, condition, column)] = PaperScore(float(value[0]), float(value[1]))
    return scores
