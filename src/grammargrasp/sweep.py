"""Single-part search over many held-out parts (``grammargrasp sweep``): latent against pose, by class.

For every class of generated part, the first ``per_class`` samples of the weights' held-out split, with
each fingertip family's default design, run ``explore`` once per space and seed: PoWER from the space's
own start (the latent agent from the learnt start and head-screened with grasp-aware weights; the pose
agent from the top-down prior), stopping at eq. (28) (80 % of the last 20 episodes) or the budget.
Parts the hand cannot open around are recorded as such and left out of the rates. Each run is one task
for :func:`..parallel.map_unordered`; records are written sorted, so any backend gives the same file.
"""

from __future__ import annotations

import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .errors import InputError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepRun:
    """One explore run of the sweep."""

    target: int
    """Sample index in the target dataset."""
    class_name: str
    """Its machining-feature class."""
    family: str
    """Fingertip family (its default design)."""
    space: str
    """latent or pose."""
    seed: int
    """Explorer seed."""

    @property
    def key(self) -> tuple:
        return (self.target, self.family, self.space, self.seed)

    def name(self) -> str:
        return f"T{self.target}/{self.family}/{self.space}/seed{self.seed}"


@dataclass(frozen=True)
class SweepWorld:
    """What every worker needs to run a :class:`SweepRun` (plain strings: it pickles)."""

    targets: str
    """Target dataset."""
    weights: str | None
    """AE3 checkpoint; None = the shipped weights."""
    budget: int
    """Episode cap of each run."""
    penalty_on: str = "every"
    """Which episodes the latent space charges eq. (23)'s reconstruction terms on (``explore --penalty-on``)."""
    latent_basis: str = "axes"
    """The axes of the latent explorer (``explore --latent-basis``)."""


_GZ: dict = {}


def _grammarizer(weights: str | None):
    from . import weights as shipped

    if weights not in _GZ:
        _GZ[weights] = shipped.load(weights)[0]
    return _GZ[weights]


def run_one(job: tuple[SweepWorld, SweepRun]) -> dict:
    """One explore run -> its record (reached_at None when eq. 28 never held; graspable False: not run)."""
    from .experiments import explore_part
    from .fingertips import default_fingertip
    from .io import read_target

    world, r = job
    sample = read_target(world.targets, r.target)
    rec = {**asdict(r), "budget": world.budget}
    try:
        res = explore_part(sample, default_fingertip(r.family), _grammarizer(world.weights), r.space, "power",
                           world.budget, r.seed, progress=False, penalty_on=world.penalty_on,
                           basis=world.latent_basis)
    except InputError as exc:
        if "no grasp exists" not in str(exc):
            raise
        return {**rec, "graspable": False}
    return {**rec, "graspable": True, "reached_at": res.reached_at, "episodes": res.episodes,
            "success_rate": res.success_rate, "best_quality": res.best_reward}


def plan(targets: str, training: dict, per_class: int, families: tuple[str, ...], seeds: int,
         split: str = "test", spaces: tuple[str, ...] = ("latent", "pose")) -> list[SweepRun]:
    """The runs: the first ``per_class`` held-out samples of each class x families x spaces x seeds."""
    from .dataset import open_dataset
    from .experiments import PART_SPACES
    from .features import CLASS_NAMES
    from .fingertips import FAMILY_NAMES

    unknown = [s for s in spaces if s not in PART_SPACES]
    if unknown or not spaces:
        raise InputError(f"unknown space(s) {', '.join(unknown) or '(none)'}: choose from {', '.join(PART_SPACES)}")
    bad = [f for f in families if f not in FAMILY_NAMES]
    if bad or not families:
        raise InputError(f"unknown fingertip famil{'ies' if len(bad) > 1 else 'y'} {', '.join(bad) or '(none)'}: "
                         f"choose from {', '.join(FAMILY_NAMES)}")
    with open_dataset(targets, "targets", ("samples/label",)) as f:
        labels = f["samples/label"][:].astype(np.int64)
    rows = _split_rows(targets, training, split)
    runs = []
    for c, name in enumerate(CLASS_NAMES):
        for t in rows[labels[rows] == c][:per_class]:
            runs += [SweepRun(int(t), name, fam, sp, s) for fam in families for sp in PART_SPACES if sp in spaces
                     for s in range(seeds)]
    if not runs:
        raise InputError(f"no {split}-split samples in {targets}: use a larger dataset or --split all")
    return runs


