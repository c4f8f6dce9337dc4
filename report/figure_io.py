"""Writing a finished matplotlib figure: the one tail every plot of the report shares."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save_figure(fig, path: Path, dpi: int = 90) -> Path:
    """Lay out, write as PNG, close (figures are not kept open across a report); return the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
