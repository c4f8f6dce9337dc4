"""`simreal experiment --reuse DIR`: an MF-ES run that takes an earlier run's trials where it asks the same
ones is the run a fresh start would make, at toy size with real PyBullet walks on both fidelities."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from simreal.report.experiment import ExperimentConfig, dense_grid, model_settings, run_method

TOY = ExperimentConfig(scenario="ankle2d", seeds=(0,), grid=2, grid_repeats=1, sim_repeats=1, max_iterations=3,
                       min_iterations=1, max_real=1, jobs=1, methods=("mfes",))


def _run(cfg: ExperimentConfig, grids: dict, folder: Path | None = None) -> dict:
    result = run_method(("mfes", cfg, model_settings(cfg, grids["sim"], grids["real"]), grids["real"], 0))
    if folder is not None:
        (folder / "runs").mkdir(parents=True, exist_ok=True)
        (folder / "runs" / "mfes_0.json").write_text(json.dumps(result))
    return result


@pytest.mark.slow
def test_a_reused_run_is_the_fresh_run_and_refuses_walks_that_changed(tmp_path) -> None:
    grids = {k: dense_grid(k, TOY, tmp_path) for k in ("sim", "real")}
    short = _run(TOY, grids, tmp_path / "short")  # 3 trials
    longer = dataclasses.replace(TOY, max_iterations=5)
    fresh = _run(longer, grids)
    assert len(short["trials"]) == 3 and len(fresh["trials"]) == 5
    assert fresh["trials"][:3] == short["trials"]  # the longer run shares the short one's trials
    assert fresh["reused_trials"] == 0

    extended = _run(dataclasses.replace(longer, reuse=str(tmp_path / "short")), grids)
    assert extended["reused_trials"] == 3
    assert extended["trials"] == fresh["trials"] and extended["trace"] == fresh["trace"]
    assert extended["final"] == fresh["final"]

    # a recorded trial at another point (here: moved by hand) ends the reuse there; the rest is walked
    moved = json.loads((tmp_path / "short" / "runs" / "mfes_0.json").read_text())
    moved["trials"][2]["x"] = [v * 0.5 for v in moved["trials"][2]["x"]]
    moved["trials"][2]["cost"] = 1e6  # would poison the run if it were taken
    (tmp_path / "moved" / "runs").mkdir(parents=True)
    (tmp_path / "moved" / "runs" / "mfes_0.json").write_text(json.dumps(moved))
    diverged = _run(dataclasses.replace(longer, reuse=str(tmp_path / "moved")), grids)
    assert diverged["reused_trials"] == 2 and diverged["trials"] == fresh["trials"]

    # walks that no longer come out as recorded (a changed robot or simulator) are an error, not a mix
    changed = json.loads((tmp_path / "short" / "runs" / "mfes_0.json").read_text())
    changed["trials"][0]["cost"] += 0.5
    (tmp_path / "changed" / "runs").mkdir(parents=True)
    (tmp_path / "changed" / "runs" / "mfes_0.json").write_text(json.dumps(changed))
    with pytest.raises(RuntimeError, match="cannot be reused"):
        _run(dataclasses.replace(longer, reuse=str(tmp_path / "changed")), grids)


def test_reuse_needs_a_folder_of_runs(tmp_path, capsys) -> None:
    from simreal.report.experiment_cli import main

    assert main(["ankle2d", "--out", str(tmp_path / "out"), "--reuse", str(tmp_path / "nothing")]) == 2
    assert "has no runs/ folder" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
