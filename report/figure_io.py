"""What every plot of the report shares: the colour scale of a cost map, and writing the finished figure."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save_figure(fig, path: Path, dpi: int = 90, rect: tuple[float, float, float, float] | None = None) -> Path:
    """Lay out (the axes inside `rect` of the figure, e.g. to leave room for a figure legend), write as PNG,
    close (figures are not kept open across a report); return the path."""
    fig.tight_layout(rect=rect)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def cost_levels(costs: np.ndarray, n: int = 21) -> np.ndarray:
    """Contour levels of a cost map from its minimum m to min(max, q + 2 (q − m)), q the median; higher
    values take the top colour. A fall costs 100 and walks 20–40, so a scale to the maximum leaves the
    basin where the answer is a single colour; the median stays among the walks while falls hold less
    than half of the map."""
    c = np.asarray(costs, float)
    lo, q, hi = float(c.min()), float(np.median(c)), float(c.max())
    top = min(hi, q + 2.0 * (q - lo))
    return np.linspace(lo, max(top, lo + 1e-6), n)
