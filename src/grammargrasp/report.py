"""Reports: the adaptation summary as tables, and the reproduction report with the paper's Table I."""

from __future__ import annotations

import math
from pathlib import Path

from .atomic import atomic_output

PAPER = {"ae1_accuracy": 90.52, "ae2_accuracy": 85.23, "ae3_accuracy": 71.16, "rl_improvement": 35.8}


def _f(v, fmt: str = "{:.1f}") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def _pct(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * 100:.1f}%"


def adaptation_table(summary: dict, baseline: str = "pose", candidate: str = "latent") -> str:
    """Markdown: per agent and change kind, episodes to 80% before and after the change, and the improvement."""
    rows = ["| agent | change | runs | phase 1 episodes (mean) | phase 2 episodes (mean) | phase 2 censored | "
            "zero-shot success | phase 2 wall s |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for agent, kinds in summary["agents"].items():
        for kind, ph in kinds.items():
            p1, p2 = ph["phase1"], ph["phase2"]
            rows.append(f"| {agent} | {kind} | {p2['runs']} | {_f(p1['episodes_mean'])} | {_f(p2['episodes_mean'])} | "
                        f"{p2['censored']} | {_f(p2['first_batch_success_mean'], '{:.2f}')} | "
                        f"{_f(p2['wall_time_s_mean'], '{:.2f}')} |")
    rows += ["", f"Improvement 1 - {candidate}/{baseline} in episodes to 80% after the change (paired bootstrap "
             "95% interval; units where both reached 80%, and with censored runs counted at the cap):", "",
             "| change | improvement | 95% interval | units | censored as cap | 95% interval |",
             "| --- | --- | --- | --- | --- | --- |"]
    for key, v in summary["improvement"].items():
        if not key.endswith("phase2"):
            continue
        rows.append(f"| {key.split('/')[0]} | {_pct(v['improvement'])} | [{_pct(v['ci95_low'])}, "
                    f"{_pct(v['ci95_high'])}] | {v['units_both_reached']} | "
                    f"{_pct(v['improvement_censored_as_cap'])} | [{_pct(v['ci95_low_censored_as_cap'])}, "
                    f"{_pct(v['ci95_high_censored_as_cap'])}] |")
    return "\n".join(rows)


def table_one(ae: dict, summary: dict | None) -> str:
    """The paper's Table I beside the measured figures (accuracy as the paper defines it, plus IoU)."""
    imp = (summary or {}).get("improvement", {}).get("all/phase2", {})
    rows = ["| model | paper accuracy | measured accuracy | measured IoU / pose error | notes |",
            "| --- | --- | --- | --- | --- |",
            f"| AE1 | {PAPER['ae1_accuracy']}% | {_f(ae.get('ae1_accuracy'), '{:.2f}')}% | IoU "
            f"{_f(ae.get('ae1_iou'), '{:.3f}')} | target voxels + physical vector, test parts |",
            f"| AE2 | {PAPER['ae2_accuracy']}% | {_f(ae.get('ae2_accuracy'), '{:.2f}')}% | IoU "
            f"{_f(ae.get('ae2_iou'), '{:.3f}')}, {_f(ae.get('ae2_pose_mm'))} mm, {_f(ae.get('ae2_pose_deg'))} deg | "
            "fingertip voxels + pose |",
            f"| AE3 | {PAPER['ae3_accuracy']}% | {_f(ae.get('ae3_accuracy'), '{:.2f}')}% | end-to-end IoU "
            f"{_f(ae.get('ae3_iou'), '{:.3f}')}, {_f(ae.get('ae3_pose_mm'))} mm, {_f(ae.get('ae3_pose_deg'))} deg | "
            "latent reconstruction |",
            f"| RL agent | {PAPER['rl_improvement']}% faster | {_pct(imp.get('improvement'))} "
            f"[{_pct(imp.get('ci95_low'))}, {_pct(imp.get('ci95_high'))}] | "
            f"{imp.get('units_both_reached', 0)} paired runs | episodes to 80% after a change, latent vs pose |"]
    return "\n".join(rows)


def write_text(path: str | Path, text: str) -> Path:
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return Path(path)
