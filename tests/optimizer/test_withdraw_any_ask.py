"""withdraw() undoes any ask that will not be run, not only the latest: the withdrawn decision leaves
history, the pending points and the entropy criterion, whose filtered values are then those of the asks
that remain (F_t = (1 − v) E[ΔH(x_{t−1})] + v E[ΔH(x_t)] over them)."""
import numpy as np
import pytest

from simreal.optimizer import MultiFidelityEntropySearch

V = 0.9


def _opt():
    opt = MultiFidelityEntropySearch([(0.0, 1.0), (0.0, 2.0)], {"sim": 1.0, "real": 5.0}, 0, mean_sim=0.0,
                                     mean_error=0.0, sigma_sim=1.0, sigma_error=0.5, n_representers=20,
                                     n_innovations=30, n_starts=64, termination_velocity=V)
    rng = np.random.default_rng(0)
    for i in range(6):
        x = rng.uniform([0, 0], [1, 2])
        opt.tell(x, "sim" if i % 3 else "real", float(np.sin(3 * x[0]) + x[1]))
    return opt


def _filtered(values):
    return [(1 - V) * (values[i - 1] if i else values[0]) + V * values[i] for i in range(len(values))]


def test_withdrawing_an_earlier_ask_removes_it_from_the_criterion():
    opt = _opt()
    a, b, c = (opt.ask(fidelity="sim") for _ in range(3))
    opt.withdraw(a)
    assert [h["decision"] for h in opt.history] == [b.decision, c.decision]
    assert len(opt.pending) == 2
    assert opt.termination.values == [b.stop_value, c.stop_value]
    assert opt.termination.filtered == pytest.approx(_filtered([b.stop_value, c.stop_value]), rel=1e-12)
    opt.withdraw(a)  # twice: nothing more goes
    assert opt.termination.values == [b.stop_value, c.stop_value]
    opt.withdraw(c)
    assert opt.termination.values == [b.stop_value]
    assert opt.termination.filtered == pytest.approx([b.stop_value], rel=1e-12)


def test_withdrawing_the_latest_ask_leaves_the_earlier_values_as_they_were():
    opt = _opt()
    a, b = opt.ask(fidelity="sim"), opt.ask(fidelity="real")
    before = list(opt.termination.filtered)
    opt.withdraw(b)
    assert opt.termination.values == [a.stop_value] and opt.termination.filtered == before[:1]
