"""The experiment end to end at toy size: real PyBullet walks on both fidelities, the study overrides
reaching MF-ES, final walks extended instead of redone when more are asked for, and the real optimum
refined on the fake robot and chosen by walks of its own."""
from __future__ import annotations

import json

import numpy as np
import pytest

from simreal.report.experiment import EVAL_SEED0, ExperimentConfig, run_experiment
from simreal.report.experiment_cli import main as experiment_main

TOY = dict(scenario="ankle2d", seeds=(0,), grid=2, grid_repeats=1, sim_repeats=1, max_iterations=3,
           min_iterations=1, max_real=1, es_real_trials=1, random_trials=1, jobs=2)


@pytest.mark.slow
def test_toy_experiment_runs_keeps_walks_and_applies_overrides(tmp_path, capsys) -> None:
    cfg = ExperimentConfig(**TOY, eval_walks=2, overrides=("safety.confidence=3.5", "safety.step=0.05"))
    first = run_experiment(cfg, tmp_path, log=lambda _: None)
    assert first["prior"]["safety"]["safe_confidence"] == 3.5 and first["prior"]["safety"]["safe_step"] == 0.05
    assert "--set safety.confidence=3.5" in first["prior"]["source"]
    runs = first["runs"]
    assert runs["mfes/0"]["real_trials"] <= 1 and runs["mfes/0"]["real_trials"] + runs["mfes/0"]["sim_trials"] == 3
    assert runs["es_real/0"]["real_trials"] == 1 and runs["random/0"]["real_trials"] == 1
    assert runs["mfes/0"]["stopped_by"] == "max_iterations" and runs["es_real/0"]["stopped_by"] == "budget"
    ev1 = json.loads((tmp_path / "evaluation.json").read_text())
    assert all(len(v["walks"]) == 2 for v in ev1.values())

    # the replay of MF-ES's decisions asks exactly the recorded trials, and a threshold that every F_t
    # passes stops the run as soon as min_iterations allows, one that none passes never
    from simreal.report.stop_replay import main as replay_main
    from simreal.report.stop_replay import load_prior, replay_decisions, stop_point

    rows = replay_decisions(tmp_path, cfg, load_prior(tmp_path, cfg), 0)
    assert len(rows) == 3 and all(r["reproduced"] for r in rows)
    assert all(r["filtered"] > 0 for r in rows)
    trace = json.loads((tmp_path / "runs" / "mfes_0.json").read_text())["trace"]
    assert stop_point(rows, trace, float("inf"), 1, 0) == 1 and stop_point(rows, trace, 0.0, 1, 0) is None
    assert stop_point(rows, trace, float("inf"), 2, 0) == 2
    assert replay_main([str(tmp_path), "--threshold", "1e9"]) == 0
    replayed = json.loads((tmp_path / "stop_replay_1e+09.json").read_text())
    floor = first["prior"]["min_real_trials"]  # the study's 12, capped by this toy's budget of 1
    assert replayed[0]["reproduced"] == 3 and replayed[0]["stop"] == stop_point(rows, trace, 1e9, 1, floor)
    assert replayed[0]["real_trials"] == (trace[replayed[0]["stop"] - 1] if replayed[0]["stop"] else trace[-1])["real"]
    # with the floor lifted, every F_t passes θ = 1e9 and the replay stops at min_iterations
    assert replay_main([str(tmp_path), "--threshold", "1e9", "--min-real-trials", "0"]) == 0
    unfloored = json.loads((tmp_path / "stop_replay_1e+09_floor0.json").read_text())
    assert unfloored[0]["stop"] == stop_point(rows, trace, 1e9, 1, 0) == 1

    more = ExperimentConfig(**TOY, eval_walks=3, overrides=cfg.overrides, refine_evals=3, refine_walks=2,
                            refine_starts=2, select_walks=2)
    second = run_experiment(more, tmp_path, log=lambda _: None)
    ev2 = json.loads((tmp_path / "evaluation.json").read_text())
    assert set(ev2) == set(ev1) | {"refined_optimum"}
    # the ground truth's choice: every set walked again on the selection seeds, which no other step uses,
    # and judged by all its walks
    stored = json.loads((tmp_path / "selection.json").read_text())
    selection, found_final = stored["selection_walks"], stored["refinements_final_walks"]
    assert set(ev1) <= set(selection) and all(len(selection[k]["walks"]) == 2 for k in ev1)

    def pooled(key: str, final: dict) -> float:
        return float(np.mean([w["cost"] for w in final[key]["walks"] + selection[key]["walks"]]))

    means = {k: pooled(k, ev2) for k in ev1}
    # the refinements: Nelder–Mead's first simplex (3 points in 2D) from each of the two best sets by
    # those walks (distinct gains), on the refinement's own seeds
    refined = second["refined_optimum"]
    starts = [r["start_set"] for r in refined["refinements"]]
    ranked = sorted(means, key=means.get)
    second_best = next(k for k in ranked if ev1[k]["params"] != ev1[ranked[0]]["params"])
    assert starts == [ranked[0], second_best]
    for r in refined["refinements"]:
        log = json.loads((tmp_path / f"refine_{r['start_set'].replace('/', '_')}.json").read_text())["evaluations"]
        assert len(log) == 3 and log[0]["params"] == r["start"] == ev1[r["start_set"]]["params"]
        assert r["cost"] == min(e["cost"] for e in log)  # the best point it walked, not the last
        key = f"refined_from/{r['start_set']}"
        assert len(found_final[key]["walks"]) == 3 and len(selection[key]["walks"]) == 2
        assert r["walked"]["mean"] == pytest.approx(pooled(key, found_final)) and r["walked"]["n"] == 5
    assert refined["walked"]["mean"] == min(r["walked"]["mean"] for r in refined["refinements"])
    assert ev2["refined_optimum"]["params"] == refined["params"] and len(ev2["refined_optimum"]["walks"]) == 3
    choice = second["ground_truth_choice"]
    assert choice["means"] == pytest.approx(means | {"refined_optimum": refined["walked"]["mean"]})
    assert choice["set"] == min(choice["means"], key=choice["means"].get)
    # chosen by all its walks, priced by its final walks: the seeds of every other set's figure
    assert second["targets"]["ground_truth"] == choice["set"]
    assert second["targets"]["ground_truth_cost"] == ev2[choice["set"]]["summary"]["mean"]
    assert second["targets"]["ground_truth_all_walks"] == pytest.approx(choice["means"][choice["set"]])
    from simreal.report.experiment import SELECT_SEED0, walks

    expert = ev1["expert"]["params"]
    assert walks("real", "ankle2d", expert, SELECT_SEED0 + 1, 1)[0]["cost"] == pytest.approx(
        selection["expert"]["walks"][1]["cost"])
    ev2.pop("refined_optimum")
    for key, v in ev2.items():
        assert v["walks"][:2] == ev1[key]["walks"]  # kept, not walked again
        assert len(v["walks"]) == 3 and v["walks"][2]["cost"] > 0
        assert v["summary"]["n"] == 3
    # the third walk is the one the seed EVAL_SEED0 + 2 gives: walking it alone reproduces it
    expert = ev2["expert"]
    assert walks("real", "ankle2d", expert["params"], EVAL_SEED0 + 2, 1)[0]["cost"] == pytest.approx(
        expert["walks"][2]["cost"])

    # stored walks the robot no longer walks (its code changed since) are refused, not mixed with new ones: the
    # second run above walked the expert's two stored walks again and went on; one changed here stops the third,
    # which leaves the stored walks as they were
    stored = json.loads((tmp_path / "evaluation.json").read_text())
    stored["expert"]["walks"][1]["cost"] += 0.5
    (tmp_path / "evaluation.json").write_text(json.dumps(stored))
    # (on the command line, with the flags of that run: an error that says what to delete, exit 2, no traceback)
    flags = ["--seeds", "1", "--grid", "2", "--grid-repeats", "1", "--sim-repeats", "1", "--max-iterations", "3",
             "--min-iterations", "1", "--max-real", "1", "--es-real-trials", "1", "--random-trials", "1",
             "--walks", "3", "--jobs", "2", "--refine", "3", "--refine-walks", "2", "--refine-starts", "2",
             "--select-walks", "2", "--set", "safety.confidence=3.5", "--set", "safety.step=0.05"]
    capsys.readouterr()
    assert experiment_main(["ankle2d", "--out", str(tmp_path), *flags]) == 2
    err = capsys.readouterr().err
    assert "error: the fake robot walks differently" in err and "1 of the expert's 3 walks changed (walk 1:" in err
    assert "Delete evaluation.json" in err
    assert "Traceback" not in err
    assert json.loads((tmp_path / "evaluation.json").read_text()) == stored


def test_experiment_cli_refuses_a_bad_override(tmp_path, capsys) -> None:
    assert experiment_main(["ankle2d", "--out", str(tmp_path), "--set", "safety.confidence=-1"]) == 2
    assert "safety.confidence" in capsys.readouterr().err
    assert experiment_main(["ankle2d", "--out", str(tmp_path), "--set", "safety.no_such_key=1"]) == 2
    assert "no_such_key" in capsys.readouterr().err
    assert not (tmp_path / "experiment.json").exists()
