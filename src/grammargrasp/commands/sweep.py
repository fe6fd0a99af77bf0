"""``grammargrasp sweep``: explore (latent and pose) over the held-out parts of every class, by fingertip family."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from .argtypes import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    from ..adaptation import SPLITS
    from ..parallel import BACKENDS
    from ..registry import DEFAULT_LATENT_BASIS, DEFAULT_PENALTY_ON, LATENT_BASES, PENALTY_RULES
    from ..weights import names_help

    p = subparsers.add_parser(
        "sweep", help="explore latent and pose over held-out parts of every class, with several fingertips",
        description="For each machining-feature class, the first --per-class samples of the weights' held-out "
        "split are searched with each fingertip family's default design, once per space (latent, pose) and "
        "seed, by `explore`'s PoWER up to eq. (28) (80 % of the last 20) or --budget. Writes OUT/records.jsonl "
        "(sorted: the same bytes for any backend), OUT/summary.json and OUT/sweep.md (reach-80 % rates and "
        "median episodes, overall and by class). A rerun resumes; parts the hand cannot open around are "
        "recorded and left out of the rates. See docs/exploration.md.")
    p.add_argument("--targets", type=Path, default=None, help="target dataset (.h5), the weights' own (required "
                   "unless --compare)")
    p.add_argument("--weights", default=None,
                   help=f"AE3 checkpoint or run folder, or a shipped name ({names_help()})")
    p.add_argument("--per-class", type=positive_int, default=1, help="held-out samples per class (default 1)")
    p.add_argument("--families", default="flat,v_groove,concave_cylinder",
                   help="fingertip families, comma-separated (default flat,v_groove,concave_cylinder)")
    p.add_argument("--seeds", type=positive_int, default=1, help="explorer seeds per part (default 1)")
    p.add_argument("--spaces", default="latent,pose",
                   help="spaces to search, comma-separated (default latent,pose); a later run into the same "
                   "--out adds the others")
    p.add_argument("--penalty-on", choices=PENALTY_RULES, default=DEFAULT_PENALTY_ON,
                   help="latent space: charge eq. (23)'s reconstruction terms on every episode or only on grasps "
                   f"that held (explore --penalty-on) (default {DEFAULT_PENALTY_ON})")
    p.add_argument("--latent-basis", choices=LATENT_BASES, default=DEFAULT_LATENT_BASIS,
                   help="latent space (explore --latent-basis): the axes along which PoWER adapts its spread: the "
                   "latent coordinates (axes) or the decoder's pose-sensitive directions at the start (decoder; "
                   "docs/exploration.md) "
                   f"(default {DEFAULT_LATENT_BASIS})")
    p.add_argument("--budget", type=positive_int, default=200, help="episode cap of each run (default 200)")
    p.add_argument("--split", choices=SPLITS, default="test",
                   help="which split's parts (default test: parts the weights never saw)")
    p.add_argument("--workers", type=positive_int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    p.add_argument("--backend", choices=BACKENDS, default="process", help="process (default) or ray")
    p.add_argument("--address", default=None, help="Ray cluster address (with --backend ray), e.g. auto")
    p.add_argument("--out", type=Path, default=Path("runs/sweep"), help="output folder (default runs/sweep)")
    p.add_argument("--compare", nargs=2, metavar="RECORDS[:SPACE]", default=None,
                   help="run nothing: compare two sweeps' records run by run (same part, family, seed), e.g. "
                   "runs/a/records.jsonl:latent runs/b/records.jsonl:latent (space default latent): runs reached "
                   "by both or one, and the mean difference of episodes to 80 %% with a 95 %% bootstrap interval")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .. import weights as shipped
    from ..checkpoint import model_paths, read_sidecar
    from ..errors import InputError
    from ..output import strict_json, write_json, write_text
    from ..runfolder import check_same_settings
    from ..sweep import SweepWorld, paired_line, plan, run_sweep, summarize_sweep, sweep_markdown

    if args.compare is not None:
        return _compare(args.compare)
    if args.targets is None:
        raise InputError("--targets is required: give the target dataset (.h5) the weights were trained on")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out} is a file: give a folder")
    weights = str(model_paths(shipped.resolve(args.weights), "ae3")[0])  # a run folder -> its ae3.safetensors
    training = read_sidecar(weights, "ae3").get("training", {})
    families = tuple(f for f in args.families.split(",") if f)
    spaces = tuple(s for s in args.spaces.split(",") if s)
    runs = plan(str(args.targets), training, args.per_class, families, args.seeds, args.split, spaces)
    settings = {"targets": str(args.targets.resolve()), "weights": str(Path(weights).resolve()),
                "per_class": args.per_class, "families": list(families), "seeds": args.seeds,
                "budget": args.budget, "split": args.split, "penalty_on": args.penalty_on,
                "latent_basis": args.latent_basis}
    sfile = args.out / "settings.json"
    if sfile.exists():
        check_same_settings({"latent_basis": "axes", **json.loads(sfile.read_text())}, settings,
                            args.out, "a sweep",
                            "rerun with the same settings to go on, or choose another --out")
    else:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(sfile, settings, indent=2, newline=True)
    world = SweepWorld(str(args.targets.resolve()), args.weights, args.budget, args.penalty_on, args.latent_basis)
    backend = "serial" if args.workers == 1 and args.backend == "process" else args.backend
    records = run_sweep(world, runs, args.out, backend, args.workers, args.address)
    summary = summarize_sweep(records)
    write_text(args.out / "summary.json", strict_json({"settings": settings, **summary}))
    md = sweep_markdown(summary)
    write_text(args.out / "sweep.md", md)
    print(md, end="")
    if "latent_vs_pose" in summary:
        print(paired_line(summary["latent_vs_pose"], "latent", "pose"))
    print(f"{len(records)} runs ({summary['ungraspable_runs']} on parts the hand cannot take); "
          f"records {args.out / 'records.jsonl'}, summary {args.out / 'summary.json'}")
    return 0


def _compare(specs: list[str]) -> int:
    """``sweep --compare A[:SPACE] B[:SPACE]``: the run-by-run comparison of two sweeps' records."""
    from ..errors import InputError
    from ..sweep import paired, paired_line

    loaded = []
    for spec in specs:
        path, _, space = spec.rpartition(":") if spec.endswith((":latent", ":pose")) else (spec, "", "latent")
        f = Path(path)
        if not f.is_file():
            raise InputError(f"--compare {spec}: no such records file: give a sweep's records.jsonl[:latent|:pose]")
        try:
            records = [json.loads(x) for x in f.read_text().splitlines() if x.strip()]
        except json.JSONDecodeError as exc:
            raise InputError(f"--compare {spec}: not a sweep's records ({exc})") from None
        loaded.append((records, space, f"{f.parent.name}:{space}"))
    (ra, sa, na), (rb, sb, nb) = loaded
    print(paired_line(paired(ra, rb, sa, sb), na, nb))
    return 0
