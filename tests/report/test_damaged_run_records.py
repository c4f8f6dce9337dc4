"""The report of run folders whose records the report cannot take as they are, built from a copy of the shipped
run (report/results/run_ankle2d, never edited in place): a result.json that is valid JSON but garbled or of
another study, a study.toml that is not the ledger's, NaN, inf or text where the ledger holds numbers (the
protocol's free-form maps, `components` and `meta`, keep non-finite floats). Each gives a report that names
what it left out, or an `error:` line with exit code 2: never a traceback, never a sum that came out nan."""
from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from report_markdown import run_rows
from simreal.cli.main import main as simreal_main
from simreal.report import plots_progress
from simreal.report.run_data import load_run

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d"


def _run_copy(tmp_path: Path, result: dict | None = None) -> Path:
    """ledger.sqlite and study.toml of the shipped run; result.json as given (none without)."""
    out = tmp_path / "run"
    out.mkdir()
    for name in ("ledger.sqlite", "study.toml"):
        shutil.copy(SHIPPED / name, out / name)
    if result is not None:
        (out / "result.json").write_text(json.dumps(result))
    return out


def _edit_json_column(run_dir: Path, column: str, seq: int, **values) -> str:
    """Set keys of one trial's JSON column (NaN and inf as Python's json writes them); returns its trial_id."""
    db = sqlite3.connect(run_dir / "ledger.sqlite")
    try:
        trial_id, text = db.execute(f"SELECT trial_id, {column} FROM trials WHERE seq = ?", (seq,)).fetchone()
        data = json.loads(text) | values
        db.execute(f"UPDATE trials SET {column} = ? WHERE seq = ?", (json.dumps(data), seq))
        db.commit()
    finally:
        db.close()
    return trial_id


def _shipped_result() -> dict:
    return json.loads((SHIPPED / "result.json").read_text())


