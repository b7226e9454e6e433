"""The evaluation protocol of Section 6 and Appendix C.

Every agent is scored under the same conditions, ``n_episodes`` episodes each:

* ``clean``: the noiseless environment (the tables' empty-set row);
* ``T1``: the uniform kernel T~^u, ``x~ = x + xi``, ``||xi||_inf <= b`` (b per environment);
* ``T2``: the Gaussian kernel T~^g, ``xi ~ N(0, 0.5^2)``;
* ``T_adv_<eps>``: the KL attack T_adv^eps (Appendix C.1, "Extended Results"): SGLD ascent of
  ``D_KL(pi(x), pi(x~))`` over the L2 ball ``||x - x~||_2 <= eps``, eps in {0.5, 1, 2}
  (MiniGrid only, as in the paper).

Kernel sizes, the condition names and the default list of conditions come from
:mod:`lrpg.experiments.paper`.

Common random numbers: episode ``i`` of every agent and every condition starts from the same
environment seed (``protocol.episode_seed + i``) and the noise draws come from a generator
seeded with ``protocol.noise_seed``, so differences between agents come from the policies and
the perturbations, not the luck of the draw.

All conditions run side by side (:func:`lrpg.evaluation.evaluate_protocol`, ``protocol.n_envs``
environments per condition): clean, T1 and T2 give exactly the returns of
:func:`lrpg.evaluation.evaluate` with ``n_envs`` environments, and the attacks of different
radii share one batched call per step (one random stream, the same distribution).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from lrpg.experiments.paper import (  # noqa: F401  (the conditions' names, re-exported)
    ATTACK_PREFIX,
    CONDITION_LABELS,
    NoiseSizes,
    attack_eps,
    condition_label,
    paper_conditions,
    paper_noise,
    perturbation,
    validate_conditions,
)

if TYPE_CHECKING:
    from lrpg.experiments.run_config import RunConfig


@dataclass
class ProtocolConfig:
    """A run config's ``protocol`` section, typed: how its agent is evaluated.

    :param conditions: the condition names, in table order (:func:`paper_conditions`).
    :param n_episodes: episodes per condition; episode ``i`` starts from the seed
        ``episode_seed + i`` in every condition and for every agent.
    :param noise_seed: seed of the kernels' noise and the attacks' random starts.
    :param n_envs: environments per condition (at most ``n_episodes`` are used).
    :param deterministic: greedy actions (the paper's evaluation).
    :param attack_norm, attack_steps, attack_method: the KL attacks' ball, steps and method.
    :param curve_fraction, curve_episodes, curve_conditions: the robustness curves during
        training (:mod:`lrpg.experiments.curves`); None (absent from the YAML): the default.
    """

    conditions: list[str]
    n_episodes: int = 50
    episode_seed: int = 100_000
    noise_seed: int = 0
    n_envs: int = 10
    deterministic: bool = True
    attack_norm: str = "l2"
    attack_steps: int = 10
    attack_method: str = "sgld"
    curve_fraction: float | None = None
    curve_episodes: int | None = None
    curve_conditions: list[str] | None = None

    @classmethod
    def from_dict(cls, section: Mapping[str, Any]) -> ProtocolConfig:
        """The typed section of a validated ``protocol`` mapping."""
        values = copy.deepcopy(dict(section))
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        """The section as YAML holds it (curve settings left at their default are absent, as in
        configs written before the curves existed)."""
        section = asdict(self)
        for key in _OPTIONAL_KEYS:
            if section[key] is None:
                del section[key]
        return section

    @property
    def envs_per_condition(self) -> int:
        """How many environments each condition runs on: ``n_envs``, at most ``n_episodes``."""
        return int(min(self.n_envs, self.n_episodes))

    @property
    def attack(self) -> dict[str, Any]:
        """The KL attacks' settings as :class:`~lrpg.disturbances.KLAttack` arguments."""
        return {"norm": self.attack_norm, "steps": self.attack_steps, "method": self.attack_method}


#: the curve settings: absent from a YAML section unless set
_OPTIONAL_KEYS: tuple[str, ...] = ("curve_fraction", "curve_episodes", "curve_conditions")

#: the default protocol (the ``paper`` preset) as YAML; presets and ``--set protocol.KEY=V``
#: change it. ``conditions`` None: the paper's conditions for the environment (resolved into the
#: run config).
DEFAULT_PROTOCOL: dict[str, Any] = {
    **ProtocolConfig(conditions=[]).as_dict(),
    "conditions": None,
}

#: the YAML types of the ``protocol`` keys
PROTOCOL_TYPES: dict[str, tuple[type, ...]] = {
    "n_episodes": (int,),
    "episode_seed": (int,),
    "noise_seed": (int,),
    "n_envs": (int,),
    "deterministic": (bool,),
    "conditions": (list, type(None)),
    "attack_norm": (str,),
    "attack_steps": (int,),
    "attack_method": (str,),
    "curve_fraction": (int, float),
    "curve_episodes": (int,),
    "curve_conditions": (list,),
}


def build_perturbation(name: str, noise: NoiseSizes, protocol: ProtocolConfig) -> Any:
    """The :class:`~lrpg.disturbances.Perturbation` of a condition (None for ``clean``), with
    the attack settings of ``protocol`` (:func:`lrpg.experiments.paper.perturbation`)."""
    return perturbation(name, noise, protocol.attack)


def make_eval_env(
    config: RunConfig,
    run_path: str | os.PathLike[str],
    n_envs: int | None = None,
    trust: bool = False,
) -> Any:
    """The evaluation environment of a run: same wrappers, frozen VecNormalize statistics.

    The statistics are read from ``vecnormalize.npz`` (plain arrays). A run that holds only the
    older ``vecnormalize.pkl`` (a pickle: loading it runs code stored in it) is refused unless
    ``trust``.

    :param n_envs: number of environments (default: ``config.protocol.envs_per_condition``).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    from lrpg.envs import make_vec_env
    from lrpg.experiments.artifacts import UnsafeFileError, load_vecnormalize
    from lrpg.experiments.rundir import LEGACY_VECNORMALIZE_FILE, VECNORMALIZE_FILE

    protocol = config.protocol
    if n_envs is None:
        n_envs = protocol.envs_per_condition
    if not config.normalize:
        return make_vec_env(config.env_id, n_envs=n_envs, seed=protocol.episode_seed)
    stats, legacy = Path(run_path) / VECNORMALIZE_FILE, Path(run_path) / LEGACY_VECNORMALIZE_FILE
    if not stats.exists() and legacy.exists() and not trust:
        raise UnsafeFileError(
            f"{str(legacy)!r} is a pickle: loading it would run any code stored in it, so it is "
            f"refused (this run predates {VECNORMALIZE_FILE}). If you trust where the run "
            "directory came from, evaluate it with `lrpg evaluate DIR --trust`."
        )
    venv = make_vec_env(config.env_id, n_envs=n_envs, seed=protocol.episode_seed)
    try:
        if stats.exists() or not legacy.exists():
            return load_vecnormalize(stats, venv)
        normalizer = VecNormalize.load(str(legacy), venv)
    except BaseException:
        venv.close()
        raise
    normalizer.training = False
    normalizer.norm_reward = False
    return normalizer


def evaluate_agent(
    model: Any,
    config: RunConfig,
    run_path: str | os.PathLike[str],
    progress: bool = False,
    trust: bool = False,
) -> dict[str, Any]:
    """Score one trained agent under every condition of ``config.protocol``, side by side.

    ``trust`` lets :func:`make_eval_env` read a legacy ``vecnormalize.pkl``.

    :returns: ``{"conditions": {name: {"returns": [...], "lengths": [...]}}, "run": {...},
        "protocol": {...}, "noise": {...}}``: per-episode values, JSON-serialisable.
    """
    from lrpg.evaluation import evaluate_protocol

    protocol = config.protocol
    validate_conditions(protocol.conditions)
    perturbations = {
        name: build_perturbation(name, config.noise, protocol) for name in protocol.conditions
    }
    outcomes = evaluate_protocol(
        model,
        lambda n_envs: make_eval_env(config, run_path, n_envs=n_envs, trust=trust),
        perturbations,
        n_episodes=protocol.n_episodes,
        seed=protocol.episode_seed,
        deterministic=protocol.deterministic,
        envs_per_condition=protocol.envs_per_condition,
        perturbation_seed=protocol.noise_seed,
        progress_bar=progress,
    )
    results = {
        name: {
            "returns": [float(r) for r in outcome.returns],
            "lengths": [int(n) for n in outcome.lengths],
        }
        for name, outcome in outcomes.items()
    }
    return {
        "run": config.identity(),
        "protocol": protocol.as_dict(),
        "noise": config.noise.as_dict(),
        "conditions": results,
    }
