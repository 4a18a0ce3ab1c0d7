"""Host-side logging between epochs: metrics.csv, TensorBoard, a progress line.

Runs outside the compiled loop; one device-to-host transfer of a small dict of
scalars per epoch. Every row carries the population ``member`` and its label, so a
sweep's results stay attributable.
"""

from __future__ import annotations

import csv
import io
import math
import sys
import time
from pathlib import Path

import numpy as np


def replace_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically: a temporary file beside it, then a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


class RunLogger:
    def __init__(self, run_dir: Path, labels: list[str], total_steps: int,
                 tensorboard: bool = True, quiet: bool = False, append: bool = False):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.labels = labels
        self.total_steps = total_steps
        self.quiet = quiet
        self._csv_path = self.run_dir / "metrics.csv"
        self._fields: list[str] | None = None
        if append and self._csv_path.exists():
            with open(self._csv_path) as f:
                header = f.readline().strip()
            self._fields = header.split(",") if header else None
        elif self._csv_path.exists():
            self._csv_path.unlink()
        self._writers = []
        if tensorboard:
            try:
                from tensorboardX import SummaryWriter

                self._writers = [SummaryWriter(str(self.run_dir / "tb" / label)) for label in labels]
            except ImportError:  # tensorboardX is a declared dependency; stay usable without
                self._writers = []
        self._t0 = time.time()
        self._steps0: float | None = None

    def log(self, epoch: int, metrics: dict[str, np.ndarray], steps_per_s: float) -> None:
        """``metrics`` maps names to arrays with a leading member axis."""
        names = sorted(metrics)
        if self._fields is None:
            self._fields = ["epoch", "member", "label", "steps_per_s", *names]
            with open(self._csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self._fields)
        elif set(names) - set(self._fields):
            self._extend_columns(sorted(set(names) - set(self._fields)))
        with open(self._csv_path, "a", newline="") as f:
            w = csv.writer(f)
            for i, label in enumerate(self.labels):
                row = {"epoch": epoch, "member": i, "label": label, "steps_per_s": steps_per_s}
                row.update({k: float(np.asarray(metrics[k])[i]) for k in names})
                w.writerow([row.get(k, "") for k in self._fields])
        step = int(np.asarray(metrics["env_steps"])[0])
        for i, writer in enumerate(self._writers):
            for k in names:
                writer.add_scalar(k, float(np.asarray(metrics[k])[i]), step)
            writer.add_scalar("steps_per_s", steps_per_s, step)
        self._progress(step, metrics, steps_per_s)

    def _extend_columns(self, new: list[str]) -> None:
        """Add columns (e.g. evaluation metrics first logged at a later epoch).

        Earlier rows get empty cells there; the file is rewritten once per new column set,
        through a temporary file, so a kill mid-write keeps the old log whole.
        """
        with open(self._csv_path, newline="") as f:
            rows = list(csv.DictReader(f))
        self._fields = [*self._fields, *new]
        out = io.StringIO()
        w = csv.DictWriter(out, fieldnames=self._fields, restval="")
        w.writeheader()
        w.writerows(rows)
        replace_text(self._csv_path, out.getvalue())

    def _progress(self, step: int, metrics, steps_per_s: float) -> None:
        if self.quiet:
            return
        if self._steps0 is None:
            self._steps0, self._t0 = step, time.time()
        frac = min(1.0, step / max(1, self.total_steps))
        elapsed = time.time() - self._t0
        done = step - self._steps0
        eta = elapsed / done * (self.total_steps - step) if done > 0 else math.nan
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        succ = metrics.get("eval/success_any")
        succ_txt = f" eval success {np.mean(succ):.2f}" if succ is not None else ""
        eta_txt = f"{eta:6.0f}s" if math.isfinite(eta) else "     ?"
        line = (f"\r[{bar}] {step:>10,d}/{self.total_steps:,d} steps  {steps_per_s:9,.0f} steps/s"
                f"{succ_txt}  ETA {eta_txt}")
        # On a terminal the line redraws in place; in a log file each epoch gets its own.
        if sys.stderr.isatty():
            sys.stderr.write(line + ("\n" if frac >= 1.0 else ""))
        else:
            sys.stderr.write(line.lstrip("\r") + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        for w in self._writers:
            w.close()
