"""Bad configs are refused before anything is written, with a message that names the problem."""

from __future__ import annotations

import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lrpg.experiments.config import (
    POLICY_KWARGS_TYPES,
    expand_methods,
    parse_override,
    resolve_run_config,
)
from lrpg.experiments.methods import ALGO_FAMILIES
from lrpg.experiments.sb3_arguments import accepted_hyperparams

LAVAGAP = "MiniGrid-LavaGapS6-v0"


@pytest.mark.parametrize(
    ("method", "env_id", "overrides", "message"),
    [
        ("ppo", LAVAGAP, ["n_stepz=128"], "unknown key 'n_stepz'"),
        ("ppo", LAVAGAP, ["vf_coeff=0.5"], "unknown key 'vf_coeff'"),
        ("a2c", LAVAGAP, ["n_epochs=4"], "unknown key 'n_epochs'"),  # PPO-only key
        ("ppo", LAVAGAP, ["gamma=high"], "'gamma' must be int or float, got 'high'"),
        ("ppo", LAVAGAP, ["n_steps=2.5"], "'n_steps' must be int, got 2.5"),
        ("ppo", LAVAGAP, ["n_envs=true"], "'n_envs' must be int, got True"),
        ("ppo", LAVAGAP, ["n_envs=0"], "'n_envs' must be >= 1, got 0"),
        ("a2c", LAVAGAP, ["reward_scale=0"], "'reward_scale' must be a finite number > 0"),
        ("a2c", LAVAGAP, ["reward_scale=ten"], "'reward_scale' must be int or float"),
        ("ppo", LAVAGAP, ["policy_kwargs.net_arc=[]"], "unknown key 'net_arc'"),
        ("ppo", LAVAGAP, ["protocol.n_episode=5"], "unknown key 'n_episode'"),
        ("ppo", LAVAGAP, ["protocol.n_episodes=five"], "'n_episodes' must be int"),
        ("ppo", LAVAGAP, ["protocol.conditions=[clean,T3]"], "'T3' is unknown"),
        ("ppo", LAVAGAP, ["protocol.conditions=[T_adv_x]"], "'x' is not a number"),
        ("ppo", LAVAGAP, ["noise.uniform=2"], "unknown key 'uniform'"),
        ("ppo", LAVAGAP, ["method_options.kappa=1"], "unknown method_options ['kappa']"),
        ("sa_ppo_k1", LAVAGAP, ["method_options.kappa=-1"], "kappa of 'sa_ppo_k1' must be"),
        (
            "ppo",
            "MiniGrid-LavaGapS7-v0",
            [],
            "env 'MiniGrid-LavaGapS7-v0' has no entry in configs/ppo.yaml",
        ),
        ("a2c", "BipedalWalker-v3", [], "env 'BipedalWalker-v3' has no entry in configs/a2c.yaml"),
        ("pp0", LAVAGAP, [], "method 'pp0' is unknown"),
        ("ppo", LAVAGAP, ["n_timesteps"], "must look like KEY=VALUE"),
        ("ppo", LAVAGAP, ["dqn:n_timesteps=5"], "'dqn' is not an algorithm family"),
    ],
)
def test_bad_configs_are_refused_by_name(method, env_id, overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        resolve_run_config(method, env_id, 0, "quick", overrides)


def test_unknown_preset_and_bad_seed():
    with pytest.raises(
        ValueError,
        match=r"preset='fast' is unknown; expected one of \['continuous-quick', 'converged', 'paper', "
        r"'quick', 'tradeoff-toy'\]",
    ):
        resolve_run_config("ppo", LAVAGAP, 0, "fast")
    with pytest.raises(ValueError, match=r"seed must be an integer in \[0, \d+\], got -1"):
        resolve_run_config("ppo", LAVAGAP, -1, "quick")


def test_lexicographic_options_are_checked_by_the_config_class():
    with pytest.raises(ValueError, match="lexicographic of 'lr_ppo_ku'"):
        resolve_run_config(
            "lr_ppo_ku", LAVAGAP, 0, "quick", ["method_options.lexicographic.etaa=1"]
        )
    config = resolve_run_config(
        "lr_ppo_ku", LAVAGAP, 0, "quick", ["method_options.lexicographic.warmup_fraction=0.5"]
    )
    assert config.method_options["lexicographic"] == {"warmup_fraction": 0.5}


def test_scoped_overrides_apply_to_their_family_only():
    ppo = resolve_run_config("ppo", LAVAGAP, 0, "quick", ["ppo:n_epochs=3", "a2c:vf_coef=0.7"])
    a2c = resolve_run_config("a2c", LAVAGAP, 0, "quick", ["ppo:n_epochs=3", "a2c:vf_coef=0.7"])
    assert ppo.hyperparams["n_epochs"] == 3 and "vf_coef" not in ppo.hyperparams
    assert a2c.hyperparams["vf_coef"] == 0.7 and "n_epochs" not in a2c.hyperparams


def test_presets_change_size_not_hyperparameters():
    paper = resolve_run_config("ppo", LAVAGAP, 0, "paper")
    quick = resolve_run_config("ppo", LAVAGAP, 0, "quick")
    differing = {k for k in paper.hyperparams if paper.hyperparams[k] != quick.hyperparams[k]}
    assert differing <= {"n_timesteps"}
    assert paper.protocol.n_episodes == 50
    assert paper.protocol.conditions == [
        "clean",
        "T1",
        "T2",
        "T_adv_0.5",
        "T_adv_1",
        "T_adv_2",
    ]
    assert paper.noise.as_dict() == {"uniform_bound": 2.0, "gaussian_std": 0.5}
    assert resolve_run_config("ppo", "MiniGrid-LavaCrossingS9N1-v0", 0).noise.uniform_bound == 1.5
    bipedal = resolve_run_config("sac", "BipedalWalker-v3", 0)
    assert bipedal.noise.uniform_bound == 0.05
    assert bipedal.protocol.conditions == ["clean", "T1", "T2"]  # no attack rows (Table 4)


def test_sa_ppo_expands_to_the_kappa_grid():
    assert expand_methods(["ppo", "sa_ppo"], [0.1, 1.0, 2.0]) == [
        "ppo",
        "sa_ppo_k0.1",
        "sa_ppo_k1",
        "sa_ppo_k2",
    ]
    assert resolve_run_config("sa_ppo_k0.1", LAVAGAP, 0).method_options == {"kappa": 0.1}


def test_override_values_are_yaml():
    assert parse_override("policy_kwargs.net_arch=[32, 32]") == (
        None,
        ["hyperparams", "policy_kwargs", "net_arch"],
        [32, 32],
    )
    assert parse_override("sac:learning_rate=7.3e-4")[2] == 7.3e-4


_KNOWN = set().union(*(accepted_hyperparams(a) for a in ALGO_FAMILIES)) | set(POLICY_KWARGS_TYPES)
_SECTIONS = {"hyperparams", "protocol", "noise", "method_options"}


@settings(max_examples=40, deadline=None)
@given(
    st.from_regex(r"[a-z][a-z_]{2,12}", fullmatch=True).filter(
        lambda k: k not in _KNOWN | _SECTIONS
    )
)
def test_any_unknown_hyperparameter_is_refused_by_name(key):
    with pytest.raises(ValueError, match=f"unknown key '{key}'"):
        resolve_run_config("ppo", LAVAGAP, 0, "quick", [f"{key}=1"])


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(["n_steps", "n_epochs", "batch_size", "n_envs"]),
    st.text(min_size=1, max_size=8),
)
def test_integer_keys_refuse_non_integers(key, text):
    value_text = repr(text)  # always a YAML string
    with pytest.raises(ValueError, match=f"'{key}' must be int"):
        resolve_run_config("ppo", LAVAGAP, 0, "quick", [f"{key}={value_text}"])
