"""Reports: the adaptation summary as tables, and the reproduction report with the paper's Table I."""

from __future__ import annotations

import math
from pathlib import Path

PAPER = {"ae1_accuracy": 90.52, "ae2_accuracy": 85.23, "ae3_accuracy": 71.16, "rl_improvement": 35.8}


def _f(v, fmt: str = "{:.1f}") -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def _pct(v) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * 100:.1f}%"


def _iv(v: dict) -> str:
    return f"{_pct(v['value'])} [{_pct(v['ci95_low'])}, {_pct(v['ci95_high'])}]"


def adaptation_table(summary: dict) -> str:
    """Markdown: per agent and change kind, the survival figures; then each comparison's improvements."""
    rows = ["| agent | change | runs | phase 1 reached | phase 1 RMST | phase 2 scored | phase 2 reached | "
            "phase 2 RMST | phase 2 median | zero-shot success | phase 2 RMST wall s | s / episode | spread |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for agent, kinds in summary["agents"].items():
        for kind, a in kinds.items():
            rows.append(
                f"| {agent} | {kind} | {a['runs']} | {a['phase1_reached']} ({_pct(a['phase1_reach_rate'])}) | "
                f"{_f(a['phase1_rmst_episodes'])} | {a['phase2_runs_scored']} | {a['phase2_reached']} | "
                f"{_f(a['phase2_rmst_episodes'])} | {_f(a['phase2_median_episodes'], '{:.0f}')} | "
                f"{_f(a['zero_shot_success'], '{:.2f}')} | {_f(a['phase2_rmst_wall_s'], '{:.2f}')} | "
                f"{_f(a['phase2_wall_s_per_episode'], '{:.4f}')} | {_f(a['spread_mm'])} mm, "
                f"{_f(a['spread_deg'])} deg |")
    cap = next(iter(next(iter(summary["agents"].values())).values()))["cap"]
    rows += ["", f"RMST: Kaplan-Meier restricted mean episodes to 80 % under the cap of {cap} (censored runs stay "
             "censored). Phase 2 is scored only on runs whose phase 1 reached 80 %. Median: Kaplan-Meier "
             "(inf: fewer than half reached). Spread: the first batch's executed poses (per-axis position std; RMS "
             "rotation angle from the mean).", "",
             "Improvement `1 - RMST(candidate) / RMST(baseline)` (positive: the candidate is faster), 95 % "
             "cluster-bootstrap interval over change pairs (a pair's seeds resampled together); the last column is "
             "the secondary figure, `1 - mean/mean` over the runs where both agents reached 80 % in both phases:",
             "", "| candidate vs baseline | change | phase 2 (after the change) | pairs | phase 1 (first task) | "
             "both reached (units) |", "| --- | --- | --- | --- | --- | --- |"]
    for comp, kinds in summary["improvement"].items():
        cand, base = comp.split("_vs_")
        for kind, v in kinds.items():
            rows.append(f"| {cand} vs {base} | {kind} | {_iv(v['phase2'])} | {v['phase2']['pairs']} | "
                        f"{_iv(v['phase1'])} | {_iv(v['both_reached'])} ({v['both_reached']['units']}) |")
    return "\n".join(rows)


def ceiling_table(summary: dict, window: int, goal: float = PAPER["rl_improvement"] / 100) -> str:
    """Markdown: for each baseline and change kind, the largest phase-2 improvement any agent could show.

    A run cannot reach the success threshold before it has run ``window`` episodes (M of eq. 28), so
    the smallest RMST is M and the largest improvement over a baseline is ``1 - M / RMST(baseline)``.
    Where that is below ``goal`` the goal is out of reach on those pairs, whatever the candidate does.
    """
    bases = list(dict.fromkeys(comp.split("_vs_")[1] for comp in summary["improvement"]))
    rows = [f"| baseline | change | baseline phase 2 RMST | largest possible improvement (every run at M = {window}) "
            f"| {goal * 100:.1f} % within reach |", "| --- | --- | --- | --- | --- |"]
    for base in bases:
        for kind, a in summary["agents"].get(base, {}).items():
            rmst = a["phase2_rmst_episodes"]
            top = None if rmst is None or (isinstance(rmst, float) and math.isnan(rmst)) or rmst <= 0 \
                else 1 - window / rmst
            rows.append(f"| {base} | {kind} | {_f(rmst)} | {_pct(top)} | "
                        f"{'n/a' if top is None else ('yes' if top >= goal else '**no**')} |")
    return "\n".join(rows)


TABLE_ONE_AGENTS = ("latent-aligned-reopen", "latent-aligned", "latent-gated", "latent-transfer", "latent")
"""The latent agents whose improvement over ``pose`` Table I's RL row shows, the first one present."""


def table_one(ae: dict, summary: dict | None) -> str:
    """The paper's Table I beside the measured figures (accuracy as the paper defines it, plus IoU)."""
    found = (summary or {}).get("improvement", {})
    agent = next((a for a in TABLE_ONE_AGENTS if f"{a}_vs_pose" in found), "latent")
    imp = found.get(f"{agent}_vs_pose", {}).get("all", {}).get("phase2", {})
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
            f"| RL agent | {PAPER['rl_improvement']}% faster | {_pct(imp.get('value'))} "
            f"[{_pct(imp.get('ci95_low'))}, {_pct(imp.get('ci95_high'))}] | "
            f"{imp.get('pairs', 0)} change pairs | restricted mean episodes to 80% after a change, {agent} vs pose "
            "(positive: faster) |"]
    return "\n".join(rows)


