"""``lrpg reevaluate``: trained agents scored again under a changed protocol, into another
directory, without retraining and without touching the source."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from lrpg.cli import main
from lrpg.experiments.reevaluate import protocol_changes, reevaluate
from lrpg.experiments.rundir import RunDir
from lrpg.experiments.runner import SweepSpec, run_sweep

LAVAGAP = "MiniGrid-LavaGapS6-v0"
TINY = [
    "n_timesteps=256",
    "n_steps=32",
    "batch_size=32",
    "n_epochs=1",
    "n_envs=2",
    "protocol.n_episodes=3",
    "protocol.conditions=[clean,T1]",
]


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("source") / "sweep"
    spec = SweepSpec(preset="quick", methods=["ppo"], envs=[LAVAGAP], seeds=[0], overrides=TINY)
    assert [r["status"] for r in run_sweep(out, spec, workers=1, progress=False)] == ["completed"]
    return out


def test_the_same_protocol_gives_the_same_scores_and_the_source_is_untouched(
    sweep: Path, tmp_path: Path
):
    before = _digests(sweep)
    out = tmp_path / "again"
    (result,) = reevaluate([sweep], out, ["protocol.deterministic=true"])  # the source's value
    assert result["status"] == "completed" and result["resumed_from"] == "trained"
    name = f"{LAVAGAP}__ppo__s0"
    source, copy = RunDir(sweep / name), RunDir(out / name)
    assert copy.read_evaluation()["conditions"] == source.read_evaluation()["conditions"]
    assert copy.model_path.read_bytes() == source.model_path.read_bytes()
    assert copy.read_config() == source.read_config()
    assert _digests(sweep) == before
    # run again: evaluated already, skipped
    (again,) = reevaluate([sweep], out, ["protocol.deterministic=true"])
    assert again["status"] == "skipped"


def test_sampled_actions_are_one_protocol_change_away(sweep: Path, tmp_path: Path, capsys):
    out = tmp_path / "stochastic"
    code = main(
        [
            "reevaluate",
            str(sweep),
            "--out",
            str(out),
            "--set",
            "protocol.deterministic=false",
            "--no-progress",
        ]
    )
    assert code == 0 and "completed" in capsys.readouterr().out
    copy = RunDir(out / f"{LAVAGAP}__ppo__s0")
    assert copy.is_complete and copy.read_config()["protocol"]["deterministic"] is False
    stored = copy.read_config()
    stored["protocol"]["deterministic"] = True
    assert stored == RunDir(sweep / f"{LAVAGAP}__ppo__s0").read_config()  # nothing else changed
    assert set(copy.read_evaluation()["conditions"]) == {"clean", "T1"}
    # the same destination with another protocol is refused, nothing overwritten
    evaluation = copy.evaluation_path.read_text()
    with pytest.raises(ValueError, match="different config"):
        reevaluate([sweep], out, ["protocol.n_episodes=4"])
    assert copy.evaluation_path.read_text() == evaluation


def test_only_the_protocol_may_change(sweep: Path, tmp_path: Path):
    for bad in ("n_timesteps=512", "ppo:gamma=0.9", "method_options.kt_gradient=clean"):
        with pytest.raises(ValueError, match="changes only the evaluation protocol"):
            reevaluate([sweep], tmp_path / "out", [bad])
    with pytest.raises(ValueError, match="at least one"):
        protocol_changes([])
    with pytest.raises(ValueError, match="n_episodes"):
        reevaluate([sweep], tmp_path / "out", ["protocol.n_episodes=0"])
    with pytest.raises(ValueError, match="no trained runs"):
        reevaluate([tmp_path], tmp_path / "out", ["protocol.deterministic=false"])
    assert not (tmp_path / "out").exists()  # every refusal before anything was written
    assert protocol_changes(["protocol.deterministic=false", "protocol.n_episodes=5"]) == {
        "deterministic": False,
        "n_episodes": 5,
    }


def test_a_copied_model_that_was_replaced_is_refused(sweep: Path, tmp_path: Path):
    out = tmp_path / "out"
    reevaluate([sweep], out, ["protocol.n_episodes=2"])
    copy = RunDir(out / f"{LAVAGAP}__ppo__s0")
    copy.model_path.write_bytes(b"not the model")
    with pytest.raises(ValueError, match="other files"):
        reevaluate([sweep], out, ["protocol.n_episodes=2"])
    assert json.loads((sweep / f"{LAVAGAP}__ppo__s0" / "TRAINED").read_text())["files"]


def test_a_marker_naming_a_file_outside_the_run_is_refused(sweep: Path, tmp_path: Path):
    """A run directory from elsewhere cannot make the copy read or write outside the run."""
    import shutil

    source = tmp_path / "foreign"
    shutil.copytree(sweep, source)
    marker = source / f"{LAVAGAP}__ppo__s0" / "TRAINED"
    payload = json.loads(marker.read_text())
    payload["files"]["../../stolen"] = payload["files"]["model.zip"]
    marker.write_text(json.dumps(payload))
    with pytest.raises(ValueError, match="not a file name in the run"):
        reevaluate([source], tmp_path / "out", ["protocol.deterministic=false"])
    assert not (tmp_path / "out").exists() and not (tmp_path / "stolen").exists()
