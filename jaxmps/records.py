"""Probe records as they come from a lab: on their own clock, sampled at any times (irregular
allowed), with gaps, one column per probe; read from a CSV, a jaxmps run file or arrays.

A missing sample is NaN (an empty cell, `nan` or `NA` in a CSV): that probe has no value at that
time, and the fit leaves it out. Errors name the file, the line (or row) and the column at fault."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import NamedTuple

import h5py
import numpy as np

MISSING = ("", "nan", "na", "n/a", "null")  # cells read as a missing sample (case-insensitive)


class ProbeData(NamedTuple):
    """Measured probe records on one time axis (the record's clock, s)."""

    time: np.ndarray  # (T,) s, strictly increasing
    values: dict  # probe name -> (T,), NaN where that probe has no sample
    source: str = "arrays"

    def window(self, lo: float, hi: float) -> "ProbeData":
        keep = (self.time >= lo) & (self.time <= hi)
        return ProbeData(self.time[keep], {k: v[keep] for k, v in self.values.items()}, self.source)


def data_from_arrays(time, values: dict, source: str = "arrays") -> ProbeData:
    t = np.asarray(time, float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"data: time must be a 1-D array of >= 2 values (got shape {t.shape}) in {source}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"data: time at row {bad[0]} is {t[bad[0]]} in {source}: times must be finite")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = back[0] + 1
        raise ValueError(f"data: time at row {i} ({t[i]:g} s) is not after row {i - 1} ({t[i - 1]:g} s) in {source}: "
                         "times must be strictly increasing (any spacing)")
    if not values:
        raise ValueError(f"data: no probe records in {source}")
    out = {}
    for name, v in values.items():
        v = np.asarray(v, float)
        if v.shape != t.shape:
            raise ValueError(f"data: probe {name!r} has shape {v.shape}, the time axis {t.shape} in {source}")
        inf = np.flatnonzero(np.isinf(v))
        if inf.size:
            raise ValueError(f"data: probe {name!r} is {v[inf[0]]} at row {inf[0]} (t = {t[inf[0]]:g} s) in {source}")
        if np.isfinite(v).sum() < 2:
            raise ValueError(f"data: probe {name!r} has {int(np.isfinite(v).sum())} samples in {source}; it needs "
                             "at least 2")
        out[name] = v
    return ProbeData(t, out, source)


def load_data(path, probe: str | None = None) -> ProbeData:
    """Probe records from a file: a CSV whose first column is t (s) and whose other columns are
    probes (header names; a single column named `eta` or unnamed takes the name `probe`), '#'
    lines skipped, empty cells missing; or a run file (run.h5: /probes/time and /probes/<name>;
    `probe` picks one)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"data: {str(path)!r} is not a file")
    if path.suffix in (".h5", ".hdf5"):
        with h5py.File(path, "r") as f:
            if "probes" not in f or "time" not in f["probes"]:
                raise ValueError(f"data: {path} has no /probes/time: it is not a jaxmps run file")
            names = [n for n in f["probes"] if n != "time"]
            if probe is not None:
                if probe not in names:
                    raise ValueError(f"data: probe {probe!r} is not in {path}; it holds {', '.join(names)}")
                names = [probe]
            return data_from_arrays(f["probes/time"][:], {n: f["probes"][n][:] for n in names}, str(path))
    header, table = _read_csv(path)
    names = header[1:] if header else ["eta"] * (table.shape[1] - 1)
    if len(names) == 1 and names[0] in ("eta", ""):
        if probe is None:
            raise ValueError(f"data: {path} has one unnamed (eta) column: say which probe it is (probe=NAME, "
                             "or name the column in the header)")
        names = [probe]
    values = {n: table[:, i + 1] for i, n in enumerate(names)}
    if probe is not None and len(names) > 1:
        if probe not in values:
            raise ValueError(f"data: probe {probe!r} is not a column of {path}; columns: {', '.join(names)}")
        values = {probe: values[probe]}
    return data_from_arrays(table[:, 0], values, str(path))


def _read_csv(path: Path):
    """(header or None, (rows, columns) float table with NaN for missing cells); each error names
    the line and the column."""
    lines = [(i + 1, line) for i, line in enumerate(path.read_text().splitlines())
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"data: {path} holds no rows")
    rows = [(number, [c.strip() for c in cells]) for (number, _), cells
            in zip(lines, csv.reader(line for _, line in lines))]
    header = None
    first = rows[0][1]
    if any(_number(c) is None for c in first):
        header, rows = first, rows[1:]
    width = len(header) if header else len(first)
    if width < 2:
        raise ValueError(f"data: {path} must have a time column and at least one probe column")
    names = header or ["t"] + [f"column {j + 1}" for j in range(1, width)]
    table = np.empty((len(rows), width))
    for r, (number, cells) in enumerate(rows):
        if len(cells) != width:
            raise ValueError(f"data: {path} line {number} has {len(cells)} cells where the "
                             f"{'header has' if header else 'first row has'} {width}")
        for j, cell in enumerate(cells):
            value = _number(cell)
            if value is None:
                raise ValueError(f"data: {path} line {number}, column {names[j]!r}: {cell!r} is not a number "
                                 "(an empty cell or nan is a missing sample)")
            if j == 0 and np.isnan(value):
                raise ValueError(f"data: {path} line {number}: the time cell is empty; every row needs its time")
            table[r, j] = value
    if not len(rows):
        raise ValueError(f"data: {path} holds a header and no rows")
    return header, table


def _number(cell: str):
    if cell.lower() in MISSING:
        return float("nan")
    try:
        return float(cell)
    except ValueError:
        return None
