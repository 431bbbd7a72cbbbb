"""The experiments' figures, drawn from a spec's :class:`~irmarl.experiments.spec.Figure` and its summary.

Every figure's title carries the experiment, its world and regime, its seeds and budget; every band and
bar is labelled as the 95% interval of the mean over seeds.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from irmarl.experiments.analysis import BAR_LABEL, interval_errors, plot_curves
from irmarl.experiments.spec import Figure

TITLE_WIDTH = 90
"""Characters per title line: longer lines are wrapped, so a title stays inside a 7.5-inch figure."""
REFERENCE_LINES = {"return": (("theoretical max", "theoretical_max"), ("random policy", "random_return")),
                   "taken_fraction": (("random policy", "random_taken_fraction"),)}


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw(figure: Figure, groups: dict[str, list[Path]], summary: dict, path: Path, title: str) -> Path | None:
    """Draw ``figure`` from the run directories in ``groups`` (curves) or the summary's arms (points)."""
    heading = f"{figure.title}\n{title}" if figure.title else title
    heading = "\n".join(textwrap.fill(line, TITLE_WIDTH) for line in heading.split("\n"))  # stays inside the figure
    if figure.kind == "curves":
        labels = figure.arms or tuple(groups)
        present = {k: groups[k] for k in labels if k in groups and all((p / "metrics.csv").is_file() for p in groups[k])}
        if not present:
            return None  # the runs are gone (a merged summary): nothing to draw from
        refs = {name: summary[key] for name, key in REFERENCE_LINES.get(figure.metric, ()) if key in summary} \
            if figure.references else None
        return plot_curves(present, path, heading, key=figure.metric,
                           ylabel=figure.ylabel or f"{figure.metric.replace('_', ' ')}", refs=refs,
                           smooth=figure.smooth)
    if figure.kind == "points":
        return _points(figure, summary, path, heading)
    raise ValueError(f"figure kind: must be curves or points, got {figure.kind!r}")


def _points(figure: Figure, summary: dict, path: Path, title: str) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    count = len(figure.series)
    width = 0.6 / max(count, 1)
    for j, (name, arms) in enumerate(figure.series):
        blocks = [summary["arms"].get(a, {}).get(figure.metric) if a else None for a in arms]
        means, errors = interval_errors(blocks)
        xs = [i + (j - (count - 1) / 2) * width for i in range(len(arms))]
        ax.errorbar(xs, means, yerr=errors, marker="o", capsize=3, ls="none" if count > 1 else "-", label=name)
    ax.set_xticks(range(len(figure.xs)), list(figure.xs))
    ax.set_xlabel(figure.xlabel)
    ax.set_ylabel(figure.ylabel or figure.metric.replace("_", " "))
    for name, key in REFERENCE_LINES.get(figure.metric, ()) if figure.references else ():
        if key in summary:
            ax.axhline(summary[key], color="gray", ls=":", lw=1, label=name)
    ax.axhline(0, color="k", lw=0.4)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, title=BAR_LABEL, title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
