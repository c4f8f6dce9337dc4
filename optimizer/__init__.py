"""simreal.optimizer: Multi-Fidelity Entropy Search (MF-ES) as a library, no I/O.

    from simreal.optimizer import MultiFidelityEntropySearch
    opt = MultiFidelityEntropySearch(bounds=[(0, 1), (0, 1)], costs={"sim": 10, "real": 50}, seed=0)
    s = opt.ask(); opt.tell(s.x, s.fidelity, y); opt.recommend(); opt.should_stop()
"""
from .api import FIDELITIES, MultiFidelityEntropySearch, NoFeasiblePoint, Suggestion
from .baselines import GreedyRandomSearch, SingleFidelityEntropySearch

__all__ = [
    "FIDELITIES",
    "GreedyRandomSearch",
    "MultiFidelityEntropySearch",
    "NoFeasiblePoint",
    "SingleFidelityEntropySearch",
    "Suggestion",
]
