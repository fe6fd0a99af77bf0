"""``grammargrasp adapt``: the headline experiment: how fast each agent re-learns after a change."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .argtypes import positive_int


def register(sub: argparse._SubParsersAction) -> None:
    from ..adaptation import SPLITS
    from ..experiments import AGENTS, DEFAULT_AGENTS
    from ..explore import EXPLORERS
    from ..parallel import BACKENDS
    from ..weights import names_help

    p = sub.add_parser(
        "adapt", help="the adaptation experiment: latent vs raw-pose agents after a gripper or target change",
        description="Phase 1: each agent learns a (target, fingertip) task until 80% of the last M episodes "
        "succeed. Phase 2: the fingertip (gripper change) or the target (target change) changes, the policy is "
        "kept, and the episodes until 80% again are counted; runs that reach the cap are censored. Pairs are "
        "drawn from the autoencoders' held-out test split (--split) and kept only where a pre-search found a "
        "grasp for both tasks. Runs are spread over --workers processes (or a Ray cluster), one whole run per "
        "task. Writes OUT/records.jsonl (resumable: rerun the same command; the same bytes whatever the "
        "backend), OUT/timings.jsonl, OUT/summary.json, OUT/km.png, OUT/curves.png and OUT/adapt.md. "
        "--report RECORDS rebuilds those from committed records without simulating.")
    p.add_argument("--targets", type=Path, help="target dataset (.h5)")
    p.add_argument("--fingertips", type=Path, help="fingertip dataset (.h5)")
    p.add_argument("--grasps", type=Path, default=None, metavar="GRASPS.h5",
                   help="grasp dataset (`grammargrasp data grasps`) whose train-split grasps make agent "
                   "pose-knn-prior's prior; needed only by that agent")
    p.add_argument("--weights", default=None,
                   help=f"AE3 checkpoint or run folder, or a shipped name: {names_help()} "
                   "(random-pairing: the paper's pairing, for the ablation)")
    p.add_argument("--agents", default=",".join(DEFAULT_AGENTS),
                   help=f"comma-separated agents of {', '.join(AGENTS)} (default {','.join(DEFAULT_AGENTS)})")
    p.add_argument("--split", choices=SPLITS, default="test",
                   help="task pool: the weights' held-out test split (default), val, train (seen tasks) or all")
    p.add_argument("--pairs", type=positive_int, default=20, help="change pairs of each kind (default 20)")
    p.add_argument("--seeds", type=positive_int, default=5, help="seeds per pair (default 5)")
    p.add_argument("--budget", type=positive_int, default=400, help="episode cap of each phase (default 400)")
    p.add_argument("--window", type=positive_int, default=20, help="M of eq. (28) (default 20)")
    p.add_argument("--threshold", type=float, default=0.8, help="R_success of eq. (28) (default 0.8)")
    p.add_argument("--changes", default="gripper,target", help="gripper, target or both (default both)")
    p.add_argument("--explorer", choices=tuple(EXPLORERS), default="power",
                   help="explorer of every agent (default power: episodic PoWER)")
    p.add_argument("--presearch", type=positive_int, default=24,
                   help="poses of the feasibility pre-search (default 24)")
    p.add_argument("--seed", type=int, default=0, help="seed of the pair selection (default 0)")
    p.add_argument("--workers", type=positive_int, default=1, help="runs in parallel (default 1)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="serial, process (default when --workers > 1) or ray")
    p.add_argument("--address", default=None, help="Ray cluster to join, e.g. auto (with --backend ray)")
    p.add_argument("--no-episode-logs", action="store_true",
                   help="do not keep each run's per-episode JSONL under OUT/episodes")
    p.add_argument("--baselines", default=None, metavar="AGENTS",
                   help="agents the others are compared against in the report, in order (default "
                   "pose,pose-reanchored,pose-learned-start,latent-no-screen)")
    p.add_argument("--report", type=Path, nargs="+", default=None, metavar="RECORDS",
                   help="rebuild the tables and plots from records.jsonl file(s) into --out, without simulating; "
                   "several files (runs of other agents on the same pairs and settings) are merged")
    p.add_argument("--tag", nargs="+", default=None, metavar="TAG",
                   help="with --report: one tag per RECORDS file, appended to its agents' names as AGENT@TAG "
                   "(- for none), so that the same agent run with other weights can be compared; "
                   "--baselines may then name AGENT@TAG")
    p.add_argument("--only", default=None, metavar="AGENTS",
                   help="with --report: keep only these agents (AGENT@TAG after --tag) in the tables and plots, "
                   "so that a merge of many runs can be drawn with the few agents a comparison needs")
    p.add_argument("--out", type=Path, default=Path("runs/adapt"), help="run folder (default runs/adapt)")
    p.add_argument("--json", type=Path, default=None, help="also write the summary as JSON here")
    p.set_defaults(func=_adapt)


def write_report(records: list, out: Path, window: int, threshold: float, settings: dict | None = None,
                 json_path: Path | None = None, baselines: tuple[str, ...] | None = None) -> dict:
    """summary.json, km.png, curves.png and adapt.md in ``out`` from records; returns the summary and table.
    ``baselines``: the agents the others are compared against (None: ``survival.BASELINES``)."""
    from ..explore import plot_curves, plot_km, summarize
    from ..explore.survival import BASELINES
    from ..output import strict_json, write_text
    from ..report import adaptation_table, ceiling_table

    summary = summarize(records, baselines=BASELINES if baselines is None else baselines)
    if settings is not None:
        summary["config"] = settings
    text = strict_json(summary)
    write_text(out / "summary.json", text)
    plot_km(records, out / "km.png", threshold=threshold)
    plot_curves(records, out / "curves.png", window=window, threshold=threshold)
    table = adaptation_table(summary)
    head = ""
    if settings is not None:
        split = settings.get("split", "?")
        head = (f"Change pairs from the autoencoders' **{split}** split"
                f"{' (parts and designs the weights never saw)' if split == 'test' else ''}; "
                f"{settings.get('pairs_per_kind')} pairs of each change x {settings.get('seeds')} seeds, agents "
                f"{', '.join(settings.get('agents', []))}, window M = {settings.get('window')}, "
                f"{settings.get('threshold')} success, cap {settings.get('budget')} episodes per phase.\n\n")
    ceiling = ("What the window allows: no run reaches the threshold before M episodes, so no agent can beat a "
               "baseline by more than `1 - M / RMST(baseline)`:\n\n" + ceiling_table(summary, window))
    write_text(out / "adapt.md", f"# Adaptation experiment\n\n{head}{table}\n\n{ceiling}\n\n"
               "![Kaplan-Meier](km.png)\n")
    if json_path is not None:
        write_text(json_path, text)
    return {"summary": summary, "table": table}


def merge_runs(paths: list[Path], tags: list[str] | None = None) -> tuple[list, dict | None]:
    """Records of several adapt runs on the same pairs and settings (each with its own agents), merged.

    The runs must share their pairs (pairs.json) and every setting but the agents, the weights and the
    grasp dataset of the kNN prior; a
    (agent, pair, seed) present twice is refused. ``tags``: one per path ("-" or "" for none), appended to
    that file's agent names as ``AGENT@TAG``, so that one agent run with two weights can be compared.
    -> (records, settings with the agents joined and the weights per agent)."""
    import dataclasses

    from ..errors import InputError
    from ..explore.adapt import read_records

    if tags is not None and len(tags) != len(paths):
        raise InputError(f"--tag: {len(tags)} tag(s) for {len(paths)} RECORDS file(s): give one per file (- for none)")
    tags = ["" if t in ("-", "") else t for t in (tags or [""] * len(paths))]
    bad = [t for t in tags if "@" in t or "," in t or t.strip() != t]
    if bad:
        raise InputError(f"--tag: {bad[0]!r} holds '@', ',' or spaces: use a plain word such as 6d")

    def tagged(agent: str, tag: str) -> str:
        return f"{agent}@{tag}" if tag else agent

    records, infos, seen = [], [], set()
    for path, tag in zip(paths, tags, strict=True):
        recs = [dataclasses.replace(r, agent=tagged(r.agent, tag)) if tag else r for r in read_records(path)]
        if not recs:
            raise InputError(f"{path}: no records")
        for r in recs:
            if r.key in seen:
                raise InputError(f"{path}: run {r.agent} {r.pair} seed {r.seed} is in two of the files")
            seen.add(r.key)
        records += recs
        pairs_file = path.with_name("pairs.json")
        infos.append((path, tag, json.loads(pairs_file.read_text()) if pairs_file.is_file() else {}))
    first = infos[0][2].get("settings")
    if first is None or (len(infos) == 1 and not infos[0][1]):
        return records, first
    shared = ("agents", "weights", "grasps")
    settings = {**{k: v for k, v in first.items() if k not in shared}, "agents": [], "weights_by_agent": {}}
    for path, tag, info in infos:
        s = info.get("settings") or {}
        diff = sorted(k for k in set(s) | set(first) if k not in shared and s.get(k) != first.get(k))
        if diff or info.get("pairs") != infos[0][2].get("pairs"):
            raise InputError(f"{path}: another experiment ({', '.join(diff) or 'the pairs'} differ): merge only "
                             "runs on the same pairs and settings")
        agents = [tagged(a, tag) for a in s.get("agents", [])]
        settings["agents"] += agents
        settings["weights_by_agent"].update({a: s.get("weights") for a in agents})
    return records, settings


def _check_baselines_ran(asked: tuple[str, ...] | None, agents, where: str) -> None:
    """A clear error for an explicit --baselines name that is not among ``agents`` (it would compare nothing)."""
    from ..errors import InputError

    missing = [b for b in asked or () if b not in set(agents)]
    if missing:
        raise InputError(f"--baselines: {', '.join(missing)} not among the agents of {where} "
                         f"({', '.join(sorted(set(agents)))}): name agents that ran, or merge and tag record files "
                         "with --report ... --tag")


def _keep_only(records: list, settings: dict | None, only: str) -> tuple[list, dict | None]:
    """The records and settings of the agents named in ``only`` (--only), in their order; a name that ran in
    none of the files is a clear error."""
    from ..errors import InputError

    keep = _names(only)
    ran = sorted({r.agent for r in records})
    missing = [a for a in keep if a not in ran]
    if not keep or missing:
        raise InputError(f"--only: {', '.join(missing) or 'no agent'} not among the agents of the records "
                         f"({', '.join(ran)}): name agents that ran (AGENT@TAG after --tag)")
    records = [r for r in records if r.agent in keep]
    if settings is not None:
        settings = {**settings, "agents": [a for a in settings.get("agents", []) if a in keep]}
        if "weights_by_agent" in settings:
            settings["weights_by_agent"] = {a: w for a, w in settings["weights_by_agent"].items() if a in keep}
    return records, settings


def report_command(args: argparse.Namespace) -> dict:
    records, settings = merge_runs(list(args.report), args.tag)
    if args.only is not None:
        records, settings = _keep_only(records, settings, args.only)
    _check_baselines_ran(_baselines(args), [r.agent for r in records], "the records")
    window = (settings or {}).get("window", args.window)
    threshold = (settings or {}).get("threshold", args.threshold)
    args.out.mkdir(parents=True, exist_ok=True)
    return write_report(records, args.out, window, threshold, settings, args.json, _baselines(args))


def adapt_command(args: argparse.Namespace) -> dict:
    from ..adaptation import AdaptExperiment, run_adapt
    from ..errors import InputError
    from .outputs import check_output

    check_output(args.out / "records.jsonl", "out")  # --out is a folder here
    _baselines(args)  # a bad name fails here, before any run
    if args.report is not None:
        return report_command(args)
    if args.tag is not None or args.only is not None:
        raise InputError(f"{'--tag' if args.tag is not None else '--only'} picks agents of --report RECORDS "
                         "files: use it with --report (a run's agents are --agents)")
    if args.targets is None or args.fingertips is None:
        raise InputError("--targets and --fingertips are required (or --report RECORDS to rebuild a report)")
    _check_baselines_ran(_baselines(args), _names(args.agents), "--agents")
    config = AdaptExperiment(pairs_per_kind=args.pairs, seeds=args.seeds, budget=args.budget, window=args.window,
                             threshold=args.threshold, presearch=args.presearch, explorer=args.explorer,
                             kinds=_names(args.changes), agents=_names(args.agents), split=args.split,
                             seed=args.seed)
    r = run_adapt(args.targets, args.fingertips, args.out, config, args.weights,
                  backend=args.backend or ("process" if args.workers > 1 else "serial"), workers=args.workers,
                  address=args.address, episode_logs=not args.no_episode_logs, grasps=args.grasps)
    return write_report(r.records, args.out, args.window, args.threshold, r.settings, args.json, _baselines(args))


def _baselines(args: argparse.Namespace) -> tuple[str, ...] | None:
    """--baselines as names of AGENTS, or None for the default; a clear error for an unknown name."""
    from ..errors import InputError
    from ..experiments import AGENTS

    if getattr(args, "baselines", None) is None:
        return None
    names = _names(args.baselines)
    unknown = [n for n in names if n.split("@", 1)[0] not in AGENTS or n.endswith("@")]
    if unknown or not names:
        raise InputError(f"--baselines: unknown agent(s) {', '.join(unknown) or '(none given)'}: choose from "
                         f"{', '.join(AGENTS)}")
    return names


def _names(text: str) -> tuple[str, ...]:
    """``"a, b,"`` -> ("a", "b")."""
    return tuple(k.strip() for k in text.split(",") if k.strip())


def _adapt(args: argparse.Namespace) -> int:
    r = adapt_command(args)
    print(r["table"])
    print(f"wrote {args.out / 'summary.json'}, km.png, curves.png, adapt.md"
          + ("" if args.report else f" beside {args.out / 'records.jsonl'}"))
    return 0
