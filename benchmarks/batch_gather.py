"""What limits a batched sweep on a CPU: the step's core operation, a neighbour gather and row
sum (the pressure matrix's product), for one member and for a batch of B members, in three forms.

    .venv/bin/python benchmarks/batch_gather.py [--sizes 848,3000] [--batch 8] [--repeats 7]

For each member size N (rows, K = 85 slots of neighbours within a few hundred indices, as the
2D scenes' ordered lists are): `one member` is the product of one member's arrays; `vmapped`
the same function under jax.vmap over B members (what a sweep batch compiles: a gather with a
batch dimension); `flattened` the B members' arrays as one array of B N rows with each member's
indices offset by its place, a plain gather, the cheapest layout a batch could have. Each is 100
products in one jitted `lax.scan`, medians of `repeats` calls after warm-up (block_until_ready),
all timed in turn; figures are microseconds per member-product. `working set` is one member's
weights and indices (K x 8 bytes a row). Writes benchmarks/results/batch_gather.md.
"""
from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxmps.compile import jit
from timing import paired  # benchmarks/timing.py: these scripts run from this folder

K, PRODUCTS = 85, 100


def product(x, index, weight):
    return jnp.sum(weight * (x[:, None] - x.at[index].get(mode="promise_in_bounds")), axis=1)


def looped(fn):
    def run(x, index, weight):
        return jax.lax.scan(lambda y, _: (y + 1e-6 * fn(y, index, weight), None), x, None, length=PRODUCTS)[0]
    return jit(run)


def flattened(x, index, weight):
    b, n = x.shape
    offset = (jnp.arange(b, dtype=index.dtype) * n)[:, None, None]
    g = x.reshape(-1).at[(index + offset).reshape(b * n, -1)].get(mode="promise_in_bounds").reshape(index.shape)
    return jnp.sum(weight * (x[..., None] - g), axis=-1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="848,3000,9000")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    b = args.batch
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        rng = np.random.default_rng(0)
        index = np.clip(np.arange(n)[:, None] + rng.integers(-n // 8 - 50, n // 8 + 50, (b, n, K)), 0, n - 1)
        index = jnp.asarray(np.sort(index, axis=-1).astype(np.int32))
        weight = jnp.asarray(rng.random((b, n, K)).astype(np.float32))
        x = jnp.asarray(rng.random((b, n)).astype(np.float32))
        one, vmapped, flat = looped(product), looped(jax.vmap(product)), looped(flattened)
        t = paired({"one": lambda: one(x[0], index[0], weight[0]), "vmapped": lambda: vmapped(x, index, weight),
                    "flat": lambda: flat(x, index, weight)}, args.repeats)
        us = {k: 1e6 * v / PRODUCTS for k, v in t.items()}
        rows.append((n, us["one"], us["vmapped"] / b, us["flat"] / b, n * K * 8 / 2**20))
        print(rows[-1], flush=True)
    lines = ["# A batch's gather on a CPU: one member, vmapped, flattened", "",
             f"Made by `.venv/bin/python benchmarks/batch_gather.py --sizes {args.sizes} --batch {b}` on "
             f"{platform.processor() or platform.machine()}, {jax.devices()[0].device_kind}, {jax.device_count()} device(s), "
             f"jax {jax.__version__}, Python {sys.version.split()[0]}; {PRODUCTS} products per call, medians of "
             f"{args.repeats} calls timed in turn.", "",
             f"| rows N | one member [us] | vmapped batch of {b} [us per member] | flattened batch of {b} [us per member] | "
             "one member's working set [MiB] | one member over vmapped |",
             "|---|---|---|---|---|---|"]
    for n, o, v, f, mib in rows:
        lines.append(f"| {n} | {o:.1f} | {v:.1f} | {f:.1f} | {mib:.2f} | {o / v:.2f} |")
    out = Path(__file__).parent / "results" / "batch_gather.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
