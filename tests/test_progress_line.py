"""The one-line progress of `simreal run --no-display` (a log, nohup): an interrupted real trial holds the
robot until an operator decides, so the line says so and how, and says nothing of it otherwise."""
from simreal.cli.progress import one_line
from simreal.optimizer.daemon import Snapshot


def _snap(real: dict, waiting: str | None) -> Snapshot:
    return Snapshot(study="ankle2d", counts={"sim": {"done": 125}, "real": real}, workers=[], told=131,
                    falls={"sim": 3, "real": 0}, last_delta_h=0.05, filtered=0.06, threshold=0.04,
                    max_iterations=150, recommendation=None, elapsed_s=200.0, remaining_s=None,
                    robot_waiting=waiting)


def test_an_interrupted_real_trial_is_named_with_what_the_operator_does():
    why = "real trial abc was interrupted; an operator decides: simreal trials retry abc | simreal trials abandon abc"
    line = one_line(_snap({"done": 6, "interrupted": 1}, why))
    assert "real 6+0" in line and "real interrupted 1: " + why in line


def test_without_one_the_line_says_nothing_of_it():
    line = one_line(_snap({"done": 6, "running": 1}, "ΔH_real/w_real below the best sim's"))
    assert "interrupted" not in line and "real 6+1" in line