def _split_rows(targets: str, training: dict, split: str) -> np.ndarray:
    from .dataset import open_dataset
    from .train.data import split_by_group

    with open_dataset(targets, "targets", ("samples/part_index",)) as f:
        part_index = f["samples/part_index"][:].astype(np.int64)
    if split == "all":
        return np.arange(len(part_index))
    t = training or {}
    return np.sort(split_by_group(part_index, t.get("val_fraction", 0.1), t.get("test_fraction", 0.1),
                                  t.get("split_seed", 0), "parts")[split])


def run_sweep(world: SweepWorld, runs: list[SweepRun], out: Path, backend: str = "process", workers: int = 1,
              address: str | None = None, progress: bool = True) -> list[dict]:
    """Every run not yet in ``out/records.jsonl`` (a rerun resumes); -> all records, sorted."""
    from tqdm import tqdm

    from .output import write_text
    from .parallel import map_unordered

    out.mkdir(parents=True, exist_ok=True)
    path, partial = out / "records.jsonl", out / "partial.jsonl"  # partial: runs appended as they finish
    done = {}
    for p in (path, partial):  # what a killed or finished earlier run left
        if p.exists():
            for line in p.read_text().splitlines():
                try:
                    d = json.loads(line)
                except json.JSONDecodeError:  # a line cut by a kill: that run is done again
                    continue
                done[(d["target"], d["family"], d["space"], d["seed"])] = d
    todo = [r for r in runs if r.key not in done]
    bar = tqdm(total=len(runs), initial=len(runs) - len(todo), desc="sweep", unit="run", disable=not progress)
    with open(partial, "a") as f:
        for job, rec in map_unordered(run_one, [(world, r) for r in todo], backend, workers,
                                      describe=lambda j: j[1].name(), address=address):
            done[job[1].key] = rec
            f.write(json.dumps(rec) + "\n")
            f.flush()
            bar.update(1)
    bar.close()
    records = [done[r.key] for r in sorted(runs, key=lambda r: r.key)]
    write_text(path, "".join(json.dumps(d, sort_keys=True) + "\n" for d in records))
    partial.unlink(missing_ok=True)
    return records


def summarize_sweep(records: list[dict], threshold: float = 0.95) -> dict:
    """Reach-80 % share and median episodes to it, per space, overall and per class, over graspable runs."""
    def stats(rs: list[dict]) -> dict:
        ok = [r for r in rs if r.get("graspable")]
        reached = [r["reached_at"] for r in ok if r["reached_at"] is not None]
        capped = [r["reached_at"] if r["reached_at"] is not None else r["budget"] for r in ok]
        return {"runs": len(ok), "reached": len(reached), "reach_rate": len(reached) / len(ok) if ok else None,
                "median_episodes_to_80": float(np.median(reached)) if reached else None,
                "median_episodes_capped": float(np.median(capped)) if capped else None,
                "mean_episodes_capped": float(np.mean(capped)) if capped else None}

    spaces = sorted({r["space"] for r in records})
    out = {"ungraspable_runs": sum(not r.get("graspable") for r in records), "spaces": {}}
    for sp in spaces:
        rs = [r for r in records if r["space"] == sp]
        out["spaces"][sp] = {"all": stats(rs),
                             "by_class": {c: stats([r for r in rs if r["class_name"] == c])
                                          for c in sorted({r["class_name"] for r in rs})},
                             "by_family": {f: stats([r for r in rs if r["family"] == f])
                                           for f in sorted({r["family"] for r in rs})}}
    lat, pose = out["spaces"].get("latent", {}).get("all"), out["spaces"].get("pose", {}).get("all")
    if lat and pose and lat["runs"]:
        out["latent_vs_pose"] = paired(records, records, "latent", "pose")
        out["goal"] = {"latent_reach_rate_at_least": threshold,
                       "latent_reach_rate_met": bool(lat["reach_rate"] >= threshold),
                       "latent_median_capped_at_most_pose": bool(lat["median_episodes_capped"]
                                                                <= pose["median_episodes_capped"])}
    return out


