"""The report built from the ledgers of short runs of the real system (`simreal run` in a subprocess:
broker, workers, fake robot and optimizer over Zenoh on loopback), checked against the ledger itself."""
from __future__ import annotations

import json
import socket
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from report_markdown import run_rows
from simreal.cli.main import main as simreal_main

pytestmark = pytest.mark.slow

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
GAIT_STUDY = """
name = "ankle2d_ci"
description = "ankle2d with a 2 s walk and a small budget (report tests)"
[task]
kind = "gait"
scenario = "ankle2d"
sequence = { on_spot_s = 1.0, forward_s = 1.0 }
[parameters]
"ankle_tilt.p" = [0.0, 1.5]
"ankle_tilt.d" = [0.0, 0.3]
[fidelities.sim]
repeats = 1
[fidelities.real]
cost = 11.0
[model]
mean_sim = 5.0
mean_error = 0.0
sigma_sim = 3.0
sigma_error = 1.0
noise_sim = 0.3
noise_error = 0.3
[termination]
min_iterations = 4
max_iterations = 9
[safety]
max_fall_probability = 1.0
[budget]
max_sim_trials = 5  # so that the robot walks within the 9 iterations
"""


GAIT4D_STUDY = (GAIT_STUDY.replace('name = "ankle2d_ci"', 'name = "arm_ankle4d_ci"')
                .replace('scenario = "ankle2d"', 'scenario = "arm_ankle4d"')
                .replace("min_iterations = 4", "min_iterations = 4\nthreshold = 1e-9  # the robot's turn comes")
                .replace('"ankle_tilt.p" = [0.0, 1.5]', '"arm_swing.p" = [0.0, 6.0]\n"arm_swing.d" = [0.0, 1.5]\n'
                         '"ankle_tilt.p" = [0.0, 1.5]'))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(out: Path, *args: str) -> None:
    cmd = [sys.executable, "-m", "simreal.cli.main", "run", *args, "--out", str(out), "--no-display", "--no-report",
           "--port", str(_free_port())]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


def _study_run(tmp_path_factory, name: str, study_text: str) -> Path:
    """A short `simreal run` of the study in `study_text` (one sim worker); returns its run folder."""
    base = tmp_path_factory.mktemp(name)
    study = base / f"{name}.toml"
    study.write_text(study_text)
    out = base / "run"
    _run(out, str(study), "--sim-workers", "1")
    return out


@pytest.fixture(scope="module")
def gait_run(tmp_path_factory) -> Path:
    return _study_run(tmp_path_factory, "ankle2d_ci", GAIT_STUDY)


@pytest.fixture(scope="module")
def gait4d_run(tmp_path_factory) -> Path:
    return _study_run(tmp_path_factory, "arm_ankle4d_ci", GAIT4D_STUDY)


@pytest.fixture(scope="module")
def function_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("forrester") / "run"
    _run(out, "forrester", "--set", "termination.max_iterations=8", "--set", "termination.min_iterations=4",
         "--function-delay", "0.05", "0.2")
    return out


def _ledger_counts(run_dir: Path) -> dict:
    db = sqlite3.connect(f"file:{run_dir / 'ledger.sqlite'}?mode=ro", uri=True)
    try:
        rows = db.execute("SELECT fidelity, state, fell FROM trials").fetchall()
    finally:
        db.close()
    out = {"done": {"sim": 0, "real": 0}, "falls": {"sim": 0, "real": 0}}
    for fidelity, state, fell in rows:
        if state == "done":
            out["done"][fidelity] += 1
            out["falls"][fidelity] += int(bool(fell))
    return out


def _figures(report: str, run_dir: Path) -> list[Path]:
    import re

    return [run_dir / m for m in re.findall(r"^!\[.*\]\((figures/[^)]+\.png)\)$", report, re.M)]


def _assert_pngs(paths: list[Path]) -> None:
    assert paths
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, p
        width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
        assert data[12:16] == b"IHDR" and width > 100 and height > 100, p


