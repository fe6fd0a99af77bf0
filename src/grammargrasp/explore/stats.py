"""Learning curves of the adaptation protocol (the survival statistics are in :mod:`.survival`).

The sliding-window success rate per episode (a run that stopped keeps its last value, "carried
forward") with the mean and the 25-75 % band across runs, and the fraction of runs that reached the
criterion by each episode (exact under censoring at a common cap).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .adapt import AdaptRecord, PhaseRecord


def _phase(r: AdaptRecord, phase: int) -> PhaseRecord:
    return r.phase1 if phase == 1 else r.phase2


def rolling_success(successes: Sequence[bool], window: int, length: int) -> np.ndarray:
    """(length,) success rate of the last ``window`` episodes at each episode; carried forward past the end."""
    s = np.asarray(successes, dtype=np.float64)
    if len(s) == 0:
        return np.zeros(length)
    c = np.concatenate([[0.0], np.cumsum(s)])
    e = np.arange(1, len(s) + 1)
    rate = (c[e] - c[np.maximum(e - window, 0)]) / np.minimum(e, window)
    return np.concatenate([rate, np.full(max(length - len(s), 0), rate[-1])])[:length]


def plot_curves(records: Sequence[AdaptRecord], path: str | Path, window: int = 20, threshold: float = 0.8) -> Path:
    """Learning curves before and after the change, per agent, as a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..output import save_figure

    agents = sorted({r.agent for r in records})
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex="col")
    for col, ph in enumerate((1, 2)):
        length = max(_phase(r, ph).cap for r in records)
        x = np.arange(1, length + 1)
        for agent in agents:
            phs = [_phase(r, ph) for r in records if r.agent == agent]
            curves = np.stack([rolling_success(p.successes, window, length) for p in phs])  # (runs, length)
            (line,) = axes[0, col].plot(x, curves.mean(axis=0), label=f"{agent} (n={len(phs)})")
            lo, hi = np.percentile(curves, [25, 75], axis=0)
            axes[0, col].fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
            reached = np.array([p.reached_at if p.reached else np.inf for p in phs])
            axes[1, col].step(x, (reached[None, :] <= x[:, None]).mean(axis=1), where="post",
                              color=line.get_color(), label=agent)
        axes[0, col].axhline(threshold, color="grey", linestyle=":", linewidth=1)
        axes[0, col].set_title("phase 1: first task" if ph == 1 else "phase 2: after the change")
        axes[0, col].set_ylabel(f"success rate, last {window} episodes")
        axes[1, col].set_ylabel(f"fraction of runs at {threshold:.0%}")
        axes[1, col].set_xlabel("episode of the phase")
        for ax in axes[:, col]:
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
        axes[0, col].legend(loc="lower right", fontsize=8)
    fig.suptitle("Adaptation: mean and 25-75 % band across runs (stopped runs carried forward)")
    fig.tight_layout()
    return save_figure(fig, path, bbox_inches="tight")
