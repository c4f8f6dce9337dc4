"""The experiment's arithmetic: grid interpolation, the prior from the grids, and the targets' verdicts
(the walking itself is exercised by `python -m simreal.report.experiment_cli`, too slow for a test)."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from simreal.report.experiment import interpolator, prior_from_grids
from simreal.report.experiment_targets import es_trials_to_reach, targets


def _grid(f, axes, walk_std=0.0, falls=0):
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
    return {"axes": [a.tolist() for a in axes], "points": mesh.tolist(), "cost": [float(f(x)) for x in mesh],
            "walk_std": [walk_std] * len(mesh), "falls": [falls] * len(mesh)}


def test_interpolator_is_exact_for_a_plane_and_hits_grid_values() -> None:
    axes = [np.linspace(0, 1.5, 7), np.linspace(0, 0.3, 5)]
    grid = _grid(lambda x: 3.0 + 2.0 * x[0] - 5.0 * x[1], axes)
    f = interpolator(grid)
    x = np.array([[0.33, 0.07], [1.2, 0.29], [0.0, 0.0]])
    assert f(x) == pytest.approx(3.0 + 2.0 * x[:, 0] - 5.0 * x[:, 1])
    bumpy = _grid(lambda x: (x[0] - 0.7) ** 2 + 10 * x[1] ** 2, axes)
    g = interpolator(bumpy)
    assert g(np.array(bumpy["points"])) == pytest.approx(bumpy["cost"])


def test_prior_from_grids_uses_means_spreads_and_repeat_noise() -> None:
    axes = [np.linspace(0, 1, 4), np.linspace(0, 1, 3)]
    sim = _grid(lambda x: 10 + 4 * x[0], axes, walk_std=1.2)
    real = _grid(lambda x: 13 + 4 * x[0] + 2 * x[1], axes, walk_std=2.0)
    p = prior_from_grids(sim, real, sim_repeats=4)
    js, jr = np.array(sim["cost"]), np.array(real["cost"])
    assert p["mean_sim"] == pytest.approx(js.mean()) and p["sigma_sim"] == pytest.approx(js.std())
    assert p["mean_error"] == pytest.approx((jr - js).mean()) and p["sigma_error"] == pytest.approx((jr - js).std())
    assert p["noise_sim"] == pytest.approx(1.2 / 2)  # a trial's mean over N = 4 repeats
    assert p["noise_error"] == pytest.approx(math.sqrt(2.0**2 - 0.6**2))  # σ²_real = σ²_sim + σ²_ε


def _set(mean, ci, stab=None, falls=0):
    return {"mean": mean, "ci95": ci, "std": ci, "n": 10, "stability_mean": mean - 1 if stab is None else stab,
            "falls": falls, "params": {}}


def test_targets_verdicts_follow_the_walks() -> None:
    ev = {"real_optimum": _set(20.0, 0.5), "expert": _set(25.0, 0.5, stab=24.0), "zero": _set(30.0, 0.8),
          "sim_optimal": _set(23.0, 0.5), "mfes/0": _set(20.8, 0.4, stab=19.8), "mfes/1": _set(22.5, 0.6),
          "mfes/2": _set(20.5, 0.4)}
    trace_mfes = [{"real": 3, "j_real": 24.0}, {"real": 8, "j_real": 21.0}]
    trace_es = [{"real": k, "j_real": 30.0 - k * 0.4} for k in range(1, 31)]  # reaches 21.42 at k = 22
    runs = {("mfes", 0): {"real_trials": 8, "sim_trials": 40, "real_falls": 0, "sim_falls": 3, "trace": trace_mfes},
            ("mfes", 1): {"real_trials": 12, "sim_trials": 30, "real_falls": 1, "sim_falls": 0, "trace": trace_mfes,
                          "refused_by_check": [{"x": [0.9, 0.1], "falls": 2, "walks": 8, "trials": 40}] * 3},
            ("es_real", 0): {"real_trials": 30, "trace": trace_es},
            # seed 2: MF-ES got to its final level after 4 of its 25 real trials; ES never did in 30
            ("mfes", 2): {"real_trials": 25, "sim_trials": 100, "real_falls": 0, "sim_falls": 0,
                          "trace": [{"real": 1, "j_real": 30.0}, {"real": 4, "j_real": 20.1},
                                    {"real": 25, "j_real": 20.0}]},
            ("es_real", 2): {"real_trials": 30, "trace": [{"real": k, "j_real": 25.0} for k in range(1, 31)]},
            ("random", 0): {"real_falls": 2}}
    out = targets({"evaluation": ev}, runs, dim=2)
    s0, s1, s2 = out["mfes"]
    assert s0["within_5pct_of_optimum"] and not s1["within_5pct_of_optimum"]  # 20.8 ≤ 21 < 22.5
    assert s0["better_than_expert_beyond_ci"] and s0["better_than_sim_optimal_beyond_ci"]  # 4.2 > 0.9, 2.2 > 0.9
    assert s1["better_than_expert_beyond_ci"] and not s1["better_than_sim_optimal_beyond_ci"]  # 0.5 < 1.1
    assert s0["improvement_over_expert_pct"] == pytest.approx(100 * (1 - 20.8 / 25.0))
    assert s0["improvement_over_expert_no_penalty_pct"] == pytest.approx(100 * (1 - 19.8 / 24.0))
    assert s0["es_real_trials_to_same_cost"] == es_trials_to_reach(trace_es, 21.0 * 1.02) == 22
    assert s0["mfes_real_trials_to_same_cost"] == 8
    assert s0["at_most_half_of_es"] and s0["spent_at_most_half_of_es"]  # 8 ≤ 11
    # needed 4 against ES's > 30 (counted 31): half of it; but the 25 it spent are more than 15.5
    assert s2["mfes_real_trials_to_same_cost"] == 4 and s2["es_real_trials_to_same_cost"] is None
    assert s2["at_most_half_of_es"] and not s2["spent_at_most_half_of_es"]
    assert "es_real_trials_to_same_cost" not in s1  # no real-only ES run with seed 1
    assert out["range_zero_to_optimum_pct"] == pytest.approx(100 * (1 - 20 / 30))
    assert out["most_possible_over_expert_pct"] == pytest.approx(20.0)
    assert out["sim_optimal_over_optimum_pct"] == pytest.approx(15.0) and out["gap_matters"]
    assert out["random_search_falls"] == {"random/0": 2} and out["mfes_real_falls"] == 1
    assert out["mfes_refused_by_check"] == 3  # seed 1's; the runs without a check have no list
    assert out["real_falls_by_method"] == {
        "mfes": {"falls": 1, "real_trials": 45, "seeds": 3, "seeds_without_a_fall": 2},
        "random": {"falls": 2, "real_trials": 0, "seeds": 1, "seeds_without_a_fall": 0}}  # es_real: no counts
    assert out["seeds_within_5pct_of_optimum"] == "2/3" and out["seeds_at_most_half_of_es"] == "2/3"
    assert out["seeds_spent_at_most_half_of_es"] == "1/3"
    assert es_trials_to_reach(trace_es, 10.0) is None


def test_at_most_half_of_es_at_its_own_cost_counts_a_recommendation_short_of_the_optimum() -> None:
    ev = {"real_optimum": _set(20.0, 0.5), "expert": _set(25.0, 0.5), "zero": _set(30.0, 0.8),
          "sim_optimal": _set(23.0, 0.5), "mfes/0": _set(22.5, 0.6), "mfes/1": _set(22.5, 0.6)}
    trace_es = [{"real": k, "j_real": 30.0 - k * 0.4} for k in range(1, 31)]  # ≤ 22.44 from k = 19
    runs = {("mfes", 0): {"real_trials": 12, "sim_trials": 30, "real_falls": 0, "sim_falls": 0,
                          "trace": [{"real": 3, "j_real": 25.0}, {"real": 9, "j_real": 22.0}]},
            ("mfes", 1): {"real_trials": 12, "sim_trials": 30, "real_falls": 0, "sim_falls": 0,
                          "trace": [{"real": 3, "j_real": 25.0}, {"real": 10, "j_real": 22.0}]},
            ("es_real", 0): {"real_trials": 30, "trace": trace_es},
            ("es_real", 1): {"real_trials": 30, "trace": trace_es}}
    out = targets({"evaluation": ev}, runs, dim=2)
    s0, s1 = out["mfes"]
    assert s0["es_real_trials_to_same_cost"] == 19 and not s0["within_5pct_of_optimum"]  # 22.5 > 21
    assert not s0["at_most_half_of_es"] and s0["at_most_half_of_es_at_its_own_cost"]  # 9 ≤ 9.5
    assert not s1["at_most_half_of_es_at_its_own_cost"]  # 10 > 9.5
    assert out["seeds_at_most_half_of_es_at_its_own_cost"] == "1/2" and out["seeds_at_most_half_of_es"] == "0/2"


def test_a_refined_optimum_is_the_ground_truth_only_when_its_walks_are_better() -> None:
    base = {"real_optimum": _set(24.0, 1.0), "expert": _set(29.0, 1.0), "zero": _set(32.0, 1.0),
            "sim_optimal": _set(31.0, 1.0), "mfes/0": _set(24.8, 1.0)}
    runs = {("mfes", 0): {"real_trials": 25, "sim_trials": 125, "real_falls": 0, "sim_falls": 0, "trace": []}}
    # grid optimum 24.0: MF-ES's 24.8 is within 5 % (25.2)
    out = targets({"evaluation": base}, runs, dim=2)
    assert out["ground_truth"] == "real_optimum" and out["mfes"][0]["within_5pct_of_optimum"]
    # a refined optimum that walked 23.0 becomes the ground truth: 24.8 > 24.15 is no longer within 5 %
    better = dict(base, refined_optimum=_set(23.0, 1.0))
    out = targets({"evaluation": better}, runs, dim=2)
    assert out["ground_truth"] == "refined_optimum" and out["ground_truth_cost"] == 23.0
    assert not out["mfes"][0]["within_5pct_of_optimum"]
    assert out["most_possible_over_expert_pct"] == pytest.approx(100 * (1 - 23.0 / 29.0))
    # one that walked worse than the grid's does not replace it
    worse = dict(base, refined_optimum=_set(24.5, 1.0))
    assert targets({"evaluation": worse}, runs, dim=2)["ground_truth"] == "real_optimum"


def test_the_ground_truth_is_the_set_its_search_chose_priced_by_its_final_walks() -> None:
    ev = {"real_optimum": _set(24.0, 1.0), "expert": _set(29.0, 1.0), "zero": _set(32.0, 1.0),
          "sim_optimal": _set(31.0, 1.0), "mfes/0": _set(24.8, 1.0), "es_real/0": _set(23.5, 1.0),
          "refined_optimum": _set(23.9, 1.0)}
    runs = {("mfes", 0): {"real_trials": 25, "sim_trials": 125, "real_falls": 0, "sim_falls": 0, "trace": []}}
    # the search chose the refined gains by all their walks (60: 23.0), though real-only ES's 30 final
    # walks came out lower: the final walks alone do not choose; they price, on every set's seeds
    choice = {"set": "refined_optimum", "summary": {"n": 60, "mean": 23.0, "ci95": 0.6}}
    out = targets({"evaluation": ev, "ground_truth_choice": choice}, runs, dim=2)
    assert out["ground_truth"] == "refined_optimum" and out["ground_truth_cost"] == 23.9
    assert out["ground_truth_all_walks"] == 23.0 and out["ground_truth_ci95"] == 1.0
    assert out["mfes"][0]["within_5pct_of_optimum"]  # 24.8 ≤ 1.05 · 23.9 = 25.095
    assert out["most_possible_over_expert_pct"] == pytest.approx(100 * (1 - 23.9 / 29.0))
    out = targets({"evaluation": ev, "ground_truth_choice": dict(choice, set="es_real/0")}, runs, dim=2)
    assert out["ground_truth_cost"] == 23.5 and not out["mfes"][0]["within_5pct_of_optimum"]  # 24.8 > 24.675


def test_the_harness_builds_the_optimizer_the_daemon_builds_from_the_same_study() -> None:
    """`simreal experiment --set KEY=VALUE` must reach MF-ES as `simreal run --set` does (the harness once
    dropped model.representers, model.hyperparameters and termination.velocity without a word)."""
    from simreal.optimizer.daemon import make_optimizer
    from simreal.report.experiment import ExperimentConfig, _optimizer, load_scenario_study, model_settings
    from simreal.workers.gait.scenarios import get_scenario

    overrides = ("model.hyperparameters=fit", "model.representers=40", "termination.velocity=0.8",
                 "model.noise_error=3.3", "safety.step=0.12")
    cfg = ExperimentConfig(scenario="ankle2d", overrides=overrides, max_iterations=150)
    settings = model_settings(cfg, {}, {})
    harness = _optimizer(cfg, list(get_scenario("ankle2d").bounds.values()), settings, 0, dict(settings["costs"]))
    daemon = make_optimizer(load_scenario_study("ankle2d", overrides), 0)
    for opt in (harness, daemon):
        assert (opt.hyperparameters, opt.n_representers, opt.termination.velocity) == ("fit", 40, 0.8)
    assert repr(harness.prior_kernel) == repr(daemon.prior_kernel)  # the noise 3.3 in both
    assert harness.safety.step == daemon.safety.step == 0.12


def test_a_cached_method_run_made_with_other_settings_is_refused(tmp_path) -> None:
    from simreal.report.experiment import ExperimentConfig, cached_run, run_key

    cfg = ExperimentConfig(scenario="ankle2d", max_iterations=150, overrides=("safety.step=0.1",))
    path = tmp_path / "mfes_0.json"
    assert cached_run(path, run_key(cfg, "mfes")) is None
    path.write_text(json.dumps({"final": {"ankle_tilt.p": 0.5}, "key": run_key(cfg, "mfes")}))
    assert cached_run(path, run_key(cfg, "mfes"))["final"] == {"ankle_tilt.p": 0.5}
    for changed in (replace(cfg, max_iterations=200), replace(cfg, overrides=("safety.step=0.14",)),
                    replace(cfg, threshold=0.002)):
        with pytest.raises(ValueError, match="made with other settings"):
            cached_run(path, run_key(changed, "mfes"))
    # the baselines are kept across variants of the MF-ES study, not across their own budgets
    assert run_key(replace(cfg, overrides=()), "es_real") == run_key(cfg, "es_real")
    assert run_key(replace(cfg, es_real_trials=40), "es_real") != run_key(cfg, "es_real")
    assert run_key(replace(cfg, random_trials=10), "random") != run_key(cfg, "random")
    said = []
    path.write_text(json.dumps({"final": {"ankle_tilt.p": 0.4}}))  # an older run, without a key
    assert cached_run(path, run_key(cfg, "mfes"), said.append)["final"] == {"ankle_tilt.p": 0.4}
    assert "no settings recorded" in said[0]
