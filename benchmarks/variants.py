"""The `--set KEY=VALUE ... --tag SUFFIX` options of the benchmarks that rerun their cases under
other settings (a scheme): one definition, and the flags as a results file quotes its command."""
from __future__ import annotations


def add_arguments(ap):
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE",
                    help="a case assignment applied to every run (e.g. 'solver.method.scheme=\"stable\"')")
    ap.add_argument("--tag", default="", help="a variant's name: its files go to results/<tag>/ (e.g. stable)")


def results_dir(results, tag: str):
    """Where a variant's files go: results/<tag>/ (the tag without a leading underscore), or
    results/ itself for the benchmark's own run."""
    out = results / tag.strip("_") if tag else results
    out.mkdir(parents=True, exist_ok=True)
    return out


def flags(args) -> str:
    """The options as typed, for the results file's 'made by' line."""
    return "".join(f" --set '{s}'" for s in args.sets) + (f" --tag {args.tag}" if args.tag else "")
