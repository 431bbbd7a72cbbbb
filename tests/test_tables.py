"""The README's tables are printed from the summaries, so their arithmetic is pinned here."""

import json
import math

from irmarl.experiments import tables


def _dip(dips, depth=0.0, minimum_step=math.nan, recovered_step=math.nan, step_90=math.nan):
    return {"start": 2.0, "minimum": 2.0 - depth, "minimum_step": minimum_step, "dips": dips, "depth": depth,
            "recovered_step": recovered_step, "step_90": step_90}


def test_dip_summary_counts_seeds_and_spans_their_values():
    result = {"arms": {"a": {"dip": [_dip(True, 0.5, 3e5, 9e5), _dip(True, 0.9, 6e5), _dip(False, step_90=4e5)]}}}
    row = tables.dip_summary(result).splitlines()[2]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == ["a", "2/3", "0.50 - 0.90", "0.30 M - 0.60 M", "1/2, 0.90 M", "1/3, 0.40 M"]


def test_every_committed_summary_prints(tmp_path, capsys):
    summary = {"rows": {"1.5": {"theoretical_max": 3.125, "placebo_rate": 0.7, "arms": {
        "willis": {"return": {"mean": 3.0, "std": 0.1}, "taken_fraction": {"mean": 0.96, "std": 0.01},
                   "reputation_in_force": {"mean": 0.8, "std": 0.0}, "dip": [_dip(False, step_90=1e5)]}}}}}
    (tmp_path / "controls_summary.json").write_text(json.dumps(summary))
    assert tables.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| 1.5 | willis | 3.000 ± 0.100 | 0.960 |" in out and "| willis | 0/1 | - | - | - | 1/1, 0.10 M |" in out
    assert tables.main(["docs"]) == 0  # the README's own summaries


def test_finetune_table_reads_millimetres_and_rates():
    metric = lambda mean: {"mean": mean, "std": 0.0, "per_seed": [mean]}  # noqa: E731
    s = {"table": {"fine-tuned, strong": {"return": metric(3.0), "taken_fraction": metric(0.96),
                                          "move_miss_rate": metric(0.0125), "tracking_error_mean": metric(0.016),
                                          "tracking_error_p95": metric(0.059)}}}
    row = tables.finetune(s).splitlines()[2]
    assert row == "| fine-tuned, strong | 3.000 ± 0.000 | 0.960 ± 0.000 | 0.0125 ± 0.0000 | 16.0 / 59.0 |"
