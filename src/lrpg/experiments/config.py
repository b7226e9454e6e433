"""Experiment configuration: the paper's tables, presets, overrides and strict validation.

A *run config* fully describes one run: a :class:`~lrpg.experiments.run_config.RunConfig`,
written to ``config.yaml`` as the plain mapping::

    {"method": "lr_ppo_ku", "algo": "ppo", "env_id": "MiniGrid-LavaGapS6-v0", "seed": 0,
     "preset": "quick", "hyperparams": {...}, "method_options": {...}, "noise": {...},
     "protocol": {...}}

``hyperparams`` starts from the per-environment entry of ``configs/<algo>.yaml`` (the paper's
Tables 3 and 6 and the continuous-control tables, exactly), then the preset's overrides
(``configs/presets.yaml``), then the user's ``--set`` overrides. Every key and type is checked:
an unknown key, a wrong type or an unknown environment or method is refused with a message that
names it, before anything is written to disk.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping, Sequence
from functools import cache
from importlib import resources
from typing import Any

import yaml

from lrpg._checks import FINITE, NONNEGATIVE, POSITIVE, Bounds, is_number, matches_type
from lrpg.experiments.methods import ALGO_FAMILIES, get_method, known_method_names
from lrpg.experiments.protocol import (
    DEFAULT_PROTOCOL,
    PROTOCOL_TYPES,
    paper_conditions,
    paper_noise,
    validate_conditions,
)
from lrpg.experiments.run_config import RunConfig
from lrpg.experiments.sb3_arguments import check_hyperparam_types

#: the sections of a run config a ``--set`` override may target (bare keys mean hyperparams)
OVERRIDE_SECTIONS: tuple[str, ...] = ("hyperparams", "protocol", "noise", "method_options")

_NUMBER = (int, float)

#: keys of ``hyperparams.policy_kwargs``: name -> accepted types
POLICY_KWARGS_TYPES: dict[str, tuple[type, ...]] = {
    "net_arch": (list, dict),
    "activation_fn": (str,),
    "features_extractor_class": (str,),
    "features_extractor_kwargs": (dict,),
    "optimizer_class": (str,),
    "optimizer_kwargs": (dict,),
    "ortho_init": (bool,),
    "log_std_init": _NUMBER,
    "share_features_extractor": (bool,),
    "n_critics": (int,),
}

#: keys of the ``noise`` section (the design/evaluation kernels' sizes, Appendix C)
NOISE_TYPES: dict[str, tuple[type, ...]] = {
    "uniform_bound": _NUMBER,
    "gaussian_std": _NUMBER,
}

#: keys of a preset in ``configs/presets.yaml``
PRESET_TYPES: dict[str, tuple[type, ...]] = {
    "description": (str,),
    "methods": (list,),
    "envs": (list,),
    "seeds": (list,),
    "sa_ppo_kappas": (list,),
    "protocol": (dict,),
    "hyperparams": (dict,),
    "method_options": (dict,),
    "groups": (list,),
}


# ----------------------------------------------------------------------------------------------
# loading
# ----------------------------------------------------------------------------------------------
@cache
def _load_yaml_resource(name: str) -> dict[str, Any]:
    text = resources.files("lrpg.experiments").joinpath("configs", name).read_text()
    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise ValueError(f"configs/{name} must hold a mapping, got {type(data).__name__}")
    return data


def algo_table(algo: str) -> dict[str, Any]:
    """The per-environment hyperparameters of ``configs/<algo>.yaml`` (a deep copy)."""
    if algo not in ALGO_FAMILIES:
        raise ValueError(
            f"algo={algo!r} is not an algorithm family; expected one of {ALGO_FAMILIES}"
        )
    return copy.deepcopy(_load_yaml_resource(f"{algo}.yaml"))


def presets() -> dict[str, Any]:
    """All presets of ``configs/presets.yaml`` (a deep copy), validated."""
    data = copy.deepcopy(_load_yaml_resource("presets.yaml"))
    for name, preset in data.items():
        _check_section(preset, PRESET_TYPES, f"preset {name!r}")
    return data


def get_preset(name: str) -> dict[str, Any]:
    """One preset by name (``paper`` or ``quick``)."""
    available = presets()
    if name not in available:
        raise ValueError(f"preset={name!r} is unknown; expected one of {sorted(available)}")
    return available[name]


# ----------------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------------
def _type_names(types: tuple[type, ...]) -> str:
    return " or ".join("null" if t is type(None) else t.__name__ for t in types)


def _check_value(value: Any, types: tuple[type, ...], where: str) -> None:
    if not matches_type(value, types):
        raise ValueError(
            f"{where} must be {_type_names(types)}, got {value!r} ({type(value).__name__})"
        )


def _check_section(
    section: Mapping[str, Any], types: Mapping[str, tuple[type, ...]], where: str
) -> None:
    if not isinstance(section, Mapping):
        raise ValueError(f"{where} must be a mapping, got {section!r}")
    for key, value in section.items():
        if key not in types:
            raise ValueError(f"unknown key {key!r} in {where}; expected one of {sorted(types)}")
        _check_value(value, types[key], f"{where}: {key!r}")


def validate_hyperparams(hyperparams: Mapping[str, Any], algo: str, where: str) -> None:
    """Refuse unknown hyperparameters and wrong types (``ValueError`` naming the key): the keys
    are SB3's constructor arguments for ``algo`` and the run's own settings
    (:mod:`lrpg.experiments.sb3_arguments`)."""
    if not isinstance(hyperparams, Mapping):
        raise ValueError(f"{where} must be a mapping, got {hyperparams!r}")
    check_hyperparam_types(hyperparams, algo, where)
    if "policy_kwargs" in hyperparams:
        _check_section(hyperparams["policy_kwargs"], POLICY_KWARGS_TYPES, f"{where}: policy_kwargs")
    for key in ("n_envs", "n_timesteps", "n_steps", "batch_size", "n_epochs"):
        if key in hyperparams and hyperparams[key] < 1:
            raise ValueError(f"{where}: {key!r} must be >= 1, got {hyperparams[key]!r}")


def validate_run_config(config: RunConfig | Mapping[str, Any]) -> None:
    """Check a resolved run config, typed or as YAML: names, keys, types and ranges
    (``ValueError`` on the first problem)."""
    if isinstance(config, RunConfig):
        config = config.as_dict()
    expected = {"method", "algo", "env_id", "seed", "preset", "hyperparams"}
    expected |= {"method_options", "noise", "protocol"}
    missing = expected - set(config)
    unknown = set(config) - expected - {"lrpg_version"}
    if missing or unknown:
        raise ValueError(
            f"run config keys: missing {sorted(missing)}, unknown {sorted(unknown)}; "
            f"expected {sorted(expected)}"
        )
    spec = get_method(config["method"])
    if spec.algo != config["algo"]:
        raise ValueError(
            f"method {config['method']!r} is a {spec.algo} method, not {config['algo']!r}"
        )
    _check_value(config["seed"], (int,), "seed")
    where = f"hyperparams of {config['algo']} on {config['env_id']}"
    validate_hyperparams(config["hyperparams"], config["algo"], where)
    _check_section(config["noise"], NOISE_TYPES, "noise")
    missing_noise = sorted(set(NOISE_TYPES) - set(config["noise"]))
    if missing_noise:
        raise ValueError(f"noise: missing {missing_noise}; expected {sorted(NOISE_TYPES)}")
    _check_section(config["protocol"], PROTOCOL_TYPES, "protocol")
    validate_conditions(config["protocol"]["conditions"])
    spec.validate_options(config["method_options"])
    validate_ranges(config)


# ----------------------------------------------------------------------------------------------
# ranges: every value SB3, torch or the protocol would refuse later, refused here by name
# ----------------------------------------------------------------------------------------------
#: seeds (numpy's, SB3's) are 32-bit: the run's seed and every environment seed derived from it
SEED_LIMIT = 2**32

#: most parallel environments a run may ask for (each is a separate simulator in this process)
MAX_N_ENVS = 1024

#: the largest run seed: environment i of a run is seeded ``seed + i``, a 32-bit seed
MAX_SEED = SEED_LIMIT - 1 - MAX_N_ENVS

#: the policy names SB3's PPO, A2C and SAC accept
POLICY_NAMES: tuple[str, ...] = ("MlpPolicy", "CnnPolicy", "MultiInputPolicy")


def _in(low: float, high: float) -> Bounds:
    return Bounds(low=low, high=high)


_POSITIVE = POSITIVE
_NONNEGATIVE = NONNEGATIVE
_AT_LEAST_1 = Bounds(low=1, integer=True)


class _GradientSteps(Bounds):
    """SAC's ``gradient_steps``: an integer >= 1, or -1."""

    def __str__(self) -> str:
        return "an integer >= 1, or -1 (one per environment step)"

    def contains(self, value: float) -> bool:
        return value == -1 or super().contains(value)


