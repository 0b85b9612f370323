"""The figures' backend (Agg, so they draw with no display) and their writer."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _label(ax, xlabel, ylabel):
    """An axis's labels, a light grid and a small legend."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


#: inches of background kept around everything a figure draws
PAD_IN = 0.08


def _save(fig, path):
    """Lay ``fig`` out and write it: the image is cut to what the figure draws plus ``PAD_IN``
    (``bbox_inches="tight"``), so no title, label or caption is clipped at its edge
    (tests/test_figures.py checks the committed figures' borders)."""
    fig.tight_layout()
    fig.savefig(path, dpi=130, bbox_inches="tight", pad_inches=PAD_IN)
    plt.close(fig)
    return path


def caption(fig, text, width=110):
    """A caption line (wrapped at ``width`` characters) under the figure: for what is too long
    for a title, such as a list of estimates."""
    import textwrap

    fig.text(0.01, 0.0, textwrap.fill(text, width), fontsize=7, ha="left", va="top")