def _ae1_cells(ev: dict) -> str:
    return (f"{ev['iou']:.3f} | {ev['iou_above_bbox_fill']:+.3f} | {ev['feature_iou']:.3f} "
            f"| {ev['probe_class_accuracy']:.3f} | {100 * ev['mass_rel_error']:.1f} % | {ev['com_error_mm']:.2f} mm")


def _ae2_cells(ev: dict) -> str:
    return (f"{ev['iou']:.3f} | {ev['pose_error_mm']:.2f} mm ({ev['pose_error_mm_median']:.2f}) "
            f"| {ev['pose_error_deg']:.2f} deg ({ev['pose_error_deg_median']:.2f})")


def _ae3_cells(ev: dict) -> str:
    """End to end (`evaluate ae3`), then the checkpoint sidecar's grasp figures (``sidecar_*``: the validation
    split's candidates, the head's AUC and the median pose error of their successful grasps through AE3)."""
    return (f"{ev['target_iou']:.3f} | {ev['target_feature_iou']:.3f} | {100 * ev['target_mass_rel_error']:.1f} % / "
            f"{ev['target_com_error_mm']:.1f} mm | {ev['latent_accuracy']:.3f} | {ev['fingertip_iou']:.3f} "
            f"| {ev['pose_error_mm']:.2f} mm, {ev['pose_error_deg']:.1f} deg | {ev['sidecar_head_auc']:.3f} "
            f"| {ev['sidecar_pose_error_mm']:.2f} mm, {ev['sidecar_pose_error_deg']:.1f} deg")


def _ae3_pose_cells(ev: dict) -> str:
    """AE2 inside a grasp-aware checkpoint (`evaluate ae2 --checkpoint RUN`: the fingertip dataset's random
    poses), then the sidecar's grasp figures (``sidecar_*``, as in :func:`_ae3_cells`)."""
    return (f"{ev['iou']:.3f} | {ev['pose_error_mm']:.2f} mm, {ev['pose_error_deg']:.2f} deg "
            f"({ev['pose_error_mm_median']:.2f}, {ev['pose_error_deg_median']:.2f}) | {ev['sidecar_head_auc']:.3f} "
            f"| {ev['sidecar_pose_error_mm']:.2f} mm, {ev['sidecar_pose_error_deg']:.1f} deg")


