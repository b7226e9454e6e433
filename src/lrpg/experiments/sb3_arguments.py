"""Which hyperparameters a run config may give each algorithm, read from the SB3 classes.

A run's ``hyperparams`` are the keyword arguments of the SB3 constructor (``PPO``, ``A2C``,
``SAC``) plus a few keys that configure the run itself (:data:`RUN_KEYS`). The accepted names
and their YAML types are derived here from the constructors' signatures and annotations, so a
new SB3 argument is accepted without editing a table, and a key SB3 does not take is refused
before anything is built.

A config holds plain YAML data, so an annotation is read as the YAML values it admits:
``int`` -> integers, ``float`` -> numbers, ``bool``, ``str``, ``dict[...]`` -> mappings,
``tuple[...]`` -> lists, ``None``. Two kinds of Python object have a plain-data form:

* a schedule (``Callable[[float], float]``, e.g. ``learning_rate``) may be written
  ``"lin_<x>"``, rl-baselines3-zoo's notation for a value decaying linearly from ``x`` at the
  start to 0 at the end (:func:`build_schedule`);
* ``action_noise`` (an ``ActionNoise``) may be written ``{"type": "normal" |
  "ornstein-uhlenbeck", "sigma": s}``, the zoo's ``noise_type`` / ``noise_std``
  (:func:`build_action_noise`).

Arguments whose only values are other Python objects (``rollout_buffer_class``,
``replay_buffer_class``) cannot be given in a config and are refused with that reason;
``env``, ``seed``, ``verbose``, ``tensorboard_log`` and ``device`` are set by the run.
"""

from __future__ import annotations

import collections.abc
import inspect
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any

#: hyperparameters that configure the run, not the SB3 constructor: name -> YAML types
RUN_KEYS: dict[str, tuple[type, ...]] = {
    "n_envs": (int,),
    "n_timesteps": (int,),
    "normalize": (bool, dict),  # VecNormalize: True, or its keyword arguments
    "reward_scale": (int, float),  # training rewards times this (lrpg.envs.ScaledReward)
    "device": (str,),  # set by --device; validated by the run config
    "checkpoint_fraction": (int, float),
    "trainer": (str,),  # sb3 (absent) or jax: lrpg.experiments.jax_trainer
}

#: constructor arguments the run sets itself (never from ``hyperparams``)
SET_BY_THE_RUN: frozenset[str] = frozenset(
    {"self", "env", "seed", "verbose", "tensorboard_log", "device", "_init_setup_model"}
)

#: the zoo's notation for a linear schedule: ``lin_<initial value>``
LINEAR_SCHEDULE = re.compile(r"lin_([0-9.]+(?:[eE][-+]?[0-9]+)?)")

#: ``action_noise`` in a config: the noise type -> the SB3 class name
ACTION_NOISE_TYPES: dict[str, str] = {
    "normal": "NormalActionNoise",
    "ornstein-uhlenbeck": "OrnsteinUhlenbeckActionNoise",
}

_NUMBER = (int, float)


@dataclass(frozen=True)
class Argument:
    """One constructor argument as a config sees it.

    :param types: the YAML value types it admits (empty: only Python objects, not settable).
    :param annotation: SB3's annotation, for messages.
    :param schedule: it takes a schedule (``"lin_<x>"`` in a config).
    """

    types: tuple[type, ...]
    annotation: str
    schedule: bool = False


def _annotation_text(annotation: Any) -> str:
    text = str(annotation).replace("<class '", "").replace("'>", "")
    return re.sub(r"\b(?:[A-Za-z_]\w*\.)+(\w+)", r"\1", text)


def _union_members(annotation: Any) -> tuple[Any, ...]:
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return typing.get_args(annotation)
    return (annotation,)


def _argument(name: str, annotation: Any) -> Argument:
    """How a config may give an annotated constructor argument (see the module docstring)."""
    text = _annotation_text(annotation)
    if name == "action_noise":
        return Argument((dict, type(None)), text)
    accepted: list[type] = []
    schedule = False
    for part in _union_members(annotation):
        origin = typing.get_origin(part) or part
        if part is type(None):
            found: tuple[type, ...] = (type(None),)
        elif part is bool:
            found = (bool,)
        elif part is int:
            found = (int,)
        elif part is float:
            found = _NUMBER
        elif part is str:
            found = (str,)
        elif origin in (dict, collections.abc.Mapping):
            found = (dict,)
        elif origin in (tuple, list, collections.abc.Sequence):
            found = (list,)
        elif origin is collections.abc.Callable:
            found, schedule = (str,), True  # a schedule: "lin_<x>"
        else:
            found = ()  # a class, a type, a torch.device: not plain data
        accepted.extend(t for t in found if t not in accepted)
    return Argument(tuple(accepted), text, schedule)


def _algorithm_class(algo: str) -> type:
    import stable_baselines3

    classes = {"ppo": stable_baselines3.PPO, "a2c": stable_baselines3.A2C}
    classes["sac"] = stable_baselines3.SAC
    return classes[algo]


@cache
def constructor_arguments(algo: str) -> dict[str, Argument]:
    """The arguments of SB3's constructor for ``algo`` that a config may name (those the run
    sets itself left out), read from its signature."""
    parameters = inspect.signature(_algorithm_class(algo).__init__).parameters
    return {
        name: _argument(name, parameter.annotation)
        for name, parameter in parameters.items()
        if name not in SET_BY_THE_RUN
    }


