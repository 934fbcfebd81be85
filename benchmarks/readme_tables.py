"""Write the speed-accuracy section of docs/status.md from the benchmark results, so that nothing
in it is typed in by hand.

    .venv/bin/python benchmarks/readme_tables.py

Reads benchmarks/results/accuracy.md (benchmarks/accuracy.py), term_cost.md
(benchmarks/term_cost.py) and step_cost.md (benchmarks/step_cost.py) and replaces what stands between the markers
`<!-- speed-accuracy:start -->` and `<!-- speed-accuracy:end -->` in docs/status.md: a compact table
(one row per scene, metric and resolution: error, ms per step, total seconds), the chart
benchmarks/results/accuracy.png, the cost of each optional term, the cost per step against the
number of particles, and a recommendation computed from the table (the cheapest run within a
stated error, per metric).
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).parents[1]
RESULTS = ROOT / "benchmarks" / "results"
START, END = "<!-- speed-accuracy:start -->", "<!-- speed-accuracy:end -->"


def table(path: Path):
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    head = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append(dict(zip(head, [c.strip() for c in line.strip("|").split("|")])))
    return rows


def section() -> str:
    acc = table(RESULTS / "accuracy.md")
    out = [START, "", "Measured by `benchmarks/accuracy.py` on a 2-core CPU (2D, float32; written into this page by "
           "`benchmarks/readme_tables.py`). Error against the reference named; cost per step without compile "
           "and the run's total seconds with compile and settling.", "",
           "| scene | metric | variant | error | ms per step | total s |", "|---|---|---|---|---|---|"]
    for r in acc:
        out.append(f"| {r['scene']} | {r['metric']} | {r['variant']} | {r['error']} | {r['ms per step']} | "
                   f"{r['total s']} |")
    out += ["", "![error against cost](../benchmarks/results/accuracy.png)", ""]
    # the recommendation: per metric, the cheapest completed run with an error under 1%
    out.append("For an error under 1%, per metric (the cheapest completed run that reached it):")
    out.append("")
    for key in sorted({(r["scene"], r["metric"]) for r in acc if r["metric"] != "-"}):
        runs = [r for r in acc if (r["scene"], r["metric"]) == key and r["run"] == "completed"]
        if not runs:
            continue
        good = [r for r in runs if abs(float(r["error"])) < 0.01]
        if good:
            pick = min(good, key=lambda r: float(r["total s"]))
            out.append(f"- {key[0]}, {key[1]}: {pick['variant']} (error {pick['error']}, {pick['ms per step']} ms per "
                       f"step, {pick['total s']} s in all)")
        else:
            best = min(runs, key=lambda r: abs(float(r["error"])))
            out.append(f"- {key[0]}, {key[1]}: no run reached 1%; the best was {best['variant']} (error "
                       f"{best['error']}, {best['total s']} s)")
    # the spread of the free-decay period over the variants that change only the numerics at the
    # base spacing (time step, tolerance, precision, preconditioner): what a pick can be trusted to
    numerics = ("dt / 2", "cg_tol", "float64", "preconditioner")
    spread = [float(r["error"]) for r in acc if r["scene"] == "free decay" and r["run"] == "completed"
              and any(k in r["variant"] for k in numerics)]
    spread_text = (f" ({min(spread):+.1%} to {max(spread):+.1%} over dt / 2, cg_tol, float64 and the other "
                   "preconditioner)" if spread else "")
    out += ["", "Rows without a scheme name are the default (the stable scheme); `paper's scheme` rows are "
            "`solver.method.scheme = \"paper\"` at the same spacing. The errors are not always monotone in l0: the "
            "still-water figures are 1 s time averages of a field that moves at the particle scale, single runs "
            "of the drop and the parametric scene amplify tolerance-level differences (the paper's scheme "
            "amplifies round-off: two of its runs started 1e-14 l0 apart part by 0.8 mm in 5 s), and the free-decay "
            f"period moves with the numerics at l0 = 0.02 m{spread_text}, so a pick says what this table "
            "measured, not a converged trend. The two cost tables below are the current step: corrected "
            "operators, the density-radius operators on the leading `slots` of each ordered neighbour row "
            "(`all slots`: the same step reading all K; `XLA defaults ms`: the same step compiled by plain "
            "jax.jit, with XLA's YNNPACK fusions, which jaxmps/compile.py turns off; both timed in turn with "
            "the step in the same run). Absolute times on this shared machine move by up to a factor of two "
            "between hours, so compare within a table. term_cost.py calls its variants in turn, so that "
            "heave and sway, which add no work, read about 1.00 of the bare tank.", ""]
    if (RESULTS / "term_cost.md").is_file():
        out += ["", "What each optional term costs (`benchmarks/term_cost.py`, 2D tank, 848 particles):", "",
                "| variant | ms per step | / bare tank |", "|---|---|---|"]
        for r in table(RESULTS / "term_cost.md"):
            out.append(f"| {r['variant']} | {r['ms per step']} | {r['/ bare tank']} |")
    if (RESULTS / "step_cost.md").is_file():
        out += ["", "Cost per step against size (`benchmarks/step_cost.py`, still-water tank, float32, the default "
                "solver: `auto` picks the two-level preconditioner from 80 spacings of domain width on):", "",
                "| scene | particles (fluid / rows) | K / slots | ms per step | all slots ms | XLA defaults ms | "
                "us per particle-step | CG iterations | coarse cells |",
                "|---|---|---|---|---|---|---|---|---|"]
        for r in table(RESULTS / "step_cost.md"):
            out.append(f"| {r['scene']} | {r['particles (fluid / rows)']} | {r['K']} / {r['slots']} | {r['step ms']} | "
                       f"{r['all slots ms']} | {r.get('XLA defaults ms', '-')} | {r['us/particle-step']} | "
                       f"{r['CG iters']} | {r['coarse']} |")
    out += ["", END]
    return "\n".join(out)


def main():
    readme = ROOT / "docs" / "status.md"
    text = readme.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{readme} has no {START} ... {END} markers")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(head + section() + tail)
    print(f"{readme}: speed-accuracy section rewritten")


if __name__ == "__main__":
    main()
