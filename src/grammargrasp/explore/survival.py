"""Survival statistics of the adaptation experiment: Kaplan-Meier, restricted means, cluster bootstrap.

Episodes to eq. (28) are a time-to-event: a run that hits its cap is *censored* (it would have needed
more than the cap, by an unknown amount). Dropping censored runs drops each agent's hard cases, and
counting them at the cap without saying so biases the mean; the restricted mean survival time (RMST)
under the cap is the honest mean: ``RMST(tau) = integral_0^tau S(t) dt`` with ``S`` the Kaplan-Meier
survival curve (probability of not having reached 80 % after t episodes), i.e. the mean of
``min(T, tau)``. Both come from ``lifelines`` (``KaplanMeierFitter``, ``restricted_mean_survival_time``).

The improvement of a candidate agent over a baseline is ``1 - RMST(candidate) / RMST(baseline)``; its
95 % interval is a **cluster bootstrap over change pairs**: a resample draws pairs with replacement and
takes all of a drawn pair's seeds with it, because a pair's seeds share one task and are not
independent. Inside the bootstrap the RMST is taken as the mean of ``min(T, tau)``, which is exactly
the Kaplan-Meier RMST whenever no run is censored before ``tau`` -- true here, since every censored run
ran to the common cap (the identity is checked against lifelines on the observed data before use;
otherwise the bootstrap refits lifelines per resample).

Phase 2 is scored only on runs whose phase 1 reached 80 % (an agent that never learned the first
task has nothing to adapt), with the counts reported. Wall-clock time to 80 % is given beside the
episodes: its censoring times differ run to run, so there the Kaplan-Meier estimator matters.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from .adapt import AdaptRecord, PhaseRecord

BASELINES = ("pose", "pose-reanchored", "pose-learned-start", "latent-no-screen")
"""Agents that the others are compared against, in this order (each against those after it, too)."""


def _km(times: Sequence[float], events: Sequence[bool], weights: Sequence[float] | None = None):
    from lifelines import KaplanMeierFitter

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # lifelines warns on integer weights and ties; both are fine here
        return KaplanMeierFitter().fit(np.asarray(times, dtype=np.float64), np.asarray(events, dtype=bool),
                                       weights=None if weights is None else np.asarray(weights, dtype=np.float64))


def rmst(times: Sequence[float], events: Sequence[bool], tau: float) -> float:
    """Kaplan-Meier restricted mean of the time to event under ``tau`` (lifelines); nan without data."""
    if len(times) == 0:
        return float("nan")
    from lifelines.utils import restricted_mean_survival_time

    return float(restricted_mean_survival_time(_km(times, events), t=float(tau)))


def km_median(times: Sequence[float], events: Sequence[bool]) -> float:
    """Kaplan-Meier median time to event (inf when fewer than half the runs reach it); nan without data."""
    if len(times) == 0:
        return float("nan")
    return float(_km(times, events).median_survival_time_)


def _episodes(p: PhaseRecord) -> tuple[float, bool]:
    return float(p.reached_at if p.reached else p.episodes_run), p.reached


def _wall(p: PhaseRecord) -> tuple[float, bool] | None:
    if p.wall_time_s is None:
        return None
    if p.reached and p.wall_time_to_reach_s is not None:
        return float(p.wall_time_to_reach_s), True
    return float(p.wall_time_s), False


@dataclass(frozen=True)
class Interval:
    """A point estimate with its cluster-bootstrap interval."""

    value: float
    """The statistic on the data as observed."""
    low: float
    """Lower end of the 95 % interval."""
    high: float
    """Upper end."""
    clusters: int
    """Change pairs it rests on."""

    def to_dict(self) -> dict[str, float | int]:
        return {"value": self.value, "ci95_low": self.low, "ci95_high": self.high, "pairs": self.clusters}


def _per_cluster(units: dict[str, list[tuple[float, bool]]], clusters: Sequence[str], tau: float) -> np.ndarray:
    """(C, 2) per cluster: sum of min(T, tau) over its runs, and the number of runs."""
    return np.array([[sum(min(t, tau) for t, _ in units.get(c, [])), len(units.get(c, []))] for c in clusters],
                    dtype=np.float64).reshape(len(clusters), 2)


def _rmst_identity_holds(units: dict[str, list[tuple[float, bool]]], tau: float) -> bool:
    runs = [u for v in units.values() for u in v]
    return all(e or t >= tau for t, e in runs)


def cluster_bootstrap_improvement(baseline: dict[str, list[tuple[float, bool]]],
                                  candidate: dict[str, list[tuple[float, bool]]], tau: float,
                                  rng: np.random.Generator, n_boot: int = 2000) -> Interval:
    """``1 - RMST(candidate) / RMST(baseline)`` under ``tau``, 95 % cluster-bootstrap interval.

    ``baseline`` and ``candidate`` map a cluster (change pair) to its runs ``(time, reached)``; a cluster
    may hold a different number of runs for each (phase 2 keeps only runs whose phase 1 reached 80 %).
    The clusters are those either agent has runs in; resamples draw them with replacement.
    """
    clusters = sorted(set(baseline) | set(candidate))
    flat = {name: ([t for v in d.values() for t, _ in v], [e for v in d.values() for _, e in v])
            for name, d in (("b", baseline), ("c", candidate))}
    if not flat["b"][0] or not flat["c"][0]:
        return Interval(float("nan"), float("nan"), float("nan"), len(clusters))
    rb, rc = rmst(*flat["b"], tau), rmst(*flat["c"], tau)
    if not rb > 0:
        raise InputError("the baseline's restricted mean must be positive")
    value = 1.0 - rc / rb
    idx = rng.integers(0, len(clusters), size=(n_boot, len(clusters)))  # (n_boot, C) resampled pairs
    if _rmst_identity_holds(baseline, tau) and _rmst_identity_holds(candidate, tau):
        b, c = _per_cluster(baseline, clusters, tau), _per_cluster(candidate, clusters, tau)  # (C, 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            stats = 1.0 - (c[idx, 0].sum(1) / c[idx, 1].sum(1)) / (b[idx, 0].sum(1) / b[idx, 1].sum(1))
    else:  # a run censored before tau: refit Kaplan-Meier on every resample
        stats = np.empty(n_boot)
        for k, row in enumerate(idx):
            counts = np.bincount(row, minlength=len(clusters))
            r = []
            for d in (baseline, candidate):
                tt = [t for i, cl in enumerate(clusters) for t, _ in d.get(cl, []) for _ in range(counts[i])]
                ee = [e for i, cl in enumerate(clusters) for _, e in d.get(cl, []) for _ in range(counts[i])]
                r.append(rmst(tt, ee, tau) if tt else float("nan"))
            stats[k] = 1.0 - r[1] / r[0]
    stats = stats[np.isfinite(stats)]
    lo, hi = np.quantile(stats, [0.025, 0.975]) if len(stats) else (float("nan"), float("nan"))
    return Interval(float(value), float(lo), float(hi), len(clusters))


def cluster_bootstrap_ratio(pairs: dict[str, list[tuple[float, float]]], rng: np.random.Generator,
                            n_boot: int = 2000) -> Interval:
    """``1 - mean(candidate) / mean(baseline)`` over paired units ``(baseline, candidate)``, clustered by pair."""
    clusters = sorted(c for c, v in pairs.items() if v)
    if not clusters:
        return Interval(float("nan"), float("nan"), float("nan"), 0)
    s = np.array([[sum(b for b, _ in pairs[c]), sum(v for _, v in pairs[c])] for c in clusters])  # (C, 2)
    value = 1.0 - s[:, 1].sum() / s[:, 0].sum()
    idx = rng.integers(0, len(clusters), size=(n_boot, len(clusters)))
    stats = 1.0 - s[idx, 1].sum(1) / s[idx, 0].sum(1)
    lo, hi = np.quantile(stats, [0.025, 0.975])
    return Interval(float(value), float(lo), float(hi), len(clusters))


def _by_pair(recs: Sequence[AdaptRecord], phase: int, eligible_only: bool, key=_episodes):
    out: dict[str, list] = {}
    for r in recs:
        if phase == 2 and eligible_only and not r.phase1.reached:
            continue
        v = key(r.phase1 if phase == 1 else r.phase2)
        if v is not None:
            out.setdefault(r.pair, []).append(v)
    return out


def _finite_mean(values) -> float:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], dtype=np.float64)
    return float(v.mean()) if len(v) else float("nan")


def agent_summary(recs: Sequence[AdaptRecord], wall_tau: float | None) -> dict[str, Any]:
    """Per-agent figures of one change kind (see the module docstring)."""
    n = len(recs)
    p1 = [_episodes(r.phase1) for r in recs]
    elig = [r for r in recs if r.phase1.reached]
    p2 = [_episodes(r.phase2) for r in elig]
    cap1 = max((r.phase1.cap for r in recs), default=0)
    cap2 = max((r.phase2.cap for r in recs), default=0)
    out: dict[str, Any] = {
        "runs": n, "phase1_reached": sum(e for _, e in p1),
        "phase1_reach_rate": sum(e for _, e in p1) / n if n else float("nan"),
        "phase1_rmst_episodes": rmst(*zip(*p1, strict=True), cap1) if p1 else float("nan"),
        "phase1_median_episodes": km_median(*zip(*p1, strict=True)) if p1 else float("nan"),
        "phase2_runs_scored": len(elig), "phase2_reached": sum(e for _, e in p2),
        "phase2_censored": len(elig) - sum(e for _, e in p2),
        "phase2_rmst_episodes": rmst(*zip(*p2, strict=True), cap2) if p2 else float("nan"),
        "phase2_median_episodes": km_median(*zip(*p2, strict=True)) if p2 else float("nan"),
        "zero_shot_success": _finite_mean(r.phase2.first_batch_success for r in elig),
        "spread_mm": _finite_mean(r.phase1.spread_mm for r in recs),
        "spread_deg": _finite_mean(r.phase1.spread_deg for r in recs),
        "cap": cap2,
    }
    walls = [w for w in (_wall(r.phase2) for r in elig) if w is not None]
    out["phase2_rmst_wall_s"] = (rmst(*zip(*walls, strict=True), wall_tau) if walls and wall_tau
                                 else float("nan"))
    out["phase2_wall_s_per_episode"] = _finite_mean(
        r.phase2.wall_time_s / r.phase2.episodes_run for r in elig if r.phase2.wall_time_s is not None)
    return out


def summarize(records: Sequence[AdaptRecord], seed: int = 0, n_boot: int = 2000,
              baselines: Sequence[str] = BASELINES) -> dict[str, Any]:
    """Per agent and change kind, and the RMST improvement of every other agent over each baseline.

    ``agents[agent][kind]``: :func:`agent_summary`; ``improvement["CANDIDATE_vs_BASELINE"][kind]``:
    ``phase2`` and ``phase1`` (RMST, cluster bootstrap) and ``both_reached`` (ratio of means over the
    (pair, seed) units where both agents reached 80 % in both phases, the secondary figure).
    """
    if not records:
        raise InputError("no adaptation records to summarise")
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    agents = sorted({r.agent for r in records})
    kinds = ["all"] + sorted({r.kind for r in records})
    of = {(a, k): [r for r in records if r.agent == a and k in ("all", r.kind)] for a in agents for k in kinds}
    out: dict[str, Any] = {"agents": {a: {} for a in agents}, "improvement": {}}
    for k in kinds:
        walls = [w[0] for a in agents for r in of[(a, k)] if r.phase1.reached for w in [_wall(r.phase2)] if w]
        wall_tau = max(walls) if walls else None
        for a in agents:
            out["agents"][a][k] = agent_summary(of[(a, k)], wall_tau)
    for base in [b for b in baselines if b in agents]:
        for cand in [a for a in agents if a != base and not (a in baselines and
                                                             baselines.index(a) < baselines.index(base))]:
            entry = {}
            for k in kinds:
                b, c = of[(base, k)], of[(cand, k)]
                cap1 = max(r.phase1.cap for r in b + c)
                cap2 = max(r.phase2.cap for r in b + c)
                by_unit = {r.key[1:]: r for r in b}
                both: dict[str, list[tuple[float, float]]] = {}
                for r in c:
                    rb = by_unit.get(r.key[1:])
                    if rb and all(p.reached for p in (rb.phase1, rb.phase2, r.phase1, r.phase2)):
                        both.setdefault(r.pair, []).append((float(rb.phase2.reached_at), float(r.phase2.reached_at)))
                entry[k] = {
                    "phase2": cluster_bootstrap_improvement(_by_pair(b, 2, True), _by_pair(c, 2, True), cap2, rng,
                                                            n_boot).to_dict(),
                    "phase1": cluster_bootstrap_improvement(_by_pair(b, 1, False), _by_pair(c, 1, False), cap1, rng,
                                                            n_boot).to_dict(),
                    "both_reached": {**cluster_bootstrap_ratio(both, rng, n_boot).to_dict(),
                                     "units": sum(len(v) for v in both.values())},
                }
            out["improvement"][f"{cand}_vs_{base}"] = entry
    return out


def plot_km(records: Sequence[AdaptRecord], path, threshold: float = 0.8):
    """Kaplan-Meier curves (share of runs at 80 %, with the 95 % band) per phase and change kind, as a PNG."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..output import save_figure

    agents = sorted({r.agent for r in records})
    kinds = sorted({r.kind for r in records})
    fig, axes = plt.subplots(2, len(kinds), figsize=(5.5 * len(kinds), 7), squeeze=False, sharey=True)
    for col, kind in enumerate(kinds):
        for row, ph in enumerate((1, 2)):
            ax = axes[row, col]
            for a in agents:
                recs = [r for r in records if r.agent == a and r.kind == kind and (ph == 1 or r.phase1.reached)]
                if not recs:
                    continue
                t, e = zip(*(_episodes(r.phase1 if ph == 1 else r.phase2) for r in recs), strict=True)
                km = _km(t, e)
                km._label = f"{a} (n={len(recs)})"
                km.plot_cumulative_density(ax=ax, ci_show=True)
            ax.set_title(f"{kind} change, phase {ph}" + (" (first task)" if ph == 1 else
                                                         " (runs whose phase 1 reached it)"))
            ax.set_xlabel("episodes of the phase")
            ax.set_ylabel(f"share of runs at {threshold:.0%} (Kaplan-Meier)")
            ax.set_ylim(-0.02, 1.02)
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:  # a panel with no scored runs has nothing to name
                ax.legend(loc="lower right", fontsize=8)
    fig.suptitle("Episodes to 80 % success, censored at the cap: Kaplan-Meier with 95 % bands")
    fig.tight_layout()
    return save_figure(fig, path, bbox_inches="tight")