#: hyperparameter -> (the allowed range in words, the check); None values (where the type
#: allows them) are not checked, nor are strings (SAC's "auto" settings are checked below)
HYPERPARAM_RANGES: dict[str, Bounds] = {
    "learning_rate": _POSITIVE,
    "gamma": _in(0, 1),
    "gae_lambda": _in(0, 1),
    "clip_range": _POSITIVE,
    "clip_range_vf": _POSITIVE,
    "ent_coef": _NONNEGATIVE,
    "vf_coef": _NONNEGATIVE,
    "max_grad_norm": _POSITIVE,
    "target_kl": _POSITIVE,
    "rms_prop_eps": _POSITIVE,
    "tau": Bounds(low=0, high=1, low_open=True),
    "n_envs": Bounds(low=1, high=MAX_N_ENVS, integer=True),
    "n_timesteps": _AT_LEAST_1,
    "n_steps": _AT_LEAST_1,
    "batch_size": _AT_LEAST_1,
    "n_epochs": _AT_LEAST_1,
    "stats_window_size": _AT_LEAST_1,
    "buffer_size": _AT_LEAST_1,
    "target_update_interval": _AT_LEAST_1,
    "learning_starts": Bounds(low=0, integer=True),
    "gradient_steps": _GradientSteps(low=1, integer=True),
    "sde_sample_freq": Bounds(low=-1, integer=True),
    # a checkpoint at least every this fraction of the run's steps; 0: none
    "checkpoint_fraction": _in(0, 1),
    "reward_scale": _POSITIVE,
}

