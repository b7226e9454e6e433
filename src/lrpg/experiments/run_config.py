"""The run config, typed: what one run trains and how it is evaluated.

A run config is written to and read from a run directory's ``config.yaml`` as plain YAML
(:meth:`RunConfig.as_dict` / :meth:`RunConfig.from_dict`); inside the library it is a
:class:`RunConfig`. The YAML layout::

    {"method": "lr_ppo_ku", "algo": "ppo", "env_id": "MiniGrid-LavaGapS6-v0", "seed": 0,
     "preset": "quick", "hyperparams": {...}, "method_options": {...}, "noise": {...},
     "protocol": {...}, "lrpg_version": "..."}

``hyperparams`` stays a mapping: its keys are SB3's constructor arguments for the family
(checked against the class's signature, :mod:`lrpg.experiments.sb3_arguments`) and the run's
own settings, read through the properties below. ``method_options`` is the method's own
mapping (checked by :meth:`lrpg.experiments.methods.MethodSpec.validate_options`). ``noise``
and ``protocol`` are typed (:class:`~lrpg.experiments.paper.NoiseSizes`,
:class:`~lrpg.experiments.protocol.ProtocolConfig`).

Configs are built by :func:`lrpg.experiments.config.resolve_run_config` (tables, preset,
overrides) and validated on the way in: :meth:`RunConfig.from_dict` refuses what
:func:`~lrpg.experiments.config.validate_run_config` refuses.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from lrpg.experiments.paper import NoiseSizes
from lrpg.experiments.protocol import ProtocolConfig

#: the keys of a run's identity (``evaluation.json``'s ``run`` record)
IDENTITY_KEYS: tuple[str, ...] = ("method", "algo", "env_id", "seed", "preset")


@dataclass
class RunConfig:
    """One run: the method on an environment with a seed, its hyperparameters, the method's
    options, the noise kernels' sizes and the evaluation protocol."""

    method: str
    algo: str
    env_id: str
    seed: int
    preset: str
    hyperparams: dict[str, Any]
    method_options: dict[str, Any]
    noise: NoiseSizes
    protocol: ProtocolConfig
    #: the lrpg version that resolved the config (None in configs written before it was kept)
    lrpg_version: str | None = field(default=None)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        """The typed config of a YAML mapping, validated first (``ValueError`` naming the first
        problem; see :func:`lrpg.experiments.config.validate_run_config`)."""
        from lrpg.experiments.config import validate_run_config

        validate_run_config(data)
        data = copy.deepcopy(dict(data))
        return cls(
            method=data["method"],
            algo=data["algo"],
            env_id=data["env_id"],
            seed=data["seed"],
            preset=data["preset"],
            hyperparams=data["hyperparams"],
            method_options=data["method_options"],
            noise=NoiseSizes(**data["noise"]),
            protocol=ProtocolConfig.from_dict(data["protocol"]),
            lrpg_version=data.get("lrpg_version"),
        )

    def as_dict(self) -> dict[str, Any]:
        """The YAML mapping of ``config.yaml`` (a deep copy; ``lrpg_version`` only when known)."""
        data: dict[str, Any] = (
            {} if self.lrpg_version is None else {"lrpg_version": self.lrpg_version}
        )
        data.update(
            {
                **self.identity(),
                "hyperparams": copy.deepcopy(self.hyperparams),
                "method_options": copy.deepcopy(self.method_options),
                "noise": self.noise.as_dict(),
                "protocol": self.protocol.as_dict(),
            }
        )
        return data

    def identity(self) -> dict[str, Any]:
        """Method, family, environment, seed and preset: which run this is."""
        return {key: getattr(self, key) for key in IDENTITY_KEYS}

    def validate(self) -> None:
        """Check the config again after it was changed in place (``ValueError``)."""
        from lrpg.experiments.config import validate_run_config

        validate_run_config(self.as_dict())

    def copy(self) -> RunConfig:
        """A deep copy (changing its mappings leaves this config alone)."""
        return replace(
            self,
            hyperparams=copy.deepcopy(self.hyperparams),
            method_options=copy.deepcopy(self.method_options),
            protocol=ProtocolConfig.from_dict(self.protocol.as_dict()),
        )

    # the run's own settings in ``hyperparams`` -----------------------------------------------
    @property
    def n_timesteps(self) -> int:
        """Environment steps the run trains for."""
        return int(self.hyperparams["n_timesteps"])

    @property
    def n_envs(self) -> int:
        """Parallel training environments (1 unless set)."""
        return int(self.hyperparams.get("n_envs", 1))

    @property
    def normalize(self) -> bool | dict[str, Any]:
        """VecNormalize: False, True, or its keyword arguments."""
        return self.hyperparams.get("normalize", False)  # type: ignore[no-any-return]

    @property
    def reward_scale(self) -> float:
        """What the training rewards are multiplied by (1.0 unless set;
        :class:`lrpg.envs.ScaledReward`): evaluation and learning curves stay in task units."""
        return float(self.hyperparams.get("reward_scale", 1.0))

    @property
    def device(self) -> str:
        """The torch device the run trains on (``cpu`` unless set)."""
        return str(self.hyperparams.get("device", "cpu"))

    @property
    def trainer(self) -> str:
        """``sb3`` (the SB3 classes) or ``jax`` (:mod:`lrpg.experiments.jax_trainer`)."""
        return str(self.hyperparams.get("trainer", "sb3"))

    @property
    def policy(self) -> str:
        """SB3's policy name (``MlpPolicy`` unless set)."""
        return str(self.hyperparams.get("policy", "MlpPolicy"))


def as_run_config(config: RunConfig | Mapping[str, Any]) -> RunConfig:
    """``config`` as a :class:`RunConfig`: a mapping (a ``config.yaml`` read back) is validated
    and typed, a :class:`RunConfig` is returned as it is."""
    return config if isinstance(config, RunConfig) else RunConfig.from_dict(config)


__all__ = ["IDENTITY_KEYS", "RunConfig", "as_run_config"]
