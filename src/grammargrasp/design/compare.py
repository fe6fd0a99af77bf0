"""``grammargrasp design-compare``: designed fingertips against the families and a random dataset design.

For every part of a split (one sample per part, stratified over the classes, parts the hand cannot
open around skipped), on the same robust objective, budget and explorer (the design's own budget can be
set apart, ``design_budget``, to match the candidates the eight families share):

- ``design``: :func:`.search.design_part` (the masked AE3's proposal, explored over z_C);
- each of the 8 families' reference designs, its pose explored from its own learnt start
  (:func:`.search.explore_pad`); ``best_family`` is the family of highest objective on that part;
- ``random``: a design of the fingertip dataset drawn from the same split (seeded by the part), its
  pose explored the same way.

All pads get the printed pad's friction (:data:`.search.PAD_FRICTION`): the comparison is of shapes.
One record per part goes to ``records.jsonl`` (resumable: parts already there are not run again;
the same bytes for any worker count), wall times to ``timings.jsonl``; :func:`report` writes
``compare.md`` and ``summary.json`` with 95 % bootstrap intervals over parts.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..output import write_json, write_text
from ..registry import DESIGN_WEIGHTS, SPLITS
from .search import DesignConfig, config_dict

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CompareConfig:
    """Settings of a comparison run (they go into every record; a resume must match them)."""

    targets: str
    """Target dataset (the one the weights were trained on, so that the split holds unseen parts)."""
    fingertips: str
    """Fingertip dataset (the random designs are drawn from its designs of the same split)."""
    weights: str = DESIGN_WEIGHTS
    """The masked AE3 checkpoint (a shipped name or a path; default ``registry.DESIGN_WEIGHTS``)."""
    split: str = "test"
    """Split of the weights' training config whose parts are compared."""
    parts: int | None = None
    """Compare the first this many parts of the stratified order (None: all)."""
    seed: int = 0
    """Seed of the random designs' draw."""
    design: DesignConfig = field(default_factory=DesignConfig)
    """Budget, explorer, seed and conditions of every search."""
    design_budget: int | None = None
    """Candidates of the design's own search, when not ``design.budget`` (None): for example 8 x the
    budget, the candidates the eight families share, so that the design and the best family cost the same
    number of episodes. The families and the random design keep ``design.budget``."""

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise InputError(f"unknown split {self.split!r}: choose one of {', '.join(SPLITS)}")
        if self.parts is not None and self.parts < 1:
            raise InputError(f"--parts must be >= 1, got {self.parts}")
        if self.design_budget is not None and self.design_budget < 1:
            raise InputError(f"--design-budget must be >= 1 candidate, got {self.design_budget}")

    @property
    def design_search(self) -> DesignConfig:
        """The settings of the design's own search (``design`` with ``design_budget``, where given)."""
        return self.design if self.design_budget is None else replace(self.design, budget=self.design_budget)

    def to_json(self) -> dict:
        out = {"weights": self.weights, "split": self.split, "seed": self.seed, "design": config_dict(self.design),
               "targets": Path(self.targets).name, "fingertips": Path(self.fingertips).name}
        if self.design_budget is not None:  # absent when equal budgets: earlier runs' records still resume
            out["design_budget"] = self.design_budget
        return out


def part_order(targets: str, fingertips: str, training: dict, split: str) -> tuple[list[int], np.ndarray]:
    """(one sample index per part of ``split``, stratified: classes in turn, parts by index; the split's
    design indices)."""
    from ..adaptation import task_pools
    from ..dataset import open_dataset

    rows, designs = task_pools(targets, fingertips, training, split)
    with open_dataset(targets, "targets", ("samples/part_index", "samples/label")) as f:
        part, label = f["samples/part_index"][:].astype(np.int64), f["samples/label"][:].astype(np.int64)
    first: dict[int, int] = {}
    for r in rows:
        first.setdefault(int(part[r]), int(r))
    by_class: dict[int, list[int]] = {}
    for p in sorted(first):
        by_class.setdefault(int(label[first[p]]), []).append(first[p])
    order, k = [], 0
    while any(k < len(v) for v in by_class.values()):
        order += [v[k] for _, v in sorted(by_class.items()) if k < len(v)]
        k += 1
    return order, designs