@pytest.mark.parametrize("change", [
    {"recommendation": {"params": {"x1": 0.5}, "predicted_cost": 1.0, "predicted_std": 0.1}},  # another study's
    {"recommendation": "abc"},
    {"recommendation": {"predicted_cost": 1.0}},
    {"recommendation": {"params": {"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.1}, "predicted_cost": float("nan"),
                        "predicted_std": 1.0}},
    {"refused_by_check": 3},
    {"iterations": "137"},
    {"stopped_by": {"reason": "entropy"}},
    {"seed": 2.5},
    {"study": "forrester"},
], ids=["rec-params-of-another-study", "rec-text", "rec-no-params", "rec-nan-cost", "refused-int",
        "iterations-text", "stopped-by-object", "seed-float", "other-study"])
def test_a_garbled_result_json_is_an_error_line_not_a_traceback(tmp_path: Path, capsys, change: dict) -> None:
    out = _run_copy(tmp_path, _shipped_result() | change)
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "result.json" in err and "Traceback" not in err, err
    assert not (out / "report.md").exists()


def test_a_report_without_walks_says_so_and_promises_none_in_its_captions(tmp_path: Path, capsys) -> None:
    out = _run_copy(tmp_path, _shipped_result())
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    text = (out / "report.md").read_text()
    assert "Skipped (`--no-walks`)." in text
    assert "Predicted J_real at the recommendation after t results" in text and "at the right" not in text


def test_a_result_json_with_a_null_recommendation_still_reports(tmp_path: Path, capsys) -> None:
    """`recommendation: null` is what the daemon writes when it stopped with nothing told: not garbled."""
    out = _run_copy(tmp_path, _shipped_result() | {"recommendation": None})
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    assert "recommended" in run_rows((out / "report.md").read_text())  # from the ledger


def test_non_finite_cycle_counts_are_left_out_of_the_timing_row_and_named(tmp_path: Path, capsys) -> None:
    out = _run_copy(tmp_path, _shipped_result())
    bad = [_edit_json_column(out, "components", 83, late_cycles=float("nan")),  # the run's worst trial
           _edit_json_column(out, "components", 91, cycles=float("inf")),
           _edit_json_column(out, "components", 98, late_cycles="2")]
    db = sqlite3.connect(out / "ledger.sqlite")
    db.execute("UPDATE trials SET components = '[1, 2]' WHERE seq = 5")  # not even a map: no timing, no traceback
    db.commit()
    db.close()
    kept = [t.components for t in load_run(out).done if t.fidelity == "real" and t.trial_id not in bad]
    late, cycles = sum(c["late_cycles"] for c in kept), sum(c["cycles"] for c in kept)
    assert simreal_main(["report", str(out), "--no-walks"]) == 0, capsys.readouterr().err
    capsys.readouterr()
    row = run_rows((out / "report.md").read_text())["real trials' 100 Hz cycles late"]
    assert "nan" not in row and "inf" not in row, row
    assert row.startswith(f"{late:.0f} of {cycles:.0f} ("), row
    assert f"of {len(kept)} trials had any" in row, row
    assert all(i in row for i in bad) and "3 trials" in row, row


def test_a_study_toml_that_is_not_the_ledgers_is_an_error_line(tmp_path: Path, capsys) -> None:
    """study.toml put in by hand: another study's name is not "no trial yet", the same name with other parameters
    is not a KeyError, and the same parameters with another task (the shipped file for a run with --set) are not
    reported as if the run had walked the shipped walk."""
    out = _run_copy(tmp_path)
    study = (out / "study.toml").read_text()
    (out / "study.toml").write_text(study.replace('name = "ankle2d"', 'name = "ankle2d_b"'))
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "'ankle2d_b'" in err and "'ankle2d'" in err, err
    (out / "study.toml").write_text(study.replace('"ankle_tilt.p"', '"ankle_roll.p"'))
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "ankle_roll.p" in err and "Traceback" not in err, err
    assert "[task.sequence]" not in study  # the shipped run walked the scenario's default sequence
    (out / "study.toml").write_text(study.replace('scenario = "ankle2d"', 'scenario = "ankle2d"\n\n'
                                                  '[task.sequence]\nforward_s = 2'))
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {out / 'study.toml'} is not the study this ledger ran (task.sequence.forward_s "
                          "not set on the ledger, 2 here)"), err
    assert "`simreal optimize --out DIR` writes it" in err and not (out / "report.md").exists()


def test_done_trials_with_non_finite_gains_are_named_not_told(tmp_path: Path, capsys) -> None:
    out = _run_copy(tmp_path)
    bad = [_edit_json_column(out, "params", 5, **{"ankle_tilt.p": float("nan")}),
           _edit_json_column(out, "params", 6, **{"ankle_tilt.d": "x"})]
    assert simreal_main(["report", str(out), "--no-walks"]) == 0, capsys.readouterr().err
    capsys.readouterr()
    rows = run_rows((out / "report.md").read_text())
    assert rows["iterations (results told)"] == "135"
    assert all(i in rows["done trials without a finite cost or gains (not told)"] for i in bad)


def test_the_entropy_figure_draws_no_non_finite_decision_and_says_so(tmp_path: Path, monkeypatch) -> None:
    """NaN and ±inf E[ΔH] in the daemon's records: drawn, an inf put the axis on a log scale and −inf drew a
    line down off the plot; now they are left out of every curve and counted on the figure."""
    out = _run_copy(tmp_path, _shipped_result())
    for seq, value in ((5, float("nan")), (6, float("inf")), (7, -float("inf"))):
        _edit_json_column(out, "meta", seq, delta_h=value, stop_value=value, filtered=value)
    figures = []
    monkeypatch.setattr(plots_progress, "save_figure", lambda fig, path, **kw: figures.append(fig) or path)
    assert plots_progress.entropy_figure(load_run(out), tmp_path) is not None
    ax = figures[0].axes[0]
    for line in ax.get_lines():
        assert np.isfinite(np.asarray(line.get_ydata(), float)).all(), line.get_label()
    for points in ax.collections:
        assert np.isfinite(points.get_offsets()).all()
    shipped = []
    monkeypatch.setattr(plots_progress, "save_figure", lambda fig, path, **kw: shipped.append(fig) or path)
    plots_progress.entropy_figure(load_run(SHIPPED), tmp_path)
    assert ax.get_yscale() == shipped[0].axes[0].get_yscale()  # the scale of the finite values alone
    assert any("3 of" in t.get_text() and "not drawn" in t.get_text() for t in ax.texts)


def test_a_study_toml_that_is_no_text_is_an_error_line(tmp_path: Path, capsys) -> None:
    out = _run_copy(tmp_path)
    (out / "study.toml").write_bytes(b"\xff\xfe\x00garbage")
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "study.toml" in err, err


def test_a_run_folder_the_report_cannot_write_into_is_an_error_line(tmp_path: Path, capsys) -> None:
    """Read but not written (a colleague's run, a read-only copy): staged with `figures` taken by a file, as the
    tests may run as root, whom no permission stops."""
    out = _run_copy(tmp_path, _shipped_result())
    (out / "figures").write_text("not a folder")
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: cannot write the report into ") and "figures" in err, err


def test_a_result_json_written_while_the_ledger_is_read_is_not_blamed_on_a_copy(tmp_path: Path, capsys,
                                                                                 monkeypatch) -> None:
    """A report of a live run: the daemon tells its last results and writes result.json while the report reads
    the ledger. The ledger the report read is then behind result.json, but nothing was copied without its -wal
    file: the report is of the run as it was when it looked, not finished."""
    from simreal.broker import ledger

    out = _run_copy(tmp_path)
    db = sqlite3.connect(out / "ledger.sqlite")
    db.execute("DELETE FROM trials WHERE seq > 100")
    db.commit()
    db.close()
    read = ledger.read_ledger

    def read_then_finish(path: str):
        got = read(path)
        (out / "result.json").write_text(json.dumps(_shipped_result() | {"iterations": 101}))  # the daemon ends
        return got

    monkeypatch.setattr(ledger, "read_ledger", read_then_finish)
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    rows = run_rows((out / "report.md").read_text())
    assert "-wal" not in rows["stopped by"] and "did not finish" in rows["stopped by"], rows["stopped by"]
    assert rows["iterations (results told)"] == "100"


def test_a_run_json_whose_seed_is_no_integer_is_an_error_line(tmp_path: Path, capsys) -> None:
    """The seed sets the rebuilt optimizer's random streams: read as 0 in silence, another seed's posterior."""
    out = _run_copy(tmp_path)
    (out / "run.json").write_text(json.dumps({"seed": "3", "sequential": False}))
    assert simreal_main(["report", str(out), "--no-walks"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "run.json" in err and "seed" in err, err