def _class_cells(ev: dict) -> str:
    """A classifier of ``train ae1 --class-only``: its head's accuracy on the validation split (the sidecar's,
    ``sidecar_*``) and on the test split, the linear probe of its z_T (test, then its own training latents)
    and what a constant guess scores."""
    return (f"{ev['sidecar_class_head_accuracy']:.3f} | {ev['class_head_accuracy']:.3f} "
            f"| {ev['probe_class_accuracy']:.3f} ({ev['probe_train_accuracy']:.3f}) "
            f"| {ev['probe_constant_accuracy']:.3f}")


ABLATION_COLUMNS = {
    "ae1": (("test IoU", "above box fill", "feature IoU", "probe accuracy", "mass error", "COM error"), _ae1_cells),
    "ae2": (("test IoU", "position error (median)", "rotation error (median)"), _ae2_cells),
    "ae3": (("target IoU", "feature IoU", "mass / COM error", "latent accuracy", "fingertip IoU",
             "pose error, random poses", "head AUC", "pose error, successful grasps"), _ae3_cells),
    "ae3-pose": (("AE2 IoU", "AE2 pose error, random poses (median)", "head AUC", "pose error, successful grasps"),
                 _ae3_pose_cells),
    "classes": (("head accuracy, validation", "head accuracy, test", "probe accuracy, test (train)",
                 "constant guess"), _class_cells),
}
"""The held-out columns of :func:`ablation_table` for each model kind, and how a row's eval.json fills them."""


def ablation_table(folder: str | Path, kind: str = "ae1") -> str:
    """Markdown: one row per variant of an autoencoder ablation kept in ``folder``.

    ``folder/manifest.json`` lists the variants in order (``{"variants": [{"name", "flags"}, ...],
    "data", "epochs"}``); each variant's folder holds what its two commands wrote: ``log.csv`` of
    `train KIND` (its ``seconds`` column gives the training time), ``train.json`` (its ``--json``) and
    ``eval.json`` (`evaluate KIND --split SPLIT --json`); ``kind`` picks the columns (:data:`ABLATION_COLUMNS`);
    "classes" reads classifiers of `train ae1 --class-only`.
    A variant whose training run lives elsewhere names that run folder (``"run"``, relative to ``folder``);
    without ``train.json`` the best epoch is the run's checkpoint sidecar's and the epochs run are
    ``log.csv``'s rows. A variant with no flags reads "(the paper's)" unless it gives ``"flags_label"``."""
    import csv
    import json

    root = Path(folder)
    manifest = json.loads((root / "manifest.json").read_text())
    names, cells = ABLATION_COLUMNS[kind]
    model = {"classes": "ae1", "ae3-pose": "ae3"}.get(kind, kind)  # what `train` wrote (a class-only AE1 for
    # "classes"; "ae3-pose": a grasp-aware AE3 whose eval.json is its AE2's, `evaluate ae2 --checkpoint`)
    rows = ["| variant | flags | best epoch / run | training, min | " + " | ".join(names) + " |",
            "| --- | --- | --- | --- | " + " | ".join("---" for _ in names) + " |"]
    for v in manifest["variants"]:
        d = root / v["name"]
        run = root / v["run"] if "run" in v else d
        ev = json.loads((d / "eval.json").read_text())
        if kind in ("ae3", "ae3-pose", "classes"):  # ae3: the grasp figures the training scored on its
            # validation candidates
            ev |= {f"sidecar_{k}": v for k, v in json.loads((run / f"{model}.json").read_text())["metrics"].items()}
        with open(run / "log.csv", newline="") as f:
            log_rows = list(csv.DictReader(f))
        minutes = sum(float(r["seconds"]) for r in log_rows) / 60
        if (d / "train.json").exists():
            train = json.loads((d / "train.json").read_text())
            best, ran = train["best_epoch"], train["epochs_run"]
        else:
            best, ran = json.loads((run / f"{model}.json").read_text())["epoch"], len(log_rows)
        flags = f"`{v['flags']}`" if v["flags"] else v.get("flags_label", "(the paper's)")
        rows.append(f"| {v['name']} | {flags} | {best} / {ran} | {minutes:.1f} | {cells(ev)} |")
    return "\n".join(rows)


