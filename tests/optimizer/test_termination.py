"""The paper's entropy stopping rule."""
import pytest

from simreal.optimizer.termination import EntropyTermination


def test_filter_is_the_papers_weighted_pair_of_last_two_values():
    t = EntropyTermination(threshold=0.05, velocity=0.9, min_iterations=0, max_iterations=100)
    assert t.update(0.5) == pytest.approx(0.5)
    assert t.update(0.1) == pytest.approx(0.1 * 0.5 + 0.9 * 0.1)
    assert t.update(0.02) == pytest.approx(0.1 * 0.1 + 0.9 * 0.02)  # 0.028 < 0.05
    assert t.should_stop(3)


def test_single_outlier_does_not_stop_and_min_iterations_hold():
    t = EntropyTermination(threshold=0.05, velocity=0.9, min_iterations=5, max_iterations=100)
    for v in (0.5, 0.4, 0.01):
        t.update(v)
    assert t.filtered[-1] == pytest.approx(0.049)
    assert not t.should_stop(3)  # below threshold but before the minimum number of iterations
    assert t.should_stop(5)
    t.update(0.9)
    assert not t.should_stop(6)


def test_max_iterations_is_a_backstop_and_bad_settings_are_refused():
    t = EntropyTermination(threshold=1e-9, velocity=0.9, min_iterations=1, max_iterations=4)
    t.update(1.0)
    assert not t.should_stop(3) and t.should_stop(4)
    with pytest.raises(ValueError):
        EntropyTermination(velocity=1.0)
    with pytest.raises(ValueError):
        EntropyTermination(min_iterations=10, max_iterations=5)


def test_min_real_trials_holds_the_entropy_stop_until_the_robot_has_walked_enough():
    t = EntropyTermination(threshold=0.05, velocity=0.9, min_iterations=0, max_iterations=10, min_real_trials=3)
    t.update(0.001)
    assert not t.should_stop(5, real_trials=2)  # below threshold, but only 2 real trials told
    assert t.should_stop(5, real_trials=3)
    assert t.should_stop(5)  # a study without a robot: no floor
    assert t.should_stop(10, real_trials=0)  # the backstop is not held
    with pytest.raises(ValueError):
        EntropyTermination(min_real_trials=-1)


def test_a_filtered_value_at_the_threshold_itself_does_not_stop():
    # the rule is F_t < threshold, strictly: a value equal to it goes on
    t = EntropyTermination(threshold=0.5, velocity=0.9, min_iterations=0, max_iterations=100)
    assert t.update(0.5) == 0.5
    assert not t.should_stop(3)
    t.update(0.5 - 1e-12)
    assert t.should_stop(4)
