"""The paper's disturbance settings per environment (Appendix C).

Design kernels used in training (T~^u, T~^g) and the evaluation protocol (T1 = T~^u, T2 = T~^g,
and for the MiniGrid environments T_adv^eps with eps in {0.5, 1, 2}, Table 4). Environment ids
are matched by family, so ``"MiniGrid-LavaGapS6-v0"`` and ``"LunarLanderContinuous"`` both work.
"""

from __future__ import annotations

from typing import Any

from lrpg.disturbances.attacks import KLAttack
from lrpg.disturbances.base import Perturbation
from lrpg.disturbances.noise import GaussianNoise, UniformNoise

#: Linf bound b of the uniform kernel T~^u per environment family (Appendix C).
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

#: Radii of the KL attack T_adv^eps (Appendix C, Table 4; L2 ball).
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


def design_kernel(env_id: str, kind: str = "uniform") -> Perturbation:
    """The training kernel T~ for ``env_id``: ``"uniform"`` (T~^u) or ``"gaussian"`` (T~^g)."""
    bound, std = kernel_sizes(env_id)  # validates the id
    if kind == "uniform":
        return UniformNoise(bound)
    if kind == "gaussian":
        return GaussianNoise(std)
    raise ValueError(f"kind must be 'uniform' or 'gaussian', got {kind!r}")


def evaluation_protocol(
    env_id: str,
    adversarial: bool | None = None,
    attack_kwargs: dict[str, Any] | None = None,
) -> dict[str, Perturbation | None]:
    """The paper's evaluation conditions for ``env_id``, in table order.

    Keys: ``"clean"`` (None), ``"T1"``, ``"T2"`` and, when ``adversarial``, ``"T_adv_0.5"``,
    ``"T_adv_1"``, ``"T_adv_2"`` (:class:`KLAttack`, L2, SGLD).

    :param adversarial: include the attack rows; None follows the paper (MiniGrid only).
    :param attack_kwargs: extra arguments for :class:`KLAttack` (``norm``, ``steps``, ...).
    """
    family = None if env_id in TOY_KERNELS else env_family(env_id)
    protocol: dict[str, Perturbation | None] = {
        "clean": None,
        "T1": design_kernel(env_id, "uniform"),
        "T2": design_kernel(env_id, "gaussian"),
    }
    if adversarial is None:
        adversarial = family in ADVERSARIAL_FAMILIES
    if adversarial:
        for eps in PAPER_ADVERSARIAL_EPS:
            protocol[f"T_adv_{eps:g}"] = KLAttack(eps, **(attack_kwargs or {}))
    return protocol
