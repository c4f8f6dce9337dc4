"""`simreal run --out DIR` on a folder that holds a run: STUDY or --set that contradict it are refused, with what
differs named (the message said only "a different study", also for the same study with one key changed)."""
from __future__ import annotations

import argparse

import pytest

from simreal.cli.run import _resolve_study
from simreal.studies import StudyError, load_study


def _args(study=None, *sets: str) -> argparse.Namespace:
    return argparse.Namespace(study=study, set=list(sets))


def test_a_changed_key_is_named_with_both_values(tmp_path):
    ran = load_study("ankle2d", {"termination.max_iterations": 30, "budget.max_sim_trials": 20})
    (tmp_path / "study.toml").write_text(ran.source)
    assert _resolve_study(_args(), tmp_path) == ran  # a plain resume
    assert _resolve_study(_args(None, "termination.max_iterations=30", "budget.max_sim_trials=20"), tmp_path) == ran
    with pytest.raises(StudyError, match=r"holds a run of 'ankle2d' with other settings: budget.max_sim_trials 20 "
                                         r"there, 125 here; termination.max_iterations 30 there, 31 here \("):
        _resolve_study(_args(None, "termination.max_iterations=31"), tmp_path)


def test_another_study_is_named(tmp_path):
    (tmp_path / "study.toml").write_text(load_study("ankle2d").source)
    with pytest.raises(StudyError, match=r"holds a run of another study, 'ankle2d' .*choose another --out"):
        _resolve_study(_args("forrester"), tmp_path)
