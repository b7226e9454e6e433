"""``--trainer jax``: refusals before anything is written, a 2-seed cell trained in one program
into two run directories that ``lrpg evaluate`` and ``lrpg report`` read, resumption per cell,
and (slow) ``lrpg train --trainer jax`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("jax.numpy")

from lrpg.cli import main  # noqa: E402
from lrpg.experiments import jax_trainer, rundir  # noqa: E402
from lrpg.experiments.config import resolve_run_config  # noqa: E402
from lrpg.experiments.report import learning_curves  # noqa: E402
from lrpg.experiments.rundir import DONE_MARKER, TRAINED_MARKER, RunDir  # noqa: E402

ENV = "MiniGrid-LavaGapS6-v0"
TINY = [
    "n_timesteps=512",
    "n_envs=2",
    "ppo:n_steps=128",
    "ppo:n_epochs=2",
    "protocol.n_episodes=2",
    "protocol.n_envs=2",
    "protocol.conditions=[clean,T1]",
]


def _sets(overrides: list[str]) -> list[str]:
    return [arg for text in overrides for arg in ("--set", text)]


def test_trainer_is_recorded_only_when_jax_and_is_validated():
    assert "trainer" not in resolve_run_config("ppo", ENV, 0, "quick").hyperparams
    config = resolve_run_config("ppo", ENV, 0, "quick", ["trainer=jax"])
    assert config.hyperparams["trainer"] == "jax"
    with pytest.raises(ValueError, match="'trainer' must be 'sb3' or 'jax', got 'tf'"):
        resolve_run_config("ppo", ENV, 0, "quick", ["trainer=tf"])


def test_the_jax_trainer_takes_the_runs_reward_scale():
    """``reward_scale`` reaches the JAX trainer's config through the SB3 model's environment
    (:func:`lrpg.envs.reward_scale_of`), as the SB3 trainer sees it."""
    plain = resolve_run_config("a2c", ENV, 0, "quick", ["trainer=jax"])
    scaled = resolve_run_config("a2c", ENV, 0, "quick", ["trainer=jax", "reward_scale=10"])
    assert scaled.reward_scale == 10.0 and plain.reward_scale == 1.0
    assert jax_trainer.check_jax_config(plain).reward_scale == 1.0
    assert jax_trainer.check_jax_config(scaled).reward_scale == 10.0


@pytest.mark.parametrize(
    ("method", "env", "message"),
    [
        ("sac", "MountainCarContinuous-v0", "not SAC ('sac'); use --trainer sb3"),
        ("ppo", "MountainCarContinuous-v0", "has only the MiniGrid environments"),
    ],
)
def test_unsupported_runs_are_refused_before_anything_is_written(
    tmp_path, capsys, method, env, message
):
    out = tmp_path / "sweep"
    args = ["sweep", "--out", str(out), "--methods", method, "--envs", env, "--seeds", "0"]
    assert main([*args, "--trainer", "jax", "--no-progress", *_sets(TINY)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    run_dir = tmp_path / "run"
    args = ["train", "--method", method, "--env", env, "--run-dir", str(run_dir)]
    assert main([*args, "--trainer", "jax", "--no-progress", *_sets(TINY)]) == 2
    assert message in capsys.readouterr().err
    assert not run_dir.exists()


def _sweep_args(out: Path) -> list[str]:
    args = ["sweep", "--out", str(out), "--methods", "ppo", "--envs", ENV, "--seeds", "0,1"]
    return [*args, "--trainer", "jax", "--workers", "1", "--no-progress", *_sets(TINY)]


def test_sweep_trains_each_cell_once_and_resumes_per_cell(tmp_path, monkeypatch, capsys):
    """The sweep's wiring, with the JAX program replaced by an untrained SB3 model's files."""
    from lrpg.experiments.artifacts import write_training_state
    from lrpg.experiments.rundir import atomic_save
    from lrpg.experiments.train import build_model, make_train_env

    calls: list[list[int]] = []

    def fake_train_cell(configs, runs, progress=False):  # noqa: ANN001, ANN202
        calls.append([config.seed for config in configs])
        for config, run in zip(configs, runs, strict=True):
            env = make_train_env(config, None)
            model = build_model(config, env)
            env.close()
            atomic_save(run.model_path, model.save)
            write_training_state(model, run.training_state_path)
            run.file("progress.csv").write_text(
                "time/total_timesteps,rollout/ep_rew_mean\n256,0.5\n512,0.75\n"
            )
        return [{"trainer": "jax", "cell_seeds": calls[-1]} for _ in runs]

    monkeypatch.setattr(jax_trainer, "train_cell", fake_train_cell)
    sweep = tmp_path / "sweep"
    assert main(_sweep_args(sweep)) == 0
    assert calls == [[0, 1]]  # one program for the cell's two seeds
    runs = [RunDir(sweep / f"{ENV}__ppo__s{seed}") for seed in (0, 1)]
    assert [run.state for run in runs] == ["done", "done"]
    assert [run.read_config()["hyperparams"]["trainer"] for run in runs] == ["jax", "jax"]
    assert sorted(learning_curves(runs)["seed"].unique()) == [0, 1]
    capsys.readouterr()
    assert main(["evaluate", str(runs[0].path), "--no-progress"]) == 0
    assert capsys.readouterr().out.startswith("skipped:")
    assert main(["report", str(sweep), "--reps", "50", "--no-plots"]) == 0
    assert "2 complete runs" in capsys.readouterr().out
    # every run of the cell TRAINED: nothing trains
    before = runs[0].file(TRAINED_MARKER).read_text()
    assert main(_sweep_args(sweep)) == 0
    assert calls == [[0, 1]]
    # s1 interrupted before its TRAINED marker: archived and trained again, s0 kept
    for name in (DONE_MARKER, TRAINED_MARKER, "evaluation.json"):
        runs[1].file(name).unlink()
    assert main(_sweep_args(sweep)) == 0
    assert calls == [[0, 1], [1]]
    assert runs[1].state == "done"
    assert runs[0].file(TRAINED_MARKER).read_text() == before
    assert any(p.name.startswith(f"{ENV}__ppo__s1") for p in (sweep / "_aborted").iterdir())


def test_a_run_without_a_jax_checkpoint_has_no_log_so_far(tmp_path):
    run = RunDir(tmp_path / "run")
    run.claim(resolve_run_config("ppo", ENV, 0, "quick", ["trainer=jax"]))
    assert jax_trainer.checkpoint_progress_csv(run) is None
    assert jax_trainer.training_log_csv(run) is None


def test_a_trained_run_s_log_is_its_progress_csv_whatever_its_trainer(tmp_path):
    run = RunDir(tmp_path / "run")
    run.claim(resolve_run_config("ppo", ENV, 0, "quick"))  # an SB3 run: no JAX checkpoint
    log = "time/total_timesteps,rollout/ep_rew_mean\n256,0.5\n"
    run.file("progress.csv").write_text(log)
    run.file(TRAINED_MARKER).write_text("{}")
    assert run.state == "trained"
    assert jax_trainer.training_log_csv(run) == log
    run.file("progress.csv").unlink()
    with pytest.raises(ValueError, match=r"run is trained but has no progress.csv"):
        jax_trainer.training_log_csv(run)


@pytest.mark.slow
def test_a_two_seed_cell_trains_in_one_program_into_two_run_dirs(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    assert main(_sweep_args(sweep)) == 0
    runs = [RunDir(sweep / f"{ENV}__ppo__s{seed}") for seed in (0, 1)]
    for seed, run in enumerate(runs):
        assert run.state == "done" and not run.damaged(TRAINED_MARKER)
        assert run.read_config()["seed"] == seed
        trained = json.loads(run.file(TRAINED_MARKER).read_text())
        assert trained["trainer"] == "jax" and trained["cell_seeds"] == [0, 1]
        assert json.loads(run.training_state_path.read_text())["num_timesteps"] == 512
    assert runs[0].model_path.read_bytes() != runs[1].model_path.read_bytes()
    curves = learning_curves(runs)
    assert sorted(curves["seed"].unique()) == [0, 1]
    assert sorted(curves["timesteps"].unique()) == [256, 512]
    assert main(["report", str(sweep), "--reps", "50", "--no-plots"]) == 0
    assert "2 complete runs" in capsys.readouterr().out


@pytest.mark.slow
def test_lrpg_train_jax_end_to_end(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = ["train", "--method", "lr_ppo_ku", "--env", ENV, "--run-dir", str(run_dir)]
    assert main([*args, "--trainer", "jax", "--no-progress", *_sets(TINY)]) == 0
    run = RunDir(run_dir)
    assert run.state == "done" and not run.damaged(TRAINED_MARKER)
    state = json.loads(run.training_state_path.read_text())
    assert "lexicographic_state" in state
    assert main(["evaluate", str(run_dir), "--no-progress"]) == 0
    assert main(["report", str(tmp_path), "--reps", "50", "--no-plots"]) == 0
    assert "1 complete runs" in capsys.readouterr().out


def test_a_hung_compiled_call_is_dispatched_again_and_then_refused() -> None:
    """The watchdog around each compiled call: a result that never becomes ready is retried
    from the same state (here the second attempt succeeds), and after every attempt timed out
    the error names the problem and what to do."""
    pytest.importorskip("jax.numpy")
    import jax.numpy as jnp

    from lrpg.experiments.jax_trainer import XLAHangError, run_guarded, wait_until_ready

    class NeverReady:
        def is_ready(self) -> bool:
            return False

    assert not wait_until_ready([NeverReady()], timeout_s=0.05, poll_s=0.01, cpu_clock=lambda: 0.0)
    assert wait_until_ready([jnp.ones(2)], timeout_s=0.05)
    import jax

    # the training state holds typed PRNG keys, which have no is_ready()
    assert wait_until_ready(jax.tree.leaves((jax.random.key(0), jnp.ones(2))), timeout_s=0.05)

    calls: list[int] = []

    def call(state):  # type: ignore[no-untyped-def]
        calls.append(state)
        return state + 1, jnp.zeros(1)

    verdicts = iter([False, True])
    new_state, _ = run_guarded(
        call, 5, timeout_s=0.01, retries=1, wait=lambda leaves, t: next(verdicts)
    )
    assert new_state == 6 and calls == [5, 5]  # the retry started from the same state
    with pytest.raises(XLAHangError, match="no progress"):
        run_guarded(call, 5, timeout_s=0.01, retries=1, wait=lambda leaves, t: False)


def test_a_slow_call_that_keeps_computing_is_not_taken_for_a_hang() -> None:
    """Past its time limit a call counts as hung only when the process used (almost) no CPU
    since the last check: a busy call is waited for, through several rechecks, and one that
    stops using CPU (the wedge of docs/jax.md) is given up at the first check that finds it
    idle."""
    from lrpg.experiments.jax_trainer import wait_until_ready

    class ReadyAfter:
        def __init__(self, polls: int) -> None:
            self.polls = polls

        def is_ready(self) -> bool:
            self.polls -= 1
            return self.polls < 0

    class CPUClock:
        """Every read adds ``step`` seconds of CPU, for ``busy_reads`` reads; then none."""

        def __init__(self, step: float, busy_reads: int) -> None:
            self.now, self.step, self.busy_reads = 0.0, step, busy_reads

        def __call__(self) -> float:
            if self.busy_reads > 0:
                self.busy_reads -= 1
                self.now += self.step
            return self.now

    timing = {"timeout_s": 0.02, "poll_s": 0.001, "recheck_s": 0.02}
    # ready after about 0.2 s, ten times the limit, computing all along: waited for
    busy = CPUClock(step=1.0, busy_reads=10**6)
    assert wait_until_ready([ReadyAfter(200)], cpu_clock=busy, **timing)
    assert busy.now >= 3.0  # it was past its limit and rechecked at least twice
    # computing at first, then idle for good: refused, not waited for forever
    assert not wait_until_ready([ReadyAfter(10**9)], cpu_clock=CPUClock(1.0, 3), **timing)
    # a trickle of CPU (the polling loop's own) counts as idle: 1e-6 s per 0.02 s, against 2%
    assert not wait_until_ready([ReadyAfter(10**9)], cpu_clock=CPUClock(1e-6, 10**6), **timing)


@pytest.mark.slow
@pytest.mark.parametrize("killed_while_writing", [False, True], ids=["between-calls", "writing"])
def test_a_killed_cell_resumes_from_its_checkpoints_exactly(
    tmp_path, monkeypatch, killed_while_writing
):
    """Checkpoints after every compiled call; a cell killed after two of its three calls and
    trained again resumes at update 2 and ends with the uninterrupted cell's weights and log.
    Killed while writing the second call's checkpoints (the first run's written, the second's
    not), it resumes both runs at update 1, the first from its previous checkpoint."""
    from lrpg.experiments import jax_checkpoint
    from lrpg.experiments.jax_checkpoint import read_jax_checkpoint
    from lrpg.experiments.runner import run_name

    monkeypatch.setattr(jax_trainer, "CHUNK_UPDATES", 1)
    overrides = [*TINY, "n_timesteps=768"]  # 3 updates of 256 steps
    configs = [resolve_run_config("ppo", ENV, seed, "quick", overrides) for seed in (0, 1)]

    def cell(root: Path) -> list[RunDir]:
        return [RunDir(root / run_name("ppo", ENV, c.seed)) for c in configs]

    def train(runs: list[RunDir]) -> list[dict]:
        for run, config in zip(runs, configs, strict=True):
            run.path.mkdir(parents=True, exist_ok=True)
            run.claim(config)
        return jax_trainer.train_cell(configs, runs)

    whole = cell(tmp_path / "whole")
    timings = train(whole)
    assert [t["resumed_at"] for t in timings] == [0, 0]
    assert all(t["train_seconds_total"] >= t["train_seconds"] > 0 for t in timings)
    assert [t["checkpoints"] for t in timings] == [[256, 512, 768]] * 2  # one per compiled call

    killed = cell(tmp_path / "killed")
    calls = {"n": 0}
    guarded = jax_trainer.run_guarded

    def dies_at_the_third_call(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return guarded(*args, **kwargs)

    writes = {"n": 0}
    write = jax_checkpoint.write_jax_checkpoint

    def dies_writing_the_fourth(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        writes["n"] += 1  # two runs: the fourth write is the second run's after the 2nd call
        if writes["n"] == 4:
            raise KeyboardInterrupt
        return write(*args, **kwargs)

    if killed_while_writing:
        monkeypatch.setattr(jax_checkpoint, "write_jax_checkpoint", dies_writing_the_fourth)
    else:
        monkeypatch.setattr(jax_trainer, "run_guarded", dies_at_the_third_call)
    with pytest.raises(KeyboardInterrupt):
        train(killed)
    monkeypatch.setattr(jax_trainer, "run_guarded", guarded)
    monkeypatch.setattr(jax_checkpoint, "write_jax_checkpoint", write)
    resumed = 1 if killed_while_writing else 2  # the update both runs resume at
    checkpoint = read_jax_checkpoint(killed[0].path)
    assert checkpoint["updates_done"] == 2 and checkpoint["cell_seeds"] == [0, 1]
    behind = read_jax_checkpoint(killed[1].path)
    assert behind["updates_done"] == resumed
    before = behind["train_seconds"]
    assert before > 0
    here = rundir.machine_description()
    assert checkpoint["trained_on"] == [{"from_step": 0, "machine": here}]
    # the log so far, read from the checkpoints: the uninterrupted cell's first rows
    whole_logs = [run.file("progress.csv").read_text().splitlines(keepends=True) for run in whole]
    for run, log, updates in zip(killed, whole_logs, (2, resumed), strict=True):
        assert jax_trainer.checkpoint_progress_csv(run) == "".join(log[: 1 + updates])
        assert jax_trainer.training_log_csv(run) == "".join(log[: 1 + updates])
    assert [run.claim(c) for run, c in zip(killed, configs, strict=True)] == ["checkpoint"] * 2
    other = {**here, "cpu": "another CPU"}  # the cell resumed on another machine type
    monkeypatch.setattr(rundir, "machine_description", lambda: other)
    timings = train(killed)
    assert [t["resumed_at"] for t in timings] == [256 * resumed] * 2
    pieces = [{"from_step": 0, "machine": here}, {"from_step": 256 * resumed, "machine": other}]
    assert [t["trained_on"] for t in timings] == [pieces] * 2
    assert [t["checkpoints"] for t in timings] == [[256 * u for u in range(resumed + 1, 4)]] * 2
    # the total adds the killed process's time (from the checkpoint) to this one's
    for timing in timings:
        assert timing["train_seconds_total"] - before >= timing["train_seconds"] > 0
    for a, b in zip(whole, killed, strict=True):
        assert a.file("progress.csv").read_text() == b.file("progress.csv").read_text()
        assert a.training_state_path.read_text() == b.training_state_path.read_text()
        weights_a = jax_trainer_weights(a)
        weights_b = jax_trainer_weights(b)
        assert weights_a.keys() == weights_b.keys()
        for name in weights_a:
            assert (weights_a[name] == weights_b[name]).all(), name


def jax_trainer_weights(run: RunDir) -> dict:
    """The policy weights of a run's model.zip (read without unpickling)."""
    from lrpg.experiments.train import load_model

    return policy_weights(load_model(run.read_config(), run))