#: devices a run may name (the experiments train on one torch device)
DEVICE_PATTERN = r"cpu|auto|cuda(:\d+)?|mps"


def _check_range(value: Any, allowed: Bounds, where: str) -> None:
    if not is_number(value):
        return  # types are checked elsewhere
    if not allowed.contains(value):
        raise ValueError(f"{where} must be {allowed}, got {value!r}")


def _check_layers(value: Any, where: str) -> None:
    if not isinstance(value, list) or not all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value
    ):
        raise ValueError(f"{where} must be a list of layer widths (integers >= 1), got {value!r}")


def validate_ranges(config: Mapping[str, Any]) -> None:
    """Refuse values outside what SB3, torch and the protocol accept, naming the key and the
    allowed range (the types are already checked)."""
    import re

    seed = config["seed"]
    hyperparams = config["hyperparams"]
    where = f"hyperparams of {config['algo']} on {config['env_id']}"
    for key, allowed in HYPERPARAM_RANGES.items():
        if key in hyperparams:
            _check_range(hyperparams[key], allowed, f"{where}: {key!r}")
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(
            f"seed must be an integer in [0, {MAX_SEED}] (the environments get the 32-bit "
            f"seeds seed + i), got {seed!r}"
        )
    if hyperparams.get("policy", "MlpPolicy") not in POLICY_NAMES:
        raise ValueError(
            f"{where}: 'policy' must be one of {list(POLICY_NAMES)}, got {hyperparams['policy']!r}"
        )
    device = hyperparams.get("device", "cpu")
    if not re.fullmatch(DEVICE_PATTERN, device):
        raise ValueError(f"{where}: 'device' must match {DEVICE_PATTERN!r}, got {device!r}")
    if hyperparams.get("trainer", "sb3") not in ("sb3", "jax"):
        raise ValueError(
            f"{where}: 'trainer' must be 'sb3' or 'jax', got {hyperparams['trainer']!r}"
        )
    for key in ("ent_coef", "target_entropy"):
        value = hyperparams.get(key)
        if isinstance(value, str) and not re.fullmatch(r"auto(_\d+(\.\d*)?(e-?\d+)?)?", value):
            raise ValueError(
                f"{where}: {key!r} must be a number or 'auto'/'auto_<x>', got {value!r}"
            )
    if isinstance(hyperparams.get("ent_coef"), str) and config["algo"] != "sac":
        raise ValueError(f"{where}: 'ent_coef' must be a number, got {hyperparams['ent_coef']!r}")
    train_freq = hyperparams.get("train_freq", 1)
    if not (
        (isinstance(train_freq, int) and not isinstance(train_freq, bool) and train_freq >= 1)
        or (
            isinstance(train_freq, list)
            and len(train_freq) == 2
            and isinstance(train_freq[0], int)
            and train_freq[0] >= 1
            and train_freq[1] in ("step", "episode")
        )
    ):
        raise ValueError(
            f"{where}: 'train_freq' must be an integer >= 1 or [n, 'step'|'episode'], "
            f"got {train_freq!r}"
        )
    policy_kwargs = hyperparams.get("policy_kwargs", {})
    if "net_arch" in policy_kwargs:
        arch, arch_where = policy_kwargs["net_arch"], f"{where}: policy_kwargs.net_arch"
        if isinstance(arch, dict):
            for key, layers in arch.items():
                if key not in ("pi", "vf", "qf"):
                    raise ValueError(f"{arch_where}: unknown key {key!r}; expected pi, vf or qf")
                _check_layers(layers, f"{arch_where}.{key}")
        else:
            _check_layers(arch, arch_where)
    if "log_std_init" in policy_kwargs:
        _check_range(policy_kwargs["log_std_init"], FINITE, f"{where}: policy_kwargs.log_std_init")
    for key, value in config["noise"].items():
        _check_range(value, _POSITIVE, f"noise.{key}")
    _validate_protocol_ranges(config["protocol"])