def accepted_hyperparams(algo: str) -> dict[str, tuple[type, ...]]:
    """Every key a run's ``hyperparams`` may hold for ``algo``: name -> its YAML types."""
    settable = {k: a.types for k, a in constructor_arguments(algo).items() if a.types}
    return {**settable, **RUN_KEYS}


def check_hyperparam_types(hyperparams: Mapping[str, Any], algo: str, where: str) -> None:
    """Refuse keys ``algo``'s constructor does not take, values of the wrong YAML type and
    malformed schedules or action noise, naming the key (``ValueError``)."""
    from lrpg._checks import matches_type

    arguments = constructor_arguments(algo)
    accepted = accepted_hyperparams(algo)
    for key, value in hyperparams.items():
        if key in arguments and value is not None and arguments[key].types in ((), (type(None),)):
            raise ValueError(
                f"{where}: {key!r} takes a Python object ({arguments[key].annotation}); a run "
                "config holds plain data, so it cannot be set there"
            )
        if key not in accepted:
            raise ValueError(
                f"unknown key {key!r} in {where}: neither an argument of SB3's "
                f"{_algorithm_class(algo).__name__} nor a run setting; expected one of "
                f"{sorted(accepted)}"
            )
        if not matches_type(value, accepted[key]):
            names = " or ".join("null" if t is type(None) else t.__name__ for t in accepted[key])
            raise ValueError(
                f"{where}: {key!r} must be {names}, got {value!r} ({type(value).__name__})"
            )
        if isinstance(value, str) and key in arguments and arguments[key].schedule:
            parse_schedule(value, f"{where}: {key!r}")
        if key == "action_noise" and value is not None:
            _check_action_noise(value, f"{where}: 'action_noise'")


def schedule_arguments(algo: str) -> tuple[str, ...]:
    """The constructor arguments of ``algo`` that take a schedule (``"lin_<x>"`` in a config)."""
    return tuple(key for key, argument in constructor_arguments(algo).items() if argument.schedule)


def parse_schedule(text: str, where: str) -> float:
    """The initial value of a ``"lin_<x>"`` schedule (``ValueError`` naming ``where``)."""
    match = LINEAR_SCHEDULE.fullmatch(text)
    if match is None:
        hint = ""
        try:
            float(text)
            hint = f" (YAML reads {text} as a string: write it with a dot, e.g. 1.0e-3)"
        except ValueError:
            pass
        raise ValueError(
            f"{where} must be a number or a linear schedule 'lin_<initial value>' "
            f"(e.g. 'lin_7.3e-4'), got {text!r}{hint}"
        )
    try:
        value = float(match.group(1))
    except ValueError:
        raise ValueError(f"{where}: {text!r} has no number after 'lin_'") from None
    if not value > 0 or value == float("inf"):
        raise ValueError(f"{where}: the initial value of {text!r} must be a finite number > 0")
    return value


def build_schedule(text: str) -> Any:
    """SB3's schedule for ``"lin_<x>"``: ``x`` at the start of training, 0 at the end, linear in
    between (the zoo's ``linear_schedule``: ``progress_remaining * x``)."""
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(start=parse_schedule(text, "schedule"), end=0.0, end_fraction=1.0)


def _check_action_noise(value: Any, where: str) -> None:
    from lrpg._checks import is_number

    if not isinstance(value, Mapping) or set(value) != {"type", "sigma"}:
        raise ValueError(
            f"{where} must be a mapping {{type: normal|ornstein-uhlenbeck, sigma: <number>}}, "
            f"got {value!r}"
        )
    if value["type"] not in ACTION_NOISE_TYPES:
        raise ValueError(
            f"{where}: 'type' must be one of {list(ACTION_NOISE_TYPES)}, got {value['type']!r}"
        )
    sigma = value["sigma"]
    if not is_number(sigma) or not 0 < sigma < float("inf"):
        raise ValueError(f"{where}: 'sigma' must be a finite number > 0, got {sigma!r}")


def build_action_noise(value: Mapping[str, Any], n_actions: int) -> Any:
    """The SB3 ``ActionNoise`` of a config's ``action_noise`` on an action space of
    ``n_actions`` dimensions: mean 0, standard deviation ``sigma`` in every dimension (the zoo's
    ``noise_std``)."""
    import numpy as np
    from stable_baselines3.common import noise

    _check_action_noise(value, "action_noise")
    cls = getattr(noise, ACTION_NOISE_TYPES[value["type"]])
    return cls(mean=np.zeros(n_actions), sigma=float(value["sigma"]) * np.ones(n_actions))


def constructor_kwargs(
    hyperparams: Mapping[str, Any], algo: str, action_space: Any
) -> dict[str, Any]:
    """The SB3 keyword arguments of ``hyperparams`` (run keys dropped, ``"lin_<x>"`` schedules
    and ``action_noise`` built; ``policy_kwargs`` is left to the caller)."""
    import numpy as np

    schedules = set(schedule_arguments(algo))
    kwargs: dict[str, Any] = {}
    for key, value in hyperparams.items():
        if key in RUN_KEYS:
            continue
        if key in schedules and isinstance(value, str):
            value = build_schedule(value)
        elif key == "action_noise" and value is not None:
            value = build_action_noise(value, int(np.prod(action_space.shape)))
        kwargs[key] = value
    return kwargs


__all__ = [
    "RUN_KEYS",
    "Argument",
    "accepted_hyperparams",
    "build_action_noise",
    "build_schedule",
    "check_hyperparam_types",
    "constructor_arguments",
    "constructor_kwargs",
    "parse_schedule",
    "schedule_arguments",
]
