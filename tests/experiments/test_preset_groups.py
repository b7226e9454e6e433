"""Preset groups (issue 13, point 3): the ``paper`` preset runs Table 4 beside Table 1, and
``continuous-quick`` is the continuous tasks at the size of this machine."""

from __future__ import annotations

import pytest

from lrpg.experiments.config import get_preset, resolve_run_config
from lrpg.experiments.runner import SweepSpec

CONTINUOUS = ["MountainCarContinuous-v0", "LunarLanderContinuous", "BipedalWalker-v3"]


def test_the_paper_preset_runs_table_4_beside_table_1():
    spec = SweepSpec(preset="paper").resolved()
    pairs = spec.pairs()
    table4 = {(env, method) for env, method in pairs if env in CONTINUOUS}
    methods = {"ppo", "lr_ppo_ku", "lr_ppo_kg", "sac", "lr_sac_ku", "lr_sac_kg"}
    methods |= {"sa_ppo_k0.1", "sa_ppo_k1", "sa_ppo_k2"}
    assert table4 == {(env, method) for env in CONTINUOUS for method in methods}
    assert len(pairs) == 3 * 10 + 3 * 9  # Table 1 (8 methods, SA-PPO x3 kappas) + Table 4
    assert spec.as_dict()["groups"] == spec.groups  # recorded in sweep.yaml


def test_named_methods_or_envs_select_one_product_and_no_group():
    spec = SweepSpec(preset="paper", envs=["LunarLanderContinuous"], methods=["ppo"]).resolved()
    assert spec.pairs() == [("LunarLanderContinuous", "ppo")] and not spec.groups
    assert "groups" not in SweepSpec(preset="quick").resolved().as_dict()  # unchanged records


def test_a_group_that_repeats_a_pair_is_refused():
    spec = SweepSpec(
        preset="quick", groups=[{"methods": ["ppo"], "envs": ["MiniGrid-LavaGapS6-v0"]}]
    )
    with pytest.raises(ValueError, match="planned more than once"):
        spec.resolved()
    with pytest.raises(ValueError, match=r"groups\[0\] must be a mapping"):
        SweepSpec(preset="quick", groups=[{"methods": ["ppo"]}]).resolved()


def test_continuous_quick_keeps_the_tables_but_the_sizes():
    preset = get_preset("continuous-quick")
    assert preset["envs"] == ["MountainCarContinuous-v0", "LunarLanderContinuous"]
    for method in preset["methods"]:
        for env_id in preset["envs"]:
            quick = resolve_run_config(method, env_id, 0, "continuous-quick")
            paper = resolve_run_config(method, env_id, 0, "paper")
            changed = {k for k in paper.hyperparams if quick.hyperparams[k] != paper.hyperparams[k]}
            assert changed <= {"n_timesteps"}
