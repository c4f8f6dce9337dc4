"""`simreal bench optimizer` end to end on tiny settings (real spawn pool, JSON and PNG outputs)."""
import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_bench_writes_json_and_plots(tmp_path):
    out = tmp_path / "bench"
    proc = subprocess.run(
        [sys.executable, "-m", "simreal.cli.main", "bench", "optimizer", "--functions", "forrester",
         "--seeds", "1", "--budget-scale", "0.1", "--dims", "1", "--n-obs", "10", "--repeats", "1",
         "--workers", "1", "--out", str(out), "--json"],
        capture_output=True, text=True, timeout=240,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert set(summary["efficiency"]["forrester"]) >= {"mfes", "sfes", "random", "budget"}
    assert summary["latency"]["rows"][0]["dim"] == 1 and summary["latency"]["rows"][0]["median_s"] > 0
    for name in ("summary.json", "efficiency.json", "latency.json", "efficiency_forrester.png", "latency.png"):
        assert (out / name).stat().st_size > 0
    runs = json.loads((out / "efficiency.json").read_text())["runs"]
    assert {r["method"] for r in runs} == {"mfes", "sfes", "random"}
    assert all(r["trace"][-1][0] <= 10.0 + 1e-9 for r in runs)  # nobody overspends the budget


def test_bench_refuses_bad_arguments(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "simreal.cli.main", "bench", "optimizer", "--functions", "rosenbrock",
         "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "unknown functions" in proc.stderr


def test_regret_grid_is_a_step_function_of_cumulative_cost():
    import numpy as np

    from simreal.optimizer.bench_efficiency import regret_on_grid

    trace = [(1.0, 5.0), (6.0, 2.0), (7.0, 0.5)]
    got = regret_on_grid(trace, np.array([0.0, 0.99, 1.0, 5.9, 6.0, 100.0]), initial=9.0)
    np.testing.assert_allclose(got, [9.0, 9.0, 5.0, 5.0, 2.0, 0.5])


def test_verdict_needs_mfes_no_worse_at_every_checkpoint():
    import numpy as np

    from simreal.optimizer.bench_efficiency import verdict

    def method(curve):
        return {"median": list(curve)}

    grid = np.linspace(0, 1, 101)
    good = {"mfes": method(10 ** (-4 * grid)), "sfes": method(10 ** (-2 * grid)), "random": method(np.ones(101))}
    assert verdict(good, 1e-6)["mfes_beats_both"]
    late = dict(good, mfes=method(np.where(grid < 0.3, 2.0, 1e-6)))  # worse than sfes at 25 %
    assert not verdict(late, 1e-6)["mfes_beats_both"]
    tie = dict(good, sfes=method(np.minimum(10 ** (-2 * grid), good["mfes"]["median"])))
    assert not verdict(tie, 1e-6)["mfes_beats_both"]
    assert verdict(tie, 0.5)["mfes_beats_both"] is False  # ties everywhere and no better on average