def _validate_protocol_ranges(protocol: Mapping[str, Any]) -> None:
    from lrpg.disturbances.attacks import ATTACK_METHODS, NORMS
    from lrpg.experiments.curves import validate_curve_settings

    validate_curve_settings(protocol)

    for key in ("n_episodes", "n_envs", "attack_steps"):
        if protocol[key] < 1:
            raise ValueError(f"protocol: {key!r} must be >= 1, got {protocol[key]!r}")
    if not 0 <= protocol["episode_seed"] <= SEED_LIMIT - 1 - protocol["n_episodes"]:
        raise ValueError(
            f"protocol.episode_seed must be an integer in [0, 2**32 - 1 - n_episodes] (episode i "
            f"is seeded episode_seed + i), got {protocol['episode_seed']!r}"
        )
    if not 0 <= protocol["noise_seed"] < SEED_LIMIT:
        raise ValueError(
            f"protocol.noise_seed must be an integer in [0, 2**32 - 1], got {protocol['noise_seed']!r}"
        )
    if protocol["attack_norm"] not in NORMS:
        raise ValueError(
            f"protocol.attack_norm must be one of {list(NORMS)}, got {protocol['attack_norm']!r}"
        )
    if protocol["attack_method"] not in ATTACK_METHODS:
        raise ValueError(
            f"protocol.attack_method must be one of {list(ATTACK_METHODS)}, got {protocol['attack_method']!r}"
        )


# ----------------------------------------------------------------------------------------------
# overrides
# ----------------------------------------------------------------------------------------------
def parse_override(text: str) -> tuple[str | None, list[str], Any]:
    """Parse ``[algo:]path.to.key=value`` into ``(algo or None, path, value)``.

    The value is read as YAML (``1e-3`` needs a dot: write ``1.0e-3`` or ``0.001``); a path whose
    first part is not one of :data:`OVERRIDE_SECTIONS` is a hyperparameter.

    >>> parse_override("ppo:n_timesteps=2048")
    ('ppo', ['hyperparams', 'n_timesteps'], 2048)
    >>> parse_override("protocol.n_episodes=5")
    (None, ['protocol', 'n_episodes'], 5)
    """
    if "=" not in text:
        raise ValueError(f"override {text!r} must look like KEY=VALUE (e.g. n_timesteps=2048)")
    key, raw = text.split("=", 1)
    algo: str | None = None
    if ":" in key:
        algo, key = key.split(":", 1)
        if algo not in ALGO_FAMILIES:
            raise ValueError(
                f"override {text!r}: {algo!r} is not an algorithm family; expected {ALGO_FAMILIES}"
            )
    path = [part for part in key.strip().split(".") if part]
    if not path:
        raise ValueError(f"override {text!r} has an empty key")
    if path[0] not in OVERRIDE_SECTIONS:
        path = ["hyperparams", *path]
    elif len(path) == 1:
        raise ValueError(
            f"override {text!r} would replace the whole {path[0]!r} section; set one key "
            f"instead, e.g. {path[0]}.KEY=VALUE"
        )
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as error:
        raise ValueError(f"override {text!r}: value {raw!r} is not valid YAML ({error})") from None
    return algo, path, value


