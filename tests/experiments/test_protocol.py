"""The experiments' evaluation (lrpg.experiments.protocol.evaluate_agent) runs all conditions side
by side and gives, for the random kernels, exactly the per-episode returns of ``evaluate`` run
one condition at a time on ``protocol.n_envs`` environments."""

from __future__ import annotations

import numpy as np
from stable_baselines3 import PPO

from lrpg.evaluation import evaluate
from lrpg.experiments.config import resolve_run_config
from lrpg.experiments.protocol import build_perturbation, evaluate_agent, make_eval_env
from lrpg.experiments.train import sb3_kwargs

ENV = "MiniGrid-LavaGapS6-v0"


def test_evaluate_agent_equals_evaluate_per_condition(tmp_path) -> None:  # noqa: ANN001
    config = resolve_run_config(
        "ppo",
        ENV,
        seed=0,
        preset="quick",
        overrides=[
            "protocol.n_episodes=5",
            "protocol.n_envs=2",  # 3 waves, the last one short
            "protocol.conditions=[clean,T1,T2,T_adv_0.5,T_adv_1]",
            "protocol.attack_steps=2",
        ],
    )
    env = make_eval_env(config, tmp_path)
    model = PPO("MlpPolicy", env, **sb3_kwargs(config), seed=0, device="cpu")  # untrained
    env.close()

    outcome = evaluate_agent(model, config, tmp_path)
    protocol = config.protocol
    assert list(outcome["conditions"]) == protocol.conditions
    for name in ("clean", "T1", "T2"):
        venv = make_eval_env(config, tmp_path)
        alone = evaluate(
            model,
            venv,
            perturbation=build_perturbation(name, config.noise, protocol),
            n_episodes=protocol.n_episodes,
            seed=protocol.episode_seed,
            deterministic=protocol.deterministic,
            perturbation_seed=protocol.noise_seed,
        )
        venv.close()
        assert outcome["conditions"][name]["returns"] == [float(r) for r in alone.returns], name
        assert outcome["conditions"][name]["lengths"] == [int(n) for n in alone.lengths], name
    for name in ("T_adv_0.5", "T_adv_1"):
        lengths = np.array(outcome["conditions"][name]["lengths"])
        assert len(lengths) == 5 and (lengths >= 1).all()
    assert outcome["run"]["env_id"] == ENV and outcome["noise"] == config.noise.as_dict()
