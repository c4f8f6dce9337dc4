"""`simreal bench serial` smoke test (the figures themselves are the benchmark's, not a test's)."""
from __future__ import annotations

import json
import subprocess
import sys


def test_bench_serial_prints_its_figures():
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "bench", "serial", "--json", "--cycles", "50",
                          "--backend", "simple"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert {"period_ms_median", "jitter_ms_p99", "bytes_per_cycle"} <= set(result)
    assert result["bytes_per_cycle"] == 371  # 70 request + 193 replies + 108 sync write, every cycle
    assert result["cycles"] == 50 and result["checksum_errors"] == 0