def _assert_counts_match(report: str, run_dir: Path) -> None:
    counts, table = _ledger_counts(run_dir), run_rows(report)
    for fid in ("sim", "real"):
        assert table[f"{fid} trials done"].split()[0] == str(counts["done"][fid])
        assert table[f"falls in {fid} trials"] == str(counts["falls"][fid])
    assert table["iterations (results told)"] == str(counts["done"]["sim"] + counts["done"]["real"])
    result = json.loads((run_dir / "result.json").read_text()) if (run_dir / "result.json").exists() else {}
    if "refused_by_check" in result:
        assert table["real candidates refused by the safety check"] == str(len(result["refused_by_check"]))


def _assert_timing_matches(report: str, run_dir: Path) -> None:
    """The real trials' late-cycle row sums what the robot worker recorded per trial in the ledger."""
    import json

    db = sqlite3.connect(f"file:{run_dir / 'ledger.sqlite'}?mode=ro", uri=True)
    try:
        rows = [json.loads(c) for (c,) in db.execute(
            "SELECT components FROM trials WHERE fidelity = 'real' AND state = 'done'")]
    finally:
        db.close()
    assert rows and all(r["cycles"] >= 200 for r in rows), rows  # a 2 s walk at 100 Hz, and its ramp
    late, cycles = sum(r["late_cycles"] for r in rows), sum(r["cycles"] for r in rows)
    row = run_rows(report)["real trials' 100 Hz cycles late"]
    assert row.startswith(f"{late:.0f} of {cycles:.0f} ("), row
    assert f"{sum(r['late_cycles'] > 0 for r in rows)} of {len(rows)} trials had any" in row, row


def test_gait_report_figures_counts_and_improvements(gait_run: Path) -> None:
    assert simreal_main(["report", str(gait_run), "--walks", "3"]) == 0
    report = (gait_run / "report.md").read_text()
    figures = _figures(report, gait_run)
    names = {p.name for p in figures}
    assert {"posterior.png", "entropy.png", "costs.png", "recommendation.png", "phase.png", "d_bar.png"} <= names
    _assert_pngs(figures)
    _assert_counts_match(report, gait_run)
    _assert_timing_matches(report, gait_run)

    # the improvement figures in the report are the ones the recorded walks give
    ev = json.loads((gait_run / "evaluation.json").read_text())
    assert ev["walks"] == 3 and set(ev["sets"]) == {"recommended", "expert", "zero"}
    result = json.loads((gait_run / "result.json").read_text())
    assert ev["sets"]["recommended"]["params"] == pytest.approx(result["recommendation"]["params"])
    rec = ev["sets"]["recommended"]["walks"]
    assert [w["seed"] for w in rec] == [w["seed"] for w in ev["sets"]["expert"]["walks"]]  # common seeds
    for ref in ("expert", "zero"):
        walks = ev["sets"][ref]["walks"]
        j_rec, j_ref = np.mean([w["cost"] for w in rec]), np.mean([w["cost"] for w in walks])
        s_rec = np.mean([w["cost"] - w["penalty"] for w in rec])
        s_ref = np.mean([w["cost"] - w["penalty"] for w in walks])
        expected_j, expected_s = 100 * (1 - j_rec / j_ref), 100 * (1 - s_rec / s_ref)
        assert ev["improvement"][ref]["cost"] == pytest.approx(expected_j)
        assert ev["improvement"][ref]["stability"] == pytest.approx(expected_s)
        assert f"| {ref} | {expected_j:.1f} % | {expected_s:.1f} % |" in report
        std = np.std([w["cost"] for w in walks], ddof=1)
        assert f"{j_ref:.3f} ± {std:.3f}" in report

    # the model's prediction at the recommendation set against what it walked
    pred = result["recommendation"]["predicted_cost"]
    j_rec = np.mean([w["cost"] for w in rec])
    assert f"predicted J_real = {pred:.2f} ± {result['recommendation']['predicted_std']:.2f}" in report
    assert f"its walks gave {j_rec:.2f}, {j_rec - pred:+.2f}" in report

    # a second report reuses the walks: evaluation.json is not rewritten
    stamp = (gait_run / "evaluation.json").stat().st_mtime_ns
    assert simreal_main(["report", str(gait_run), "--walks", "3"]) == 0
    assert (gait_run / "evaluation.json").stat().st_mtime_ns == stamp
    # a folder kept without its traces walks again (the phase plots need them), on the same seeds
    before = json.loads((gait_run / "evaluation.json").read_text())
    (gait_run / "evaluation_traces.npz").unlink()
    assert simreal_main(["report", str(gait_run), "--walks", "3"]) == 0
    assert (gait_run / "evaluation_traces.npz").is_file()
    assert "figures/phase.png" in (gait_run / "report.md").read_text()
    again = json.loads((gait_run / "evaluation.json").read_text())
    assert [w["cost"] for w in again["sets"]["recommended"]["walks"]] == pytest.approx(
        [w["cost"] for w in before["sets"]["recommended"]["walks"]])
    # --no-walks: the report without the evaluation section
    assert simreal_main(["report", str(gait_run), "--no-walks"]) == 0
    quick = (gait_run / "report.md").read_text()
    assert "Skipped (`--no-walks`)" in quick and "phase.png" not in quick


