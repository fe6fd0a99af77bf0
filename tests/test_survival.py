"""Survival statistics of the adaptation experiment: KM/RMST by hand, the cluster bootstrap, the summary, records."""

from __future__ import annotations

import json

import numpy as np
import pytest

from grammargrasp.explore import AdaptRecord, PhaseRecord, plot_km, rmst, summarize
from grammargrasp.explore.adapt import read_records, timings_path, write_records
from grammargrasp.explore.survival import cluster_bootstrap_improvement, km_median


def _phase(e, cap=100, wall=None):
    succ = [True] * (e or cap)
    return PhaseRecord(e, e if e is not None else cap, cap, 0.5, succ, 4.0, 10.0,
                       None if wall is None else wall + 1.0, wall)


def _rec(agent, pair, seed, e1, e2, cap=100, kind="gripper", wall=None):
    return AdaptRecord(agent, pair, kind, seed, _phase(e1, cap), _phase(e2, cap, wall))


def test_kaplan_meier_rmst_by_hand():
    # events at 2 and 4, one run censored at 6, one event at 10: S = 1, 3/4 from 2, 1/2 from 4, 0 from 10
    assert rmst([2, 4, 6, 10], [True, True, False, True], tau=8) == pytest.approx(2 + 0.75 * 2 + 0.5 * 4)
    assert rmst([2, 4, 6, 10], [True, True, False, True], tau=10) == pytest.approx(5.5 + 0.5 * 2)
    assert km_median([2, 4, 6, 10], [True, True, False, True]) == 4.0
    # censoring only at the cap: the KM restricted mean is the plain mean of min(T, cap)
    t, e = [5, 17, 100, 100, 42], [True, True, False, False, True]
    assert rmst(t, e, tau=100) == pytest.approx(np.mean(t))
    assert np.isnan(rmst([], [], 10))


def test_cluster_bootstrap_resamples_pairs_not_runs():
    # pair A: the candidate halves the baseline's time on all 3 seeds; pair B: no change. Resampling
    # pairs gives exactly {AA: 0.5, AB: 0.25, BA: 0.25, BB: 0}; resampling the 6 runs independently
    # would put the 2.5 % quantile above 0 (all six drawn from B has probability 1/64 < 2.5 %).
    base = {"A": [(10.0, True)] * 3, "B": [(10.0, True)] * 3}
    cand = {"A": [(5.0, True)] * 3, "B": [(10.0, True)] * 3}
    iv = cluster_bootstrap_improvement(base, cand, tau=100, rng=np.random.default_rng(0), n_boot=4000)
    assert iv.value == pytest.approx(0.25) and iv.clusters == 2
    assert iv.low == pytest.approx(0.0) and iv.high == pytest.approx(0.5)
    again = cluster_bootstrap_improvement(base, cand, tau=100, rng=np.random.default_rng(0), n_boot=4000)
    assert again == iv  # seeded


def test_cluster_bootstrap_refits_kaplan_meier_when_censored_before_the_cap():
    base = {"A": [(10.0, True), (30.0, False)], "B": [(20.0, True), (40.0, True)]}
    cand = {"A": [(5.0, True), (8.0, True)], "B": [(25.0, False), (12.0, True)]}
    iv = cluster_bootstrap_improvement(base, cand, tau=40, rng=np.random.default_rng(1), n_boot=40)
    expect = 1 - rmst([5, 8, 25, 12], [1, 1, 0, 1], 40) / rmst([10, 30, 20, 40], [1, 0, 1, 1], 40)
    assert iv.value == pytest.approx(expect) and iv.low <= iv.high


def test_summary_scores_phase_two_only_after_a_learned_phase_one():
    recs = []
    for i in range(4):
        recs.append(_rec("pose", f"p{i}", 0, 30, 40, wall=2.0))
        recs.append(_rec("latent", f"p{i}", 0, 50 if i < 3 else None, 20, wall=1.0))  # one phase 1 censored
    s = summarize(recs, n_boot=200)
    lat = s["agents"]["latent"]["gripper"]
    assert (lat["runs"], lat["phase1_reached"], lat["phase2_runs_scored"]) == (4, 3, 3)
    assert lat["phase1_rmst_episodes"] == pytest.approx((50 * 3 + 100) / 4)
    assert lat["phase2_rmst_episodes"] == pytest.approx(20.0)
    assert lat["phase2_rmst_wall_s"] == pytest.approx(1.0) and lat["spread_mm"] == 4.0
    imp = s["improvement"]["latent_vs_pose"]["gripper"]
    assert imp["phase2"]["value"] == pytest.approx(0.5) and imp["phase2"]["pairs"] == 4
    assert imp["both_reached"]["units"] == 3 and imp["both_reached"]["value"] == pytest.approx(0.5)
    assert imp["phase1"]["value"] == pytest.approx(1 - 62.5 / 30)
    assert "pose_vs_latent" not in s["improvement"]


def test_records_round_trip_with_timings_apart(tmp_path):
    recs = [_rec("pose", "p0", 0, 30, None, wall=1.5), _rec("latent", "p0", 0, 12, 7, wall=0.25)]
    path = tmp_path / "records.jsonl"
    write_records(path, recs)
    assert read_records(path) == recs
    line = json.loads(path.read_text().splitlines()[0])
    assert line["phase1"]["successes"] == "1" * 30 and "wall_time_s" not in line["phase1"]  # compact, no timing
    assert json.loads(timings_path(path).read_text().splitlines()[1])["phase2"]["wall_time_to_reach_s"] == 0.25
    timings_path(path).unlink()  # without timings the records still read, untimed
    assert read_records(path)[1].phase2.wall_time_s is None
    png = plot_km(recs * 2, tmp_path / "km.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
