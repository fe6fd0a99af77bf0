"""Statistics and figures of the adaptation protocol.

- Episodes (and wall time) to eq. (28) per agent and phase, over the runs that reached it, with the
  number censored at the cap beside them; ``*_censored_as_cap`` figures count a censored run as its cap
  and are labelled as such (a biased figure, kept for comparison only).
- The improvement ``1 - mean(latent) / mean(baseline)`` (a ratio of means, as "35.8 % faster" reads),
  over the (pair, seed) units where both agents reached the criterion, with a seeded paired percentile
  bootstrap 95% interval: units are resampled with replacement, both agents' values travelling together.
- Zero-shot success: the success rate of the first batch after the change.
- Learning curves: the sliding-window success rate per episode (a run that stopped keeps its last
  value, "carried forward") with the mean and the 25-75 % band across runs, and the fraction of runs that
  reached the criterion by each episode (exact under censoring at a common cap).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .adapt import AdaptRecord, PhaseRecord


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap interval."""

    value: float
    """The statistic on the data as observed."""
    low: float
    """Lower end of the interval."""
    high: float
    """Upper end of the interval."""
    n: int
    """Units (paired observations) it rests on."""


def paired_bootstrap_improvement(baseline: Sequence[float], candidate: Sequence[float], rng: np.random.Generator,
                                 n_boot: int = 2000, level: float = 0.95) -> Interval:
    """``1 - mean(candidate) / mean(baseline)`` with a paired percentile bootstrap interval."""
    b = np.asarray(baseline, dtype=np.float64)
    c = np.asarray(candidate, dtype=np.float64)
    if b.shape != c.shape or b.ndim != 1:
        raise InputError(f"paired samples must be two equal 1-D arrays, got {b.shape} and {c.shape}")
    if len(b) == 0:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    if not b.mean() > 0:
        raise InputError("the baseline's mean must be positive")
    idx = rng.integers(0, len(b), size=(n_boot, len(b)))  # (n_boot, n) resampled units
    stats = 1.0 - c[idx].mean(axis=1) / b[idx].mean(axis=1)
    lo, hi = np.quantile(stats, [(1 - level) / 2, (1 + level) / 2])
    return Interval(float(1.0 - c.mean() / b.mean()), float(lo), float(hi), len(b))


def _phase(r: AdaptRecord, phase: int) -> PhaseRecord:
    return r.phase1 if phase == 1 else r.phase2


def _agent_phase_summary(recs: Sequence[AdaptRecord], phase: int) -> dict[str, Any]:
    ph = [_phase(r, phase) for r in recs]
    done = [p for p in ph if p.reached]
    eps = np.array([p.reached_at for p in done], dtype=np.float64)
    wall = np.array([p.wall_time_to_reach_s for p in done], dtype=np.float64)
    capped = np.array([p.reached_at if p.reached else p.cap for p in ph], dtype=np.float64)
    nan = float("nan")
    return {
        "runs": len(ph), "reached": len(done), "censored": len(ph) - len(done),
        "episodes_mean": float(eps.mean()) if len(eps) else nan,
        "episodes_median": float(np.median(eps)) if len(eps) else nan,
        "episodes_mean_censored_as_cap": float(capped.mean()) if len(capped) else nan,
        "wall_time_s_mean": float(wall.mean()) if len(wall) else nan,
        "first_batch_success_mean": float(np.mean([p.first_batch_success for p in ph])) if ph else nan,
    }


def summarize(records: Sequence[AdaptRecord], baseline: str = "pose", candidate: str = "latent", seed: int = 0,
              n_boot: int = 2000) -> dict[str, Any]:
    """Per agent, per phase and change kind, plus the paired improvements of ``candidate`` over ``baseline``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    out: dict[str, Any] = {"agents": {}, "improvement": {}}
    kinds = ["all"] + sorted({r.kind for r in records})
    for agent in sorted({r.agent for r in records}):
        mine = [r for r in records if r.agent == agent]
        out["agents"][agent] = {k: {f"phase{ph}": _agent_phase_summary([r for r in mine if k in ("all", r.kind)], ph)
                                    for ph in (1, 2)} for k in kinds}
    by_unit = {(r.agent, r.pair, r.seed): r for r in records}
    units = sorted({(r.pair, r.seed) for r in records if r.agent == baseline} &
                   {(r.pair, r.seed) for r in records if r.agent == candidate})
    for k in kinds:
        for ph in (1, 2):
            pairs = [(_phase(by_unit[(baseline, *u)], ph), _phase(by_unit[(candidate, *u)], ph)) for u in units
                     if k in ("all", by_unit[(baseline, *u)].kind)]
            both = [(b, c) for b, c in pairs if b.reached and c.reached]
            iv = paired_bootstrap_improvement([b.reached_at for b, _ in both], [c.reached_at for _, c in both],
                                              rng, n_boot)
            capped = paired_bootstrap_improvement([b.reached_at or b.cap for b, _ in pairs],
                                                  [c.reached_at or c.cap for _, c in pairs], rng, n_boot)
            out["improvement"][f"{k}/phase{ph}"] = {
                "improvement": iv.value, "ci95_low": iv.low, "ci95_high": iv.high, "units_both_reached": iv.n,
                "units_excluded_censored": len(pairs) - len(both),
                "improvement_censored_as_cap": capped.value, "ci95_low_censored_as_cap": capped.low,
                "ci95_high_censored_as_cap": capped.high}
    return out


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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