def test_4d_report_slices_the_posterior_through_the_recommendation(gait4d_run: Path) -> None:
    assert simreal_main(["report", str(gait4d_run), "--walks", "2"]) == 0
    report = (gait4d_run / "report.md").read_text()
    figures = _figures(report, gait4d_run)
    _assert_pngs(figures)
    _assert_counts_match(report, gait4d_run)
    data = (gait4d_run / "figures" / "posterior.png").read_bytes()
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert height > width  # two slices (arm P–D, ankle P–D), mean and std each: four rows of three columns
    assert _ledger_counts(gait4d_run)["done"]["real"] > 0  # the real-trials-only column has data
    result = json.loads((gait4d_run / "result.json").read_text())
    ev = json.loads((gait4d_run / "evaluation.json").read_text())
    assert set(ev["sets"]["recommended"]["params"]) == {"arm_swing.p", "arm_swing.d", "ankle_tilt.p", "ankle_tilt.d"}
    assert ev["sets"]["recommended"]["params"] == pytest.approx(result["recommendation"]["params"])


def test_function_report_degrades_to_1d(function_run: Path) -> None:
    assert simreal_main(["report", str(function_run)]) == 0
    report = (function_run / "report.md").read_text()
    figures = _figures(report, function_run)
    _assert_pngs(figures)
    assert "phase.png" not in report and not (function_run / "evaluation.json").exists()
    assert "f_real at the recommendation" in report
    _assert_counts_match(report, function_run)
    assert "real trials' 100 Hz cycles late" not in run_rows(report)  # a function has no 100 Hz loop


def test_bad_folder_is_a_clear_error(tmp_path: Path, capsys) -> None:
    assert simreal_main(["report", str(tmp_path / "nowhere")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    (tmp_path / "study.toml").write_text("name = 'x'\n")
    assert simreal_main(["report", str(tmp_path)]) == 2
    assert "no ledger.sqlite" in capsys.readouterr().err
    (tmp_path / "ledger.sqlite").write_bytes(b"not a database at all, just bytes" * 10)
    (tmp_path / "study.toml").write_text((Path(__file__).parents[2] / "studies" / "forrester.toml").read_text())
    assert simreal_main(["report", str(tmp_path)]) == 2
    assert "cannot read the ledger" in capsys.readouterr().err
    assert (tmp_path / "ledger.sqlite").read_bytes().startswith(b"not a database")  # nothing lost
