"""What a long run to a file shows and obeys: a progress bar in simulated seconds (`Progress`),
and SIGINT / SIGTERM handled between chunks (`Interrupts`), so nothing saved is lost."""
from __future__ import annotations

import signal
import sys


class StopAfterChunk(Exception):
    """Raised from `on_chunk` after a saved chunk when a stop was asked for (`Interrupts`)."""


class Progress:
    """One tqdm bar per run, in simulated seconds, updated per chunk with a rate figure."""

    def __init__(self, name, total_steps, dt, quiet, start_step=0, members=1):
        from tqdm.auto import tqdm  # an edge library, loaded when a bar is made; a widget in Jupyter
        self.dt, self.start, self.step, self.members = dt, start_step, start_step, members
        self.unit = "steps/s" if members == 1 else "member-steps/s"
        self.bar = tqdm(total=round(total_steps * dt, 6), initial=round(start_step * dt, 6), unit="s", disable=quiet,
                        desc=name, bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.3f}/{total:.3f} s "
                                              "[{elapsed}<{remaining}{postfix}]")

    def advance(self, step: int):
        elapsed = self.bar.format_dict["elapsed"]
        rate = self.members * (step - self.start) / elapsed if elapsed else 0.0
        self.bar.set_postfix_str(f"{rate:.0f} {self.unit}")
        self.bar.update(round((step - self.step) * self.dt, 6))
        self.step = step

    def close(self):
        self.bar.close()


class Interrupts:
    """SIGINT / SIGTERM while a run is inside: the first asks to stop after the running chunk
    (`check()` raises then, from `on_chunk`, after the chunk is saved), a second stops at once."""

    def __init__(self):
        self.count = 0

    def _handle(self, signum, frame):
        self.count += 1
        if self.count > 1:
            raise KeyboardInterrupt
        print(f"\njaxmps: {signal.Signals(signum).name}: stopping after this chunk (again to stop now)",
              file=sys.stderr)

    def check(self):
        if self.count:
            raise StopAfterChunk

    def __enter__(self):
        self._old = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


class FitProgress:
    """One tqdm bar over a fit's iterations, showing the loss and the current values."""

    def __init__(self, name, iterations):
        from tqdm.auto import tqdm
        self.bar = tqdm(total=iterations, desc=f"{name} fit", unit="it")

    def advance(self, values: dict, loss: float):
        shown = ", ".join(f"{n.rpartition('.')[2]}={v:.5g}" for n, v in values.items())
        self.bar.set_postfix_str(f"loss={loss:.3e}, {shown}")
        self.bar.update(1)

    def close(self):
        self.bar.close()
