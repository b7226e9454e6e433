"""Every bad value is refused before anything is written (issue 14, point 3).

Each of these was accepted, then failed inside SB3 or torch (after ``config.yaml`` and
``monitor/`` existed) or only after a full training, or was never checked. Now each is one
``error:`` line that names the key (or the option) and what is allowed, with exit code 2, and
the run or sweep directory does not exist afterwards.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from lrpg.cli import main

QUICK = ["--env", "MiniGrid-LavaGapS6-v0", "--no-progress", "--set", "n_timesteps=256"]

#: --set KEY=VALUE for `lrpg train --method ppo`, and what the error must name
BAD_VALUES = [
    ("learning_rate=.nan", "'learning_rate' must be a finite number > 0"),
    ("learning_rate=-1", "'learning_rate' must be a finite number > 0"),
    ("ent_coef=.nan", "'ent_coef' must be a finite number >= 0"),
    ("gamma=2.0", "'gamma' must be a finite number in [0, 1]"),
    ("noise.uniform_bound=.nan", "noise.uniform_bound must be a finite number > 0"),
    ("noise.uniform_bound=-1", "noise.uniform_bound must be a finite number > 0"),
    ("noise.gaussian_std=.inf", "noise.gaussian_std must be a finite number > 0"),
    ("policy=Bogus", "'policy' must be one of ['MlpPolicy'"),
    ("policy_kwargs.net_arch=[a]", "policy_kwargs.net_arch must be a list of layer widths"),
    ("policy_kwargs.optimizer_kwargs.bogus=1", "optimizer_kwargs: ['bogus'] are not arguments"),
    ("protocol.conditions=[clean,T_adv_inf]", "'T_adv_inf': eps must be a finite number > 0"),
    ("protocol.attack_norm=l3", "protocol.attack_norm must be one of ['l2', 'linf']"),
    ("protocol.episode_seed=-1", "protocol.episode_seed must be an integer in [0"),
    ("clip_range=-1", "'clip_range' must be a finite number > 0"),
    ("gae_lambda=5", "'gae_lambda' must be a finite number in [0, 1]"),
    ("max_grad_norm=-1", "'max_grad_norm' must be a finite number > 0"),
    ("target_kl=-1", "'target_kl' must be a finite number > 0"),
    ("n_envs=100000", "'n_envs' must be an integer in [1, 1024]"),
    ("protocol=5", "would replace the whole 'protocol' section"),
]


@pytest.mark.parametrize(("override", "message"), BAD_VALUES)
def test_a_bad_value_is_refused_naming_the_key(override, message, tmp_path: Path, capsys):
    run_dir = tmp_path / "run"
    code = main(["train", "--method", "ppo", *QUICK, "--set", override, "--run-dir", str(run_dir)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1, err
    assert message in err
    assert not run_dir.exists() and not list(tmp_path.iterdir())


def test_device_is_a_run_setting_not_a_duplicate_argument(tmp_path: Path):
    from lrpg.experiments.config import resolve_run_config
    from lrpg.experiments.train import check_buildable

    config = resolve_run_config("ppo", "MiniGrid-LavaGapS6-v0", 0, "quick", ["device=cpu"])
    check_buildable(config)  # was "got multiple values for keyword argument 'device'"
    with pytest.raises(ValueError, match="'device' must match"):
        resolve_run_config("ppo", "MiniGrid-LavaGapS6-v0", 0, "quick", ["device=gpu0"])


def test_a_seed_beyond_32_bits_is_refused(tmp_path: Path, capsys):
    code = main(["train", "--method", "ppo", *QUICK, "--seed", str(2**70)])
    assert code == 2 and "seed must be an integer in [0, " in capsys.readouterr().err


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--seeds", "3-1", "--seeds '3-1': the range '3-1' is empty"),
        ("--seeds", "a", "--seeds 'a': 'a' is not an integer"),
        ("--seeds", ",", "--seeds ',' names no seed"),
        ("--methods", "ppo,ppo", "methods lists ['ppo'] more than once"),
        ("--envs", ",", "--envs ',' names nothing"),
        ("--methods", "", "--methods '' names nothing"),
    ],
)
def test_sweep_options_are_parsed_strictly(option, value, message, tmp_path: Path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", "--out", str(out), option, value, "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and message in err, err
    assert not out.exists()
