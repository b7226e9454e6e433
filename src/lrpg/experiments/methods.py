"""The methods of the paper's tables: name -> algorithm class and robustness settings.

The rows (names, families, labels, classes) and the table columns are the paper's facts, kept in
:mod:`lrpg.experiments.paper`; this module turns them into :class:`MethodSpec` objects.

=================  ======  =========================================================
name               family  what it trains
=================  ======  =========================================================
``ppo``            ppo     SB3 PPO (the vanilla baseline)
``lr_ppo_ku``      ppo     LR-PPO with K_T under the uniform kernel T~^u (eq. 6-7)
``lr_ppo_kg``      ppo     LR-PPO with K_T under the Gaussian kernel T~^g
``sa_ppo_k<k>``    ppo     SA-PPO with regulariser weight kappa = k (Appendix C:
                           kappa in {0.1, 1, 2}, best per table entry)
``a2c``            a2c     SB3 A2C with Adam
``lr_a2c_ku``      a2c     LR-A2C with K_T under T~^u
``lr_a2c_kg``      a2c     LR-A2C with K_T under T~^g
``lr_a2c_kd``      a2c     LR-A2C with K_D (Section 6) under T~^u
``sac``            sac     SB3 SAC
``lr_sac_ku``      sac     LR-SAC with K_T under T~^u
``lr_sac_kg``      sac     LR-SAC with K_T under T~^g
=================  ======  =========================================================

In a sweep, ``sa_ppo`` stands for one method per kappa of the preset; the report keeps the
best kappa per entry under one ``SA-PPO`` column, as the paper does.
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from lrpg._checks import NONNEGATIVE, check_number, matches_type
from lrpg.experiments.paper import (  # noqa: F401  (TABLE_COLUMNS: re-exported)
    DESIGN_KERNEL_CONDITIONS,
    PAPER_METHODS,
    SA_PPO_COLUMN,
    SA_PPO_LABELS,
    TABLE_COLUMNS,
    NoiseSizes,
    perturbation,
)

ALGO_FAMILIES: tuple[str, ...] = ("a2c", "ppo", "sac")

#: robustness objective kinds: name -> (objective class in lrpg.objectives, noise kernel)
ROBUSTNESS_KINDS: dict[str, tuple[str, str]] = {
    "KT_uniform": ("KT", "uniform"),
    "KT_gaussian": ("KT", "gaussian"),
    "KD_uniform": ("KD", "uniform"),
}

#: SA-PPO options (lrpg.algorithms.SAPPO's constructor arguments) and their types
SA_PPO_OPTION_TYPES: dict[str, tuple[type, ...]] = {
    "kappa": (int, float),
    "attack_eps": (int, float),
    "attack_steps": (int,),
    "attack_norm": (str,),
    "attack_method": (str,),
    "warmup_fraction": (int, float),
    "eps_ramp_fraction": (int, float),
    "sa_loss": (str,),
}

_SA_PPO = re.compile(r"^sa_ppo_k(?P<kappa>\d+(\.\d+)?)$")


@dataclass(frozen=True)
class MethodSpec:
    """One column of the paper's tables.

    :param name: the method's name in configs, run directories and the CLI.
    :param algo: the algorithm family (which ``configs/<algo>.yaml`` it reads).
    :param column: the table column it belongs to (kappa variants share ``sa_ppo``).
    :param label: the column header (Markdown); ``latex`` is the LaTeX one.
    :param algorithm: ``module:Class`` of the algorithm.
    :param robustness: a key of :data:`ROBUSTNESS_KINDS`, or None for no robustness term.
    :param kappa: SA-PPO's regulariser weight, or None.
    """

    name: str
    algo: str
    column: str
    label: str
    latex: str
    algorithm: str
    robustness: str | None = None
    kappa: float | None = None

    @property
    def base_name(self) -> str:
        """The name presets use for its options (``sa_ppo`` for every kappa)."""
        return self.column

    def algorithm_class(self) -> type:
        module_name, class_name = self.algorithm.split(":")
        return getattr(importlib.import_module(module_name), class_name)

    def default_options(self) -> dict[str, Any]:
        """Method options stored in the run config (the algorithm's own defaults otherwise)."""
        if self.robustness is not None and ROBUSTNESS_KINDS[self.robustness][0] == "KT":
            # the experiments follow the gradient direction of the authors' released code
            # (through pi(y)), which produced the paper's tables: see docs/algorithms.md
            # ("Which K_T gradient")
            return {"lexicographic": {}, "kt_gradient": "disturbed"}
        if self.robustness is not None:
            return {"lexicographic": {}}
        if self.kappa is not None:
            return {"kappa": self.kappa}
        return {}

    def validate_options(self, options: Mapping[str, Any]) -> None:
        """Refuse option keys this method does not take, and bad lexicographic settings."""
        allowed = set(self.default_options())
        if "kt_gradient" in allowed:
            allowed.add("kt_target")  # the option's old name, in configs written before the rename
        if self.kappa is not None:
            allowed |= set(SA_PPO_OPTION_TYPES)
            for key, types in SA_PPO_OPTION_TYPES.items():
                value = options.get(key)
                if key in options and not matches_type(value, types):
                    raise ValueError(
                        f"method_options.{key} of {self.name!r} must be "
                        f"{' or '.join(t.__name__ for t in types)}, got {value!r}"
                    )
        unknown = set(options) - allowed
        if unknown:
            raise ValueError(
                f"unknown method_options {sorted(unknown)} for method {self.name!r}; "
                f"expected a subset of {sorted(allowed)}"
            )
        if "lexicographic" in options:
            from lrpg.lexicographic import LexicographicConfig

            if not isinstance(options["lexicographic"], Mapping):
                raise ValueError(
                    f"method_options.lexicographic of {self.name!r} must be a mapping, "
                    f"got {options['lexicographic']!r}"
                )
            try:
                LexicographicConfig.from_value(dict(options["lexicographic"]))
            except (TypeError, ValueError) as error:
                raise ValueError(
                    f"method_options.lexicographic of {self.name!r}: {error}"
                ) from None
        if "kt_gradient" in options and options["kt_gradient"] not in ("clean", "disturbed"):
            raise ValueError(
                f"method_options.kt_gradient of {self.name!r} must be 'clean' (eq. 7, through "
                f"pi(x)) or 'disturbed' (the authors' code, through pi(y)), got {options['kt_gradient']!r}"
            )
        if "kt_target" in options:
            if options["kt_target"] not in _KT_TARGET_TO_GRADIENT:
                raise ValueError(
                    f"method_options.kt_target of {self.name!r} (the old name of kt_gradient) "
                    f"must be 'paper' or 'clean', got {options['kt_target']!r}"
                )
            if (
                options.get("kt_gradient", _KT_TARGET_TO_GRADIENT[options["kt_target"]])
                != (_KT_TARGET_TO_GRADIENT[options["kt_target"]])
            ):
                raise ValueError(
                    f"method_options of {self.name!r} set kt_target={options['kt_target']!r} and "
                    f"kt_gradient={options['kt_gradient']!r}, which disagree; set kt_gradient only"
                )
        if "kappa" in options:
            check_number(f"method_options.kappa of {self.name!r}", options["kappa"], NONNEGATIVE)

    def algorithm_kwargs(self, options: Mapping[str, Any], noise: NoiseSizes) -> dict[str, Any]:
        """Constructor arguments the method adds to SB3's (``robustness=``, ``kappa=`` ...)."""
        kwargs: dict[str, Any] = {}
        if self.robustness is not None:
            from lrpg import objectives

            objective_name, kernel = ROBUSTNESS_KINDS[self.robustness]
            design_kernel = perturbation(DESIGN_KERNEL_CONDITIONS[kernel], noise)
            objective_kwargs = {}
            if "kt_gradient" in options:
                objective_kwargs["gradient"] = options["kt_gradient"]
            elif "kt_target" in options:
                objective_kwargs["gradient"] = _KT_TARGET_TO_GRADIENT[options["kt_target"]]
            kwargs["robustness"] = getattr(objectives, objective_name)(
                design_kernel, **objective_kwargs
            )
            kwargs["lexicographic"] = dict(options.get("lexicographic", {}))
        if self.kappa is not None:
            kwargs.update({key: value for key, value in options.items()})
        return kwargs


#: ``kt_target`` (the option's old name) as the side that carries the gradient.
_KT_TARGET_TO_GRADIENT = {"paper": "clean", "clean": "disturbed"}


def _builtin_methods() -> dict[str, MethodSpec]:
    specs = [
        MethodSpec(name, algo, name, label, latex, algorithm, robustness)
        for name, algo, label, latex, algorithm, robustness in PAPER_METHODS
    ]
    return {spec.name: spec for spec in specs}


METHODS: dict[str, MethodSpec] = _builtin_methods()

COLUMN_LABELS: dict[str, tuple[str, str]] = {
    **{name: (spec.label, spec.latex) for name, spec in METHODS.items()},
    SA_PPO_COLUMN: SA_PPO_LABELS,
}


def get_method(name: str) -> MethodSpec:
    """The :class:`MethodSpec` of a method name (``sa_ppo_k<kappa>`` for any kappa)."""
    if name in METHODS:
        return METHODS[name]
    match = _SA_PPO.match(name) if isinstance(name, str) else None
    if match:
        kappa = float(match.group("kappa"))
        return MethodSpec(
            name,
            "ppo",
            "sa_ppo",
            f"SA-PPO(kappa={kappa:g})",
            f"SA-PPO($\\kappa={kappa:g}$)",
            "lrpg.algorithms.sappo:SAPPO",
            None,
            kappa,
        )
    if name == "sa_ppo":
        raise ValueError(
            "method 'sa_ppo' stands for every SA-PPO kappa of a sweep's preset; one run needs "
            "one kappa: sa_ppo_k<kappa>, e.g. sa_ppo_k1"
        )
    raise ValueError(
        f"method {name!r} is unknown; expected one of {list(METHODS)} or sa_ppo_k<kappa> (e.g. "
        "sa_ppo_k1, one SA-PPO kappa; a sweep also takes sa_ppo, every kappa of its preset)"
    )


def known_method_names() -> list[str]:
    """Method names accepted in a sweep (``sa_ppo`` expands to the preset's kappas)."""
    return [*METHODS, "sa_ppo"]
