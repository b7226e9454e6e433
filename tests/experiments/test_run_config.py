"""The typed run config reads and writes config.yaml unchanged, and refuses what validation
refuses."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.paper import NoiseSizes
from lrpg.experiments.protocol import DEFAULT_PROTOCOL, ProtocolConfig
from lrpg.experiments.run_config import RunConfig, as_run_config

RESULTS = Path(__file__).resolve().parents[2] / "results"
LAVAGAP = "MiniGrid-LavaGapS6-v0"


def _committed_configs() -> list[Path]:
    return sorted(RESULTS.glob("*/*/config.yaml"))


def test_the_committed_results_have_configs():
    assert len(_committed_configs()) >= 30


@pytest.mark.parametrize("path", _committed_configs()[::7], ids=lambda p: p.parent.name)
def test_committed_configs_round_trip_exactly(path: Path):
    """A later lrpg reads a run written by an earlier one and writes back the same mapping,
    so resuming or extending a committed sweep finds its runs unchanged."""
    stored = yaml.safe_load(path.read_text())
    config = RunConfig.from_dict(stored)
    assert config.as_dict() == stored
    assert RunConfig.from_dict(config.as_dict()) == config


def test_fields_are_typed():
    config = resolve_run_config("lr_ppo_ku", LAVAGAP, 3, "quick", ["trainer=jax"])
    assert config.seed == 3 and config.algo == "ppo" and config.trainer == "jax"
    assert config.noise == NoiseSizes(uniform_bound=2.0, gaussian_std=0.5)
    assert isinstance(config.protocol, ProtocolConfig)
    assert config.protocol.conditions[:3] == ["clean", "T1", "T2"]
    assert config.protocol.envs_per_condition == min(config.protocol.n_envs, 20)
    assert config.protocol.attack == {"norm": "l2", "steps": 10, "method": "sgld"}
    assert config.n_timesteps == config.hyperparams["n_timesteps"]
    assert (config.device, config.normalize, config.policy) == ("cpu", False, "MlpPolicy")


def test_unset_curve_settings_stay_absent_from_the_yaml():
    section = resolve_run_config("ppo", LAVAGAP, 0, "quick").protocol.as_dict()
    assert not {"curve_fraction", "curve_episodes", "curve_conditions"} & set(section)
    changed = resolve_run_config("ppo", LAVAGAP, 0, "quick", ["protocol.curve_fraction=0"])
    assert (
        changed.protocol.curve_fraction == 0 and changed.protocol.as_dict()["curve_fraction"] == 0
    )
    assert set(DEFAULT_PROTOCOL) == set(section)


def test_a_copy_is_independent():
    config = resolve_run_config("lr_ppo_ku", LAVAGAP, 0, "quick")
    other = config.copy()
    other.hyperparams["n_timesteps"] = 64
    other.method_options["lexicographic"]["tolerance"] = 0.5
    other.protocol.n_episodes = 3
    assert config.hyperparams["n_timesteps"] != 64
    assert "tolerance" not in config.method_options.get("lexicographic", {})
    assert config.protocol.n_episodes == 20


def test_bad_mappings_and_in_place_changes_are_refused():
    stored = resolve_run_config("ppo", LAVAGAP, 0, "quick").as_dict()
    with pytest.raises(ValueError, match="missing \\['seed'\\]"):
        as_run_config({k: v for k, v in stored.items() if k != "seed"})
    with pytest.raises(ValueError, match="'gamma' must be a finite number in \\[0, 1\\]"):
        as_run_config({**stored, "hyperparams": {**stored["hyperparams"], "gamma": 2.0}})
    with pytest.raises(ValueError, match="noise: missing \\['gaussian_std'\\]"):
        as_run_config({**stored, "noise": {"uniform_bound": 1.0}})
    config = RunConfig.from_dict(stored)
    assert as_run_config(config) is config
    config.protocol.n_episodes = 0
    with pytest.raises(ValueError, match="'n_episodes' must be >= 1"):
        config.validate()