def policy_weights(model) -> dict:  # noqa: ANN001
    """A model's policy weights as arrays, by parameter name."""
    return {k: v.detach().numpy() for k, v in model.policy.state_dict().items()}


def test_a_cell_s_checkpoint_gives_its_agents_as_sb3_models(tmp_path):
    """``train_cell`` leaves each run's last checkpoint: the models read from it are the ones
    ``model.zip`` holds, weight for weight, whatever order the runs are passed in; runs that
    are not one cell's are refused."""
    from lrpg.experiments.runner import run_name

    configs = [resolve_run_config("lr_ppo_ku", ENV, seed, "quick", TINY) for seed in (0, 1)]
    runs = [RunDir(tmp_path / run_name("lr_ppo_ku", ENV, c.seed)) for c in configs]
    for run, config in zip(runs, configs, strict=True):
        run.path.mkdir(parents=True)
        run.claim(config)
    jax_trainer.train_cell(configs, runs)
    models = jax_trainer.checkpoint_models(runs[::-1])[::-1]
    for run, model in zip(runs, models, strict=True):
        saved = jax_trainer_weights(run)
        read = policy_weights(model)
        assert saved.keys() == read.keys()
        for name in saved:
            assert (saved[name] == read[name]).all(), name
        assert model.num_timesteps == 512
        state = json.loads(run.training_state_path.read_text())
        assert state["lexicographic_state"] == model.lexicographic_state.state_dict()
    with pytest.raises(ValueError, match=r"seeds \[0\] are not their cell's, \[0, 1\]"):
        jax_trainer.checkpoint_models(runs[:1])
    other = RunDir(tmp_path / "other")
    other.path.mkdir()
    other.claim(resolve_run_config("ppo", ENV, 0, "quick", TINY))
    with pytest.raises(ValueError, match="differ only in their seed"):
        jax_trainer.checkpoint_models([runs[0], other])
    with pytest.raises(ValueError, match="holds no JAX checkpoint"):
        jax_trainer.checkpoint_models([other])