def paired(records_a: list[dict], records_b: list[dict], space_a: str, space_b: str, boot: int = 4000,
           seed: int = 0) -> dict:
    """Run by run (the same part, family and seed, graspable in both), the ``space_a`` runs of ``records_a``
    against the ``space_b`` runs of ``records_b``: how many reached 80 % in both, in only one, and the mean
    and median difference of episodes to 80 % (a - b; the budget for a run that did not reach), with a 95 %
    bootstrap interval of the mean over the runs (``boot`` resamples, seeded)."""
    def index(records: list[dict], space: str) -> dict:
        return {(r["target"], r["family"], r["seed"]): r for r in records if r["space"] == space and r.get("graspable")}

    a, b = index(records_a, space_a), index(records_b, space_b)
    keys = sorted(set(a) & set(b))
    if not keys:
        raise InputError(f"no run of space {space_a} has a counterpart of space {space_b} (same part, family, seed)")

    def capped(r: dict) -> int:
        return r["reached_at"] if r["reached_at"] is not None else r["budget"]

    d = np.array([capped(a[k]) - capped(b[k]) for k in keys], dtype=np.float64)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    means = d[rng.integers(0, len(d), (boot, len(d)))].mean(axis=1)
    ra = [a[k]["reached_at"] is not None for k in keys]
    rb = [b[k]["reached_at"] is not None for k in keys]
    return {"runs": len(keys), "both_reached": sum(x and y for x, y in zip(ra, rb, strict=True)),
            "only_a": sum(x and not y for x, y in zip(ra, rb, strict=True)),
            "only_b": sum(y and not x for x, y in zip(ra, rb, strict=True)),
            "mean_difference": float(d.mean()), "median_difference": float(np.median(d)),
            "interval": [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]}


def paired_line(p: dict, a: str, b: str) -> str:
    """One sentence of :func:`paired`'s figures."""
    lo, hi = p["interval"]
    return (f"{a} against {b}, run by run ({p['runs']} runs): reached in both {p['both_reached']}, only {a} "
            f"{p['only_a']}, only {b} {p['only_b']}; episodes to 80 % (budget if not reached) {a} - {b}: mean "
            f"{p['mean_difference']:+.1f} [{lo:+.1f}, {hi:+.1f}], median {p['median_difference']:+.1f}")


def sweep_markdown(summary: dict) -> str:
    """The summary as Markdown tables: overall and by class, one column pair per space."""
    sp = list(summary["spaces"])
    lines = ["| space | runs | reach 80 % | median episodes to 80 % (reached) | median episodes (cap = budget) |",
             "| --- | --- | --- | --- | --- |"]
    fmt = lambda v, p="{:.2f}": "-" if v is None else p.format(v)  # noqa: E731
    for s in sp:
        a = summary["spaces"][s]["all"]
        lines.append(f"| {s} | {a['runs']} | {fmt(a['reach_rate'])} | {fmt(a['median_episodes_to_80'], '{:.0f}')} | "
                     f"{fmt(a['median_episodes_capped'], '{:.0f}')} |")
    lines += ["", "| class | " + " | ".join(f"{s} reach | {s} median (cap)" for s in sp) + " |",
              "| --- |" + " --- | --- |" * len(sp)]
    classes = sorted(set().union(*(summary["spaces"][s]["by_class"] for s in sp)))
    for c in classes:
        cells = []
        for s in sp:
            v = summary["spaces"][s]["by_class"].get(c, {})
            cells += [fmt(v.get("reach_rate")), fmt(v.get("median_episodes_capped"), "{:.0f}")]
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
