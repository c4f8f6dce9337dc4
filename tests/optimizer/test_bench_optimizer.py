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
