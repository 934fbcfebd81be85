"""The `--set KEY=VALUE ... --tag SUFFIX` options of the benchmarks that rerun their cases under
other settings (a scheme): one definition, and the flags as a results file quotes its command."""
from __future__ import annotations


def add_arguments(ap):
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE",
                    help="a case assignment applied to every run (e.g. 'solver.method.scheme=\"stable\"')")
    ap.add_argument("--tag", default="", help="added to the name of every file written (e.g. _stable)")


def flags(args) -> str:
    """The options as typed, for the results file's 'made by' line."""
    return "".join(f" --set '{s}'" for s in args.sets) + (f" --tag {args.tag}" if args.tag else "")
