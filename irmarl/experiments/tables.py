"""The README's result tables, printed from the experiments' summary JSON files (no number typed by hand).

    python -m irmarl.experiments.tables runs/            # every summary found under runs/
    python -m irmarl.experiments.tables docs/ --only controls freeriders
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from irmarl.experiments.analysis import markdown_table


def _pm(metric: dict | None, digits: int = 3) -> str:
    if not metric or metric.get("mean") is None or math.isnan(metric["mean"]):
        return "-"
    return f"{metric['mean']:.{digits}f} ± {metric['std']:.{digits}f}"


def _reached(value: float | None) -> bool:
    """A step a curve got to (the summaries write NaN or null for never)."""
    return value is not None and not math.isnan(value)


def _steps(value: float) -> str:
    return f"{value / 1e6:.2f} M" if _reached(value) else "never"


def fig2(s: dict) -> str:
    best = s["theoretical_max"]
    rows = [["theoretical max", f"{best:.3f}", "1", ""], ["random policy", f"{s['random_return']:.3f}",
                                                          f"{s['random_return'] / best:.3f}", ""]]
    for label in ("IR-PPO", "IPPO"):
        r = s[label]
        rows.append([label, _pm(r["return"]), f"{r['return']['mean'] / best:.3f}",
                     ", ".join(f"{v:.3f}" for v in r["fraction_of_max"])])
    return markdown_table(["final (last 10 iterations)", "return per robot", "fraction of max",
                           "per seed (fraction of max)"], rows)


CONTROLS_HEADER = ["c/b", "arm", "final return per robot", "fraction of max", "piles cleared", "reputation in force"]


def controls_rows(result: dict, ratio: str) -> list[list[str]]:
    best = result["theoretical_max"]
    rows = []
    for label, r in result["arms"].items():
        name = label + (f" (rate {result['placebo_rate']:g})" if label == "placebo" else "")
        rows.append([ratio, name, _pm(r["return"]), f"{r['return']['mean'] / best:.3f}", _pm(r["taken_fraction"]),
                     _pm(r["reputation_in_force"], 2)])
    return rows


def controls(s: dict) -> str:
    rows = []
    for ratio in ("1.5", "1", "0.5"):
        if ratio in s["rows"]:
            rows += controls_rows(s["rows"][ratio], ratio)
    return markdown_table(CONTROLS_HEADER, rows)


def dips(result: dict) -> str:
    rows = []
    for label, r in result["arms"].items():
        for seed, d in enumerate(r["dip"], start=1):
            rows.append([label, seed, f"{d['start']:.2f}", f"{d['minimum']:.2f}", _steps(d["minimum_step"]),
                         "yes" if d["dips"] else "no", f"{d['depth']:.2f}", _steps(d["recovered_step"]),
                         _steps(d["step_90"])])
    return markdown_table(["arm", "seed", "start", "minimum", "at", "dips", "depth", "back at start",
                           "90% of max"], rows)


def _span(values: list[float], fmt) -> str:
    values = [v for v in values if _reached(v)]
    if not values:
        return "-"
    low, high = min(values), max(values)
    return fmt(low) if low == high else f"{fmt(low)} - {fmt(high)}"


def dip_summary(result: dict) -> str:
    """One row per arm: how many seeds dip, how deep, where the bottom is, when they are back."""
    rows = []
    for label, r in result["arms"].items():
        seeds = r["dip"]
        dipped = [d for d in seeds if d["dips"]]
        back = [d["recovered_step"] for d in dipped if _reached(d["recovered_step"])]
        at_90 = [d["step_90"] for d in seeds if _reached(d["step_90"])]
        rows.append([label, f"{len(dipped)}/{len(seeds)}", _span([d["depth"] for d in dipped], "{:.2f}".format),
                     _span([d["minimum_step"] for d in dipped], _steps),
                     "-" if not dipped else f"{len(back)}/{len(dipped)}" + (f", {_span(back, _steps)}" if back else ""),
                     f"{len(at_90)}/{len(seeds)}" + (f", {_span(at_90, _steps)}" if at_90 else "")])
    return markdown_table(["arm", "seeds that dip", "depth", "bottom at", "back at start", "reach 90% of max"], rows)


def sparse(s: dict) -> str:
    return (f"random play clears {s['random_taken_fraction']:.3f} of the piles\n\n"
            + markdown_table(CONTROLS_HEADER, controls_rows(s, "1.5")))


def freeriders(s: dict) -> str:
    rows = []
    for label, r in s["table"].items():
        learner = r.get("learner_return", r["return"])
        rows.append([label, _pm(learner), _pm(r["taken_fraction"]), _pm(r.get("scripted_return")),
                     _pm(r.get("learner_reputation", r["reputation_in_force"]), 2), _pm(r.get("scripted_reputation"), 2)])
    return markdown_table(["arm, free-riders k", "learners' raw return", "piles cleared", "free-riders' return",
                           "learners' reputation", "free-riders' reputation"], rows)


def selfishness(s: dict) -> str:
    transforms = sorted({label.split(",")[0] for label in s["table"]}, key=["willis", "reputation",
                                                                          "reputation_linear"].index)
    rows = [[t, *[_pm(s["table"][f"{t}, s={v:g}"]["taken_fraction"], 2) for v in s["values"]]] for t in transforms]
    return (f"predicted threshold for constant sharing: s* = {s['predicted_threshold']:g}\n\n"
            + markdown_table(["piles cleared", *[f"s = {v:g}" for v in s["values"]]], rows))


def stag_hunt(s: dict) -> str:
    best = s["theoretical_max"]
    rows = [["random policy", f"{s['random_return']:.3f}", f"{s['random_return'] / best:.3f}", "", "", ""]]
    for label, r in s.items():
        if isinstance(r, dict) and "return" in r and "run_dirs" in r:
            rows.append([label, _pm(r["return"]), f"{r['return']['mean'] / best:.3f}",
                         _pm(r.get("stag_hunters_per_episode"), 2), _pm(r.get("hares_per_episode"), 2),
                         _pm(r.get("episode_length"), 1)])
    return (f"theoretical max {best:.3f} per robot\n\n"
            + markdown_table(["arm", "final return per robot", "fraction of max", "stag hunters / episode",
                              "hares / episode", "episode length"], rows))


def phase(s: dict) -> str:
    rows = [[label, *[_pm(s["table"][f"{label}, c/b={r:g}"]["taken_fraction"], 3) for r in s["ratios"]]]
            for label in ("IPPO", "IR-PPO")]
    rows.append(["random", f"{s['random_taken_fraction']:.3f}", *[""] * (len(s["ratios"]) - 1)])
    return markdown_table(["c / b", *[f"{r:g}" for r in s["ratios"]]], rows)


def scale(s: dict) -> str:
    rows = []
    for label in ("IR-PPO", "IPPO"):
        rows.append([label, *[_pm(s["table"][f"{label}, N={n}"]["taken_fraction"]) for n in s["ns"]]])
        rows.append([f"{label}: change over the last quarter", *[
            f"{s['last_quarter_change'][f'{label}, N={n}']['mean']:+.3f}" for n in s["ns"]]])
    rows.append(["random", *[f"{s['random_taken_fraction'][f'N={n}']:.3f}" for n in s["ns"]]])
    return markdown_table(["piles cleared", *[f"N = {n}" for n in s["ns"]]], rows)


def finetune(s: dict) -> str:
    rows = []
    for label, r in s["table"].items():
        rows.append([label, _pm(r["return"]), _pm(r["taken_fraction"]), _pm(r["move_miss_rate"], 4),
                     f"{r['tracking_error_mean']['mean'] * 1e3:.1f} / {r['tracking_error_p95']['mean'] * 1e3:.1f}"])
    return markdown_table(["policy, physics world", "return per robot", "piles taken", "moves that miss their cell",
                           "tracking error mean / p95 (mm)"], rows)


PRINTERS = {"fig2": fig2, "controls": controls, "sparse": sparse, "freeriders": freeriders,
            "selfishness": selfishness, "ssh": stag_hunt, "ssh_dilemma": stag_hunt, "phase": phase, "scale": scale,
            "finetune": finetune}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m irmarl.experiments.tables", description=__doc__.split("\n")[0])
    parser.add_argument("root", help="a folder holding <name>_summary.json files (searched recursively)")
    parser.add_argument("--only", nargs="+", default=None, choices=sorted(PRINTERS))
    parser.add_argument("--per_seed", action="store_true", help="the dip table seed by seed")
    a = parser.parse_args(argv)
    for name, printer in PRINTERS.items():
        if a.only and name not in a.only:
            continue
        for path in sorted(Path(a.root).rglob(f"{name}_summary.json")):
            summary = json.loads(path.read_text())
            print(f"### {name} ({path})\n\n{printer(summary)}\n")
            if name in ("controls", "sparse"):
                result = summary["rows"]["1.5"] if name == "controls" else summary
                table = dips(result) if a.per_seed else dip_summary(result)
                print(f"#### {name}: does the return dip first? (5-iteration moving average)\n\n{table}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