def compare_part(item: tuple[CompareConfig, int, int]) -> tuple[dict, dict]:
    """One part: (record, timings). ``item`` is (config, sample index, random design index)."""
    import torch

    from .. import weights
    from ..experiments import min_width
    from ..features import CLASS_NAMES
    from ..fingertips import FAMILY_NAMES, default_fingertip, load_fingertip
    from ..io import read_target
    from ..sim.hand import HAND_OPENING
    from .search import design_part, explore_pad

    torch.set_num_threads(1)
    cfg, index, random_design = item
    sample = read_target(cfg.targets, index)
    rec: dict = {"sample": index, "class": CLASS_NAMES[sample.label] if sample.label >= 0 else "imported",
                 "settings": cfg.to_json()}
    if min_width(sample.mesh) > HAND_OPENING:
        return {**rec, "graspable": False}, {"sample": index}
    gz, _ = weights.load(cfg.weights)
    times = {"sample": index}
    t0 = time.perf_counter()
    d = design_part(sample, gz, config=cfg.design_search, progress=False)
    times["design_s"] = time.perf_counter() - t0
    rec |= {"graspable": True, "design": {**_brief(d), "start": d.start}}
    fams = {}
    for name in FAMILY_NAMES:
        t0 = time.perf_counter()
        fams[name] = _brief(explore_pad(sample, default_fingertip(name), gz, config=cfg.design, progress=False))
        times[f"{name}_s"] = time.perf_counter() - t0
    best = max(FAMILY_NAMES, key=lambda n: (fams[n]["objective"], -FAMILY_NAMES.index(n)))  # first of equals
    t0 = time.perf_counter()
    rnd = _brief(explore_pad(sample, load_fingertip(cfg.fingertips, random_design), gz, config=cfg.design,
                             progress=False))
    times["random_s"] = time.perf_counter() - t0
    rec |= {"families": fams, "best_family": best, "random": {**rnd, "design_index": random_design}}
    return rec, times


def _brief(r) -> dict:
    s = r.summary()
    return {k: s[k] for k in ("objective", "success_rate", "holding_force_N", "first_objective", "best_pose",
                              "candidates", "episodes")}


def run_compare(cfg: CompareConfig, out: str | Path, workers: int = 1, progress: bool = True) -> list[dict]:
    """Run (or resume) the comparison into ``out``; -> every record of the run's parts."""
    from tqdm import tqdm

    from .. import weights
    from ..checkpoint import read_sidecar
    from ..parallel import map_unordered

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    side = read_sidecar(weights.resolve(cfg.weights), "ae3")
    order, designs = part_order(cfg.targets, cfg.fingertips, side.get("training", {}), cfg.split)
    order = order[: cfg.parts] if cfg.parts else order
    if not order:
        raise InputError(f"the {cfg.split} split of {cfg.targets} holds no parts")
    path = out / "records.jsonl"
    done = {r["sample"]: r for r in read_records(path)}
    for r in done.values():
        if r["settings"] != cfg.to_json():
            raise InputError(f"{path} holds records made with other settings ({r['settings']}): resume with the "
                             "same settings, or choose another --out")
    todo = []
    for s in order:
        if s not in done:
            pick = np.random.default_rng(np.random.SeedSequence([cfg.seed, s])).integers(len(designs))
            todo.append((cfg, s, int(designs[pick])))
    bar = tqdm(total=len(order), initial=len(order) - len(todo), desc="design-compare", unit="part",
               disable=not progress)
    for _, (rec, times) in map_unordered(compare_part, todo, backend="process" if workers > 1 else "serial",
                                         workers=workers, describe=lambda it: f"sample {it[1]}"):
        _append(path, rec)
        _append(out / "timings.jsonl", times)
        done[rec["sample"]] = rec
        bar.update(1)
    bar.close()
    ordered = [done[s] for s in order]
    rest = [r for r in done.values() if r["sample"] not in set(order)]  # parts of an earlier, larger --parts
    if todo:  # the parts' order, not the order they finished in: the same bytes, and report, for any --workers
        from ..output import write_text

        write_text(path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in ordered + rest))
    return ordered