def transfer_table(folder: str | Path) -> str:
    """Markdown: each AE1 of ``folder`` scored on each held-out set, one row per (set, model), sets outermost.

    ``folder/manifest.json`` names the models (``{"models": [{"name", "label"}, ...]}``: what each was trained
    on, in words) and the held-out sets (``{"sets": [{"name", "label"}, ...]}``); the cell ``folder/MODEL/SET.json``
    is what ``evaluate ae1 --checkpoint MODEL --data SET.h5 --split SPLIT --json`` wrote, SPLIT the manifest's
    ``"split"`` ("test" when absent; the first column says which). With ``"inertia": true`` a column gives the
    mean relative error of the three principal moments. The box-fill column is the set's own baseline, so it is
    the same for every model of a set."""
    import json

    root = Path(folder)
    manifest = json.loads((root / "manifest.json").read_text())
    split = {"test": "test", "val": "validation"}[manifest.get("split", "test")]
    inertia = manifest.get("inertia", False)
    extra = " | inertia error" if inertia else ""
    rows = [f"| {split} set | AE1 trained on | samples | IoU | box fill IoU | feature IoU | probe accuracy "
            f"| mass error{extra} | COM error |", "| --- " * (10 if inertia else 9) + "|"]
    for s in manifest["sets"]:
        for m in manifest["models"]:
            ev = json.loads((root / m["name"] / f"{s['name']}.json").read_text())
            moments = f" | {100 * sum(ev[f'I{k}_rel_error'] for k in (1, 2, 3)) / 3:.1f} %" if inertia else ""
            rows.append(f"| {s['label']} | {m['label']} | {ev['n_samples']:,} | {ev['iou']:.3f} "
                        f"| {ev['bbox_fill_iou']:.3f} | {ev['feature_iou']:.3f} | {ev['probe_class_accuracy']:.3f} "
                        f"| {100 * ev['mass_rel_error']:.1f} %{moments} | {ev['com_error_mm']:.2f} mm |")
    return "\n".join(rows)


def linear_bound_table(folder: str | Path) -> str:
    """Markdown: AE3's latent accuracy beside a linear code of z_GT of the same width, one row per checkpoint.

    ``folder/manifest.json`` lists the checkpoints (``{"rows": [{"name", "label", "width"}, ...]}``, width: m_C);
    ``folder/NAME/val.json`` is what ``evaluate ae3 --checkpoint ... --split val --json`` wrote (its ``linear_*``
    and ``z_gt_*`` keys, :func:`..metrics.linear_code_bound`). The by-width columns are the linear code's at 16,
    32, 48 and 64."""
    import json

    root = Path(folder)
    manifest = json.loads((root / "manifest.json").read_text())
    rows = ["| AE3 | z_C width | latent accuracy | linear code of that width "
            "| linear code of 16 / 32 / 48 / 64 | components for 99 % / 99.9 % of z_GT | target IoU, end to end "
            "| pose error, random poses |",
            "| --- " * 8 + "|"]
    for r in manifest["rows"]:
        ev = json.loads((root / r["name"] / "val.json").read_text())
        by = " / ".join(f"{ev['linear_latent_accuracy_by_size'][k]:.2f}" for k in ("16", "32", "48", "64"))
        rows.append(f"| {r['label']} | {r['width']} | {ev['latent_accuracy']:.3f} "
                    f"| {ev['linear_latent_accuracy']:.3f} | {by} "
                    f"| {ev['z_gt_components_99']} / {ev['z_gt_components_999']} | {ev['target_iou']:.3f} "
                    f"| {ev['pose_error_mm']:.2f} mm, {ev['pose_error_deg']:.1f} deg |")
    return "\n".join(rows)
