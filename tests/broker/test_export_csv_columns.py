"""`simreal trials export` (CSV) gives the parameters in the study's order, as every other view does
(`ankle_tilt.p` before `ankle_tilt.d`); they came out alphabetical, K_D before K_P. The shipped run's
ledger, read directly (no broker)."""
from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

from simreal.broker.trials_cli import LedgerReader
from simreal.studies import load_study

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d" / "ledger.sqlite"


def test_csv_export_has_the_studys_parameter_order_and_every_trials_values() -> None:
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "trials", "export", "--ledger", str(SHIPPED)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    rows = list(csv.reader(io.StringIO(out.stdout)))
    head, body = rows[0], rows[1:]
    names = list(load_study("ankle2d").param_names)
    assert names == ["ankle_tilt.p", "ankle_tilt.d"]  # the order this test is about: not alphabetical
    at = head.index("duration") + 1
    assert head[at:at + len(names)] == names
    records = {r.trial_id: r for r in LedgerReader(str(SHIPPED)).trials()}
    assert len(body) == len(records) > 0
    for row in body:
        params = records[row[0]].params
        assert [float(v) for v in row[at:at + len(names)]] == [params[n] for n in names]