def _append(path: Path, obj: dict) -> None:
    """One whole line, flushed to disk: a kill leaves at most a partial last line, which the reader drops."""
    with open(path, "ab") as f:
        f.write((json.dumps(obj, sort_keys=True) + "\n").encode())
        f.flush()
        os.fsync(f.fileno())


def read_records(path: str | Path) -> list[dict]:
    """The whole lines of a records file (a partial last line, from a kill, is left out)."""
    p = Path(path)
    if not p.exists():
        return []
    out = []
    for line in p.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            log.warning("%s: dropping a partial line (a run was killed while writing)", p)
    return out


def _share(x: np.ndarray, rng: np.random.Generator, n_boot: int = 2000) -> dict:
    if len(x) == 0:
        return {"value": float("nan"), "ci95_low": float("nan"), "ci95_high": float("nan"), "parts": 0}
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    lo, hi = np.quantile(x[idx].mean(1), [0.025, 0.975])
    return {"value": float(x.mean()), "ci95_low": float(lo), "ci95_high": float(hi), "parts": int(len(x))}


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def summarize(records: list[dict], seed: int = 0, n_boot: int = 2000) -> dict:
    """Per class and over all graspable parts: the share of parts where the design beats the best family
    (and the random design) on the objective, and the relative saving in worst least holding force,
    ``1 - mean(design) / mean(baseline)``, each with a 95 % bootstrap interval over parts."""
    from ..explore.survival import cluster_bootstrap_ratio

    recs = [r for r in records if r.get("graspable")]
    groups = {"all": recs} | {c: [r for r in recs if r["class"] == c] for c in sorted({r["class"] for r in recs})}
    out = {}
    for name, rs in groups.items():
        rng = np.random.default_rng(seed)
        row = {"parts": len(rs)}
        for base, get in (("best_family", lambda r: r["families"][r["best_family"]]),
                          ("random", lambda r: r["random"])):
            d = np.array([r["design"]["objective"] for r in rs])
            b = np.array([get(r)["objective"] for r in rs])
            row[f"beats_{base}"] = _share((d > b).astype(float), rng, n_boot)
            row[f"ties_{base}"] = float(np.mean(d == b)) if len(rs) else float("nan")
            pairs = {str(r["sample"]): [(get(r)["holding_force_N"], r["design"]["holding_force_N"])] for r in rs}
            iv = cluster_bootstrap_ratio(pairs, rng, n_boot).to_dict()
            row[f"force_saving_vs_{base}"] = {**iv, "parts": iv.pop("pairs")}
            row[f"mean_force_{base}_N"] = _mean([get(r)["holding_force_N"] for r in rs])
        row["mean_force_design_N"] = _mean([r["design"]["holding_force_N"] for r in rs])
        row["mean_objective_design"] = _mean([r["design"]["objective"] for r in rs])
        row["mean_objective_best_family"] = _mean([r["families"][r["best_family"]]["objective"] for r in rs])
        out[name] = row
    summary = {"groups": out, "graspable_parts": len(recs), "skipped_parts": len(records) - len(recs)}
    budgets = {"design": _mean([r["design"]["candidates"] for r in recs]),
               "family": _mean([f["candidates"] for r in recs for f in r["families"].values()])}
    if recs and budgets["design"] != budgets["family"]:  # --design-budget: say what each side searched
        summary["mean_candidates"] = budgets
    return summary