def set_path(target: dict[str, Any], path: Sequence[str], value: Any) -> None:
    """Set ``target[path[0]][path[1]]... = value``, creating the mappings on the way."""
    node = target
    for part in path[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ValueError(
                f"cannot set {'.'.join(path)!r}: {part!r} holds {child!r}, not a mapping"
            )
        node = child
    node[path[-1]] = value


def deep_merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``update``, mappings merged recursively (inputs untouched)."""
    merged = copy.deepcopy(dict(base))
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


# ----------------------------------------------------------------------------------------------
# resolution
# ----------------------------------------------------------------------------------------------
def resolve_run_config(
    method: str,
    env_id: str,
    seed: int,
    preset: str = "paper",
    overrides: Iterable[str] = (),
) -> RunConfig:
    """The full, validated config of one run (see the module docstring for its layout)."""
    from lrpg import __version__

    spec = get_method(method)
    table = algo_table(spec.algo)
    if env_id not in table:
        raise ValueError(
            f"env {env_id!r} has no entry in configs/{spec.algo}.yaml (method {method!r}); "
            f"known environments for {spec.algo}: {sorted(table)}"
        )
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    chosen = get_preset(preset)
    hyperparams = table[env_id]
    validate_hyperparams(hyperparams, spec.algo, f"configs/{spec.algo}.yaml: {env_id}")
    preset_hp = chosen.get("hyperparams", {}).get(spec.algo, {}).get(env_id, {})
    validate_hyperparams(preset_hp, spec.algo, f"preset {preset!r}: {spec.algo}.{env_id}")
    config: dict[str, Any] = {
        "lrpg_version": __version__,
        "method": method,
        "algo": spec.algo,
        "env_id": env_id,
        "seed": seed,
        "preset": preset,
        "hyperparams": deep_merge(hyperparams, preset_hp),
        "method_options": deep_merge(
            spec.default_options(), chosen.get("method_options", {}).get(spec.base_name, {})
        ),
        "noise": paper_noise(env_id).as_dict(),
        "protocol": deep_merge(DEFAULT_PROTOCOL, chosen.get("protocol", {})),
    }
    _check_section(config["protocol"], PROTOCOL_TYPES, f"preset {preset!r}: protocol")
    for text in overrides:
        algo, path, value = parse_override(text)
        if algo is not None and algo != spec.algo:
            continue
        set_path(config, path, value)
    if config["protocol"].get("conditions") is None:
        config["protocol"]["conditions"] = paper_conditions(env_id)
    return RunConfig.from_dict(config)  # validated


def expand_methods(methods: Iterable[str], sa_ppo_kappas: Sequence[float]) -> list[str]:
    """Expand the table name ``sa_ppo`` into one method per kappa (``sa_ppo_k1``, ...)."""
    expanded: list[str] = []
    for name in methods:
        if name == "sa_ppo":
            expanded.extend(f"sa_ppo_k{_kappa_text(kappa)}" for kappa in sa_ppo_kappas)
        else:
            get_method(name)  # refuse unknown names now
            expanded.append(name)
    return expanded


def _kappa_text(kappa: float) -> str:
    return f"{float(kappa):g}"


def validate_sweep(methods: Sequence[str], envs: Sequence[str], seeds: Sequence[int]) -> None:
    """Refuse empty or unknown method/environment lists and bad seeds, naming them."""
    if not methods:
        raise ValueError(f"methods must not be empty; known methods: {known_method_names()}")
    if not envs:
        raise ValueError("envs must not be empty")
    if not seeds:
        raise ValueError("seeds must not be empty")
    for seed in seeds:
        if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
            raise ValueError(f"seeds must be integers in [0, {MAX_SEED}], got {seed!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {list(seeds)}")
    for name, values in (("methods", methods), ("envs", envs)):
        repeated = sorted({value for value in values if list(values).count(value) > 1})
        if repeated:
            raise ValueError(f"{name} lists {repeated} more than once: {list(values)}")