@pytest.mark.slow
def test_an_sappo_cell_skips_the_attack_in_its_warm_up_and_trains_the_same_agents(
    tmp_path, monkeypatch
):
    """Chunks of one update: the first (256 steps, inside the warm-up's 1/3 of 768) runs the
    program without SA-PPO's attack; one chunk of all three cannot. Same weights, same log."""
    from lrpg.experiments.runner import run_name

    overrides = [*TINY, "n_timesteps=768"]  # 3 updates of 256 steps
    configs = [resolve_run_config("sa_ppo_k1", ENV, seed, "quick", overrides) for seed in (0, 1)]

    def train(root: Path, chunk: int) -> list[RunDir]:
        monkeypatch.setattr(jax_trainer, "CHUNK_UPDATES", chunk)
        runs = [RunDir(root / run_name("sa_ppo_k1", ENV, c.seed)) for c in configs]
        for run, config in zip(runs, configs, strict=True):
            run.path.mkdir(parents=True, exist_ok=True)
            run.claim(config)
        timings = jax_trainer.train_cell(configs, runs)
        assert timings[0]["checkpoints"] == ([256, 512, 768] if chunk == 1 else [768])
        return runs

    from lrpg.jax.onpolicy import OnPolicy

    compiled: list[tuple[int, bool]] = []  # what train_cell asked: (steps, skip the attack)

    asked = OnPolicy.sa_off_through

    def recording(self, num_timesteps):  # noqa: ANN001, ANN202
        compiled.append((num_timesteps, asked(self, num_timesteps)))
        return compiled[-1][1]

    monkeypatch.setattr(OnPolicy, "sa_off_through", recording)
    chunked = train(tmp_path / "chunked", chunk=1)
    assert compiled == [(256, True), (512, False), (768, False)]
    whole = train(tmp_path / "whole", chunk=3)
    for a, b in zip(chunked, whole, strict=True):
        assert a.file("progress.csv").read_text() == b.file("progress.csv").read_text()
        # train_cell leaves the last checkpoint (the sweep removes it): the same log, SA columns
        assert jax_trainer.checkpoint_progress_csv(a) == a.file("progress.csv").read_text()
        weights_a, weights_b = jax_trainer_weights(a), jax_trainer_weights(b)
        for name in weights_a:
            assert (weights_a[name] == weights_b[name]).all(), name