def _iv(d: dict, pct: bool = True) -> str:
    f = (lambda v: f"{100 * v:.1f} %") if pct else (lambda v: f"{v:.3f}")
    if not np.isfinite(d["value"]):
        return "-"
    return f"{f(d['value'])} [{f(d['ci95_low'])}, {f(d['ci95_high'])}]"


def report_markdown(summary: dict) -> str:
    """The comparison table (docs/design.md shows one)."""
    lines = ["| class | parts | design beats best family | ties | force saving vs best family | design beats random "
             "| force saving vs random | mean worst force: design / best family / random, N | mean objective: "
             "design / best family |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, r in summary["groups"].items():
        lines.append(
            f"| {name} | {r['parts']} | {_iv(r['beats_best_family'])} | {100 * r['ties_best_family']:.0f} % | "
            f"{_iv(r['force_saving_vs_best_family'])} | {_iv(r['beats_random'])} | {_iv(r['force_saving_vs_random'])} "
            f"| {r['mean_force_design_N']:.2f} / {r['mean_force_best_family_N']:.2f} / {r['mean_force_random_N']:.2f} "
            f"| {r['mean_objective_design']:.3f} / {r['mean_objective_best_family']:.3f} |")
    lines += ["", "Objective: share of the 4 conditions held + 0.2 x the worst least holding force on the quality's "
              "log scale (docs/design.md). Force: the worst least holding force over the conditions (the grip force, "
              "70 N, where one failed). Intervals: 95 % bootstrap over parts (2,000 draws). Beats: a strictly higher "
              f"objective; ties are not wins. {summary['skipped_parts']} part(s) the hand cannot open around were "
              "left out."]
    if "mean_candidates" in summary:
        c = summary["mean_candidates"]
        lines.append(f"Budgets differ: the design searched {c['design']:.0f} candidates per part (mean), each family "
                     f"and the random design {c['family']:.0f}; the best family is the best of 8 such searches.")
    return "\n".join(lines) + "\n"


def report(records: list[dict], out: str | Path) -> dict:
    """Write ``summary.json`` and ``compare.md`` into ``out``; -> the summary."""
    out = Path(out)
    s = summarize(records)
    write_json(out / "summary.json", s, indent=2)
    write_text(out / "compare.md", report_markdown(s))
    return s


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test: the chance of a split at least this uneven if each differing part went either
    way with probability 1/2 (ties are left out before calling)."""
    from math import comb

    n, k = wins + losses, min(wins, losses)
    if n == 0:
        return 1.0
    return float(min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2 ** n))


def paired(a: list[dict], b: list[dict], seed: int = 0, n_boot: int = 2000) -> dict:
    """Two comparison runs on the same parts (two weights, budgets or explorers), part by part: how often each
    design has the higher objective and the lower worst force (exact sign tests over the parts that differ),
    the saving of A's mean worst force against B's with a 95 % bootstrap interval over parts, and each run's
    share of parts beating its own best family, all over the graspable parts the two runs share."""
    from ..explore.survival import cluster_bootstrap_ratio

    ra = {r["sample"]: r for r in a if r.get("graspable")}
    rb = {r["sample"]: r for r in b if r.get("graspable")}
    splits = {r["settings"]["split"] for r in [*ra.values(), *rb.values()]}
    if len(splits) > 1:
        raise InputError(f"the two runs compare different splits ({', '.join(sorted(splits))}): give two runs of "
                         "one split")
    common = sorted(set(ra) & set(rb))
    if not common:
        raise InputError("the two runs share no graspable part: run both on the same --split and --parts")

    def counts(key: str, lower: bool) -> dict:
        x = np.array([ra[s]["design"][key] for s in common])
        y = np.array([rb[s]["design"][key] for s in common])
        a_wins, b_wins = int(((x < y) if lower else (x > y)).sum()), int(((y < x) if lower else (y > x)).sum())
        return {"a": a_wins, "b": b_wins, "equal": len(common) - a_wins - b_wins,
                "sign_test_p": sign_test(a_wins, b_wins)}

    rng = np.random.default_rng(seed)
    pairs = {str(s): [(rb[s]["design"]["holding_force_N"], ra[s]["design"]["holding_force_N"])] for s in common}
    saving = cluster_bootstrap_ratio(pairs, rng, n_boot).to_dict()
    saving["parts"] = saving.pop("pairs")
    runs = {}
    for name, r in (("a", ra), ("b", rb)):
        rs = [r[s] for s in common]
        runs[name] = {"weights": sorted({x["settings"]["weights"] for x in rs}),
                      "beats_best_family": sum(x["design"]["objective"] > x["families"][x["best_family"]]["objective"]
                                               for x in rs),
                      "mean_force_design_N": _mean([x["design"]["holding_force_N"] for x in rs]),
                      "mean_force_best_family_N": _mean([x["families"][x["best_family"]]["holding_force_N"]
                                                         for x in rs]),
                      "mean_objective_design": _mean([x["design"]["objective"] for x in rs])}
    return {"parts": len(common), "split": splits.pop(), "only_a": len(set(ra) - set(rb)),
            "only_b": len(set(rb) - set(ra)), "higher_objective": counts("objective", lower=False),
            "lower_force": counts("holding_force_N", lower=True), "force_saving_a_vs_b": saving, "runs": runs}


def versus_markdown(v: dict, names: tuple[str, str] = ("A", "B")) -> str:
    """The paired comparison as a short table (docs/design.md shows one)."""
    a, b = names
    o, f, s = v["higher_objective"], v["lower_force"], v["force_saving_a_vs_b"]
    lines = [f"{v['parts']} graspable {v['split']} part(s) in both runs (only in {a}: {v['only_a']}, only in {b}: "
             f"{v['only_b']}).", "", f"| | {a} | {b} |", "| --- | --- | --- |"]
    for label, key, fmt in (("weights", "weights", lambda x: ", ".join(x)),
                            ("design beats its best family", "beats_best_family", lambda x: f"{x} of {v['parts']}"),
                            ("mean worst force: design / best family, N", None, None),
                            ("mean objective of the design", "mean_objective_design", lambda x: f"{x:.3f}")):
        if key is None:
            cells = [f"{r['mean_force_design_N']:.2f} / {r['mean_force_best_family_N']:.2f}"
                     for r in (v["runs"]["a"], v["runs"]["b"])]
        else:
            cells = [fmt(v["runs"][k][key]) for k in ("a", "b")]
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    lines += ["", f"Part by part: {a}'s design has the higher objective on {o['a']}, {b}'s on {o['b']}, equal on "
              f"{o['equal']} (sign test p = {o['sign_test_p']:.2f}); the lower worst force on {f['a']} against "
              f"{f['b']}, equal on {f['equal']} (p = {f['sign_test_p']:.2f}). {a}'s mean worst force is "
              f"{_iv(s)} lower than {b}'s (95 % bootstrap interval over parts, 2,000 draws)."]
    return "\n".join(lines) + "\n"


def versus(a_path: str | Path, b_path: str | Path, out: str | Path) -> dict:
    """Write ``versus.json`` and ``versus.md`` for two runs' records into ``out``; -> the comparison."""
    a, b = read_records(a_path), read_records(b_path)
    for p, r in ((a_path, a), (b_path, b)):
        if not r:
            raise InputError(f"no records in {p}: give the records.jsonl of a design-compare run")
    v = paired(a, b)
    v["records"] = {"a": str(a_path), "b": str(b_path)}
    out = Path(out)
    write_json(out / "versus.json", v, indent=2)
    write_text(out / "versus.md", versus_markdown(v))
    return v
