"""``grammargrasp design-compare``: designed fingertips against the 8 families and a random dataset design."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..registry import DESIGN_STARTS, DESIGN_WEIGHTS, SPLITS
from ..registry import DESIGN_STARTS_HELP as STARTS_HELP
from .argtypes import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "design-compare", help="compare designed fingertips with the best family and a random design, by class",
        description="For each part of a split (one sample per part, classes in turn): `design`, each of the 8 "
                    "families with its own explored pose, and a random dataset design of the same split, all on the "
                    "same robust objective, budget and explorer. Writes records.jsonl (resumable: rerun the same "
                    "command), timings.jsonl, summary.json and compare.md with 95 % bootstrap intervals over parts. "
                    "See docs/design.md.")
    p.add_argument("--targets", help="target dataset (the weights' own, so the split holds unseen parts)")
    p.add_argument("--fingertips", help="fingertip dataset (random designs come from its designs of the split)")
    p.add_argument("--weights", default=DESIGN_WEIGHTS,
                   help=f"masked AE3 checkpoint (default: the shipped `{DESIGN_WEIGHTS}`; `masked`: the earlier)")
    p.add_argument("--split", default="test", choices=SPLITS,
                   help="the weights' split whose parts are compared (default test; tune on val only)")
    p.add_argument("--parts", type=positive_int, help="only the first N parts of the stratified order (default all)")
    p.add_argument("--budget", type=positive_int, default=40,
                   help="candidates per search (the design, each family, the random design; default 40)")
    p.add_argument("--design-budget", type=positive_int,
                   help="candidates of the design's own search, if not --budget: e.g. 8 x --budget, the "
                        "candidates the eight families share, for a comparison at equal episodes (default: "
                        "--budget)")
    p.add_argument("--starts", choices=DESIGN_STARTS, default="proposal",
                   help=f"{STARTS_HELP} (default proposal, as the earlier runs' records; `design` defaults to "
                        "both)")
    p.add_argument("--explorer", choices=("power", "cmaes"), default="power", help="explorer (default power)")
    p.add_argument("--seed", type=int, default=0, help="seed of the searches and of the random designs (default 0)")
    p.add_argument("--workers", type=positive_int, default=2, help="parts in parallel processes (default 2)")
    p.add_argument("--report", nargs="+", type=Path, metavar="RECORDS.jsonl",
                   help="only rebuild summary.json and compare.md from these records (no search)")
    p.add_argument("--versus", nargs=2, type=Path, metavar=("A.jsonl", "B.jsonl"),
                   help="compare two runs' records part by part (e.g. two --weights on the same split and parts): "
                        "sign tests on the design's objective and worst force, A's force saving against B's with "
                        "a 95 %% interval; writes versus.md and versus.json into --out (no search)")
    p.add_argument("--out", type=Path, default=Path("runs/design-compare"), help="output folder")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from ..design.compare import CompareConfig, read_records, report, run_compare, versus
    from ..design.search import DesignConfig
    from ..errors import InputError

    if args.versus:
        if args.report or args.targets:
            raise InputError("--versus compares two runs' records: leave out --report, --targets and --fingertips")
        v = versus(*args.versus, args.out)
        o, f = v["higher_objective"], v["lower_force"]
        print(f"{v['parts']} shared {v['split']} part(s): A's design has the higher objective on {o['a']}, B's on "
              f"{o['b']} (sign test p = {o['sign_test_p']:.2f}); the lower worst force on {f['a']} against {f['b']} "
              f"(p = {f['sign_test_p']:.2f})")
        print(f"wrote {args.out / 'versus.md'}, {args.out / 'versus.json'}")
        return 0
    if args.report:
        records = [r for path in args.report for r in read_records(path)]
        if not records:
            raise InputError(f"no records in {', '.join(map(str, args.report))}: give the records.jsonl of a run")
    else:
        if not (args.targets and args.fingertips):
            raise InputError("design-compare needs --targets and --fingertips (or --report RECORDS.jsonl)")
        cfg = CompareConfig(args.targets, args.fingertips, args.weights, args.split, args.parts, args.seed,
                            DesignConfig(budget=args.budget, explorer=args.explorer, seed=args.seed,
                            starts=args.starts), design_budget=args.design_budget)
        records = run_compare(cfg, args.out, args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    s = report(records, args.out)
    a = s["groups"]["all"]
    b = a["beats_best_family"]
    f = a["force_saving_vs_best_family"]
    print(f"{s['graspable_parts']} graspable part(s) ({s['skipped_parts']} skipped): the design beats the best family "
          f"on {100 * b['value']:.0f} % [{100 * b['ci95_low']:.0f}, {100 * b['ci95_high']:.0f}] of them; worst least "
          f"holding force {a['mean_force_design_N']:.2f} N against {a['mean_force_best_family_N']:.2f} N "
          f"({100 * f['value']:+.0f} % saving [{100 * f['ci95_low']:+.0f}, {100 * f['ci95_high']:+.0f}])")
    print(f"wrote {args.out / 'compare.md'}, {args.out / 'summary.json'}"
          + ("" if args.report else f", {args.out / 'records.jsonl'}"))
    return 0
