"""Reading finished runs back: final values, learning-curve shapes (the dip), tables and figures."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from irmarl.training.runs import METRICS, read_metrics

FINAL_WINDOW = 10  # iterations averaged for a run's "final" value
SMOOTH = 5  # iterations in the moving average that shapes are read from


def final_value(out: Path, key: str = "return", window: int = FINAL_WINDOW) -> float:
    """Mean of ``key`` over the last ``window`` iterations of a run (NaN rows skipped)."""
    rows = read_metrics(Path(out) / METRICS)
    values = [r[key] for r in rows[-window:] if not math.isnan(r.get(key, math.nan))]
    return float(np.mean(values)) if values else math.nan


def curve(out: Path, key: str = "return") -> tuple[np.ndarray, np.ndarray]:
    """(environment steps, values of ``key``) of a run, one entry per iteration."""
    rows = read_metrics(Path(out) / METRICS)
    return (np.array([r["global_step"] for r in rows]), np.array([r.get(key, math.nan) for r in rows]))


def smoothed(values: np.ndarray, width: int = SMOOTH) -> np.ndarray:
    """Trailing moving average (the first entries average what there is)."""
    values = np.nan_to_num(np.asarray(values, np.float64), nan=0.0)
    sums = np.cumsum(np.insert(values, 0, 0.0))
    lo = np.maximum(np.arange(1, len(values) + 1) - width, 0)
    return (sums[1:] - sums[lo]) / (np.arange(1, len(values) + 1) - lo)


def dip(out: Path, scale: float, key: str = "return", threshold: float = 0.05) -> dict[str, float | bool]:
    """Does the (smoothed) curve first decline, how deep, and when does it recover?

    ``start`` is the mean of the first ``SMOOTH`` iterations; the minimum is taken over the
    moving average *after* them (so the first iterations' noise is not read as a dip), and the run
    *dips* when that minimum falls more than ``threshold * scale`` below ``start`` (``scale``: the
    theoretical maximum). ``recovered_step`` is the first step after the minimum where the smoothed
    curve is back at ``start`` (NaN if never); ``step_90`` the first step at 90% of ``scale``.
    """
    steps, values = curve(out, key)
    s = smoothed(values)
    start = float(np.nanmean(values[:SMOOTH]))
    low = SMOOTH + int(np.argmin(s[SMOOTH:])) if len(s) > SMOOTH else int(np.argmin(s))
    depth = start - float(s[low])
    back = np.flatnonzero(s[low:] >= start)
    at_90 = np.flatnonzero(s >= 0.9 * scale)
    return {"start": start, "minimum": float(s[low]), "minimum_step": float(steps[low]),
            "depth": depth, "dips": bool(depth > threshold * scale),
            "recovered_step": float(steps[low + back[0]]) if back.size else math.nan,
            "step_90": float(steps[at_90[0]]) if at_90.size else math.nan}


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    values = np.asarray([v for v in values if not math.isnan(v)], np.float64)
    return (float(values.mean()), float(values.std())) if values.size else (math.nan, math.nan)


def plot_curves(groups: dict[str, list[Path]], path: Path, title: str, key: str = "return",
                ylabel: str = "mean episodic return per robot", refs: dict[str, float] | None = None,
                smooth: int = 1) -> Path:
    """Mean (line) and std across seeds (shaded) of ``key`` against environment steps, per label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for label, runs in groups.items():
        curves = [curve(r, key) for r in runs]
        length = min(len(c[0]) for c in curves)
        steps = curves[0][0][:length]
        values = np.array([smoothed(c[1][:length], smooth) if smooth > 1 else c[1][:length] for c in curves])
        mean, std = np.nanmean(values, 0), np.nanstd(values, 0)
        ax.plot(steps, mean, label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(steps, mean - std, mean + std, alpha=0.2)
    styles = iter([("green", "--"), ("gray", ":"), ("black", "-."), ("purple", ":")])
    for name, value in (refs or {}).items():
        colour, style = next(styles)
        ax.axhline(value, color=colour, ls=style, lw=1, label=name)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    def cell(v):
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)
