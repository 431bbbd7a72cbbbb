"""The results tables are printed from the summaries, so their arithmetic and their refresh are pinned here."""

import json
import math
from pathlib import Path

import pytest

from irmarl.experiments import tables
from irmarl.experiments.stats import compare, metric_block


def _dip(dips, depth=0.0, minimum_step=math.nan, recovered_step=math.nan, step_90=math.nan):
    return {"start": 2.0, "minimum": 2.0 - depth, "minimum_step": minimum_step, "dips": dips, "depth": depth,
            "recovered_step": recovered_step, "step_90": step_90}


def test_dip_summary_counts_seeds_and_spans_their_values():
    result = {"arms": {"a": {"dip": [_dip(True, 0.5, 3e5, 9e5), _dip(True, 0.9, 6e5), _dip(False, step_90=4e5)]}}}
    row = tables.dip_summary(result).splitlines()[2]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == ["a", "2/3", "0.50 - 0.90", "0.30 M - 0.60 M", "1/2, 0.90 M", "1/3, 0.40 M"]


def _arm(ret, piles, rep, late):
    return {"return": metric_block(ret), "taken_fraction": metric_block(piles), "reputation_in_force": metric_block(rep),
            "late_change": {"taken_fraction": metric_block(late), "return": metric_block(late)},
            "dip": [_dip(False, step_90=1e5)] * len(ret), "overrides": []}


def test_controls_print_intervals_comparisons_and_flatness(tmp_path, capsys):
    arms = {"willis": _arm([3.0, 3.1, 3.2], [0.96, 0.97, 0.98], [0.8, 0.8, 0.8], [0.001, -0.001, 0.0]),
            "reputation": _arm([2.9, 2.95, 3.0], [0.93, 0.94, 0.95], [0.7, 0.7, 0.7], [0.05, 0.04, 0.06])}
    summary = {"experiment": "controls", "theoretical_max": 3.125, "random_return": 2.0, "random_taken_fraction": 0.7,
               "placebo_rates": {"1.5": 0.7}, "arms": arms,
               "comparisons": [compare(arms["willis"]["return"]["per_seed"], arms["reputation"]["return"]["per_seed"],
                                       names=("willis", "reputation"), metric="return").as_dict()]}
    (tmp_path / "controls_summary.json").write_text(json.dumps(summary))
    assert tables.main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    # 3.0, 3.1, 3.2: mean 3.1, sd 0.1, t(0.975, 2) = 4.303: half width 0.248
    assert "| 1.5 | willis | 3.100 [2.852, 3.348] | 0.992 | 0.970 [0.945, 0.995] |" in out
    assert "0.000 [-0.002, 0.002] flat |" in out  # its late change lies within +-0.02
    assert "| reputation |" in out and "0.050 [0.025, 0.075] |" in out  # still rising: not flat
    assert "| 1.5 | willis | reputation | return | 3 / 3 | +0.150 [" in out and "not resolved at n = 3 + 3" in out
    assert "<!-- table: controls_dips -->" in out


def test_refresh_replaces_marked_blocks_and_refuses_unknown_ones():
    text = "intro\n<!-- table: a -->\nold\n<!-- /table -->\nmiddle\n<!-- table: b -->\nx\n<!-- /table -->\n"
    assert tables.refresh(text, {"a": "| new |", "b": "| B |"}) == \
        "intro\n<!-- table: a -->\n| new |\n<!-- /table -->\nmiddle\n<!-- table: b -->\n| B |\n<!-- /table -->\n"
    with pytest.raises(KeyError, match="'a'"):
        tables.refresh(text, {"b": "| B |"})


def test_refresh_fills_an_empty_block_and_keeps_what_follows_it():
    text = "<!-- table: a -->\n<!-- /table -->\nprose\n<!-- table: b -->\nx\n<!-- /table -->\n"
    assert tables.refresh(text, {"a": "| A |", "b": "| B |"}) == \
        "<!-- table: a -->\n| A |\n<!-- /table -->\nprose\n<!-- table: b -->\n| B |\n<!-- /table -->\n"


def test_every_committed_summary_prints():
    printed = tables.render(Path("docs"))
    assert {"fig2", "controls", "sparse", "freeriders", "selfishness", "ssh_dilemma", "phase", "scale",
            "finetune"} <= set(printed)



def _walk(value, key=""):
    """(key, value) of every leaf and every late_change block of a summary."""
    if isinstance(value, dict):
        for k, v in value.items():
            if k == "late_change":
                yield k, v
            yield from _walk(v, k)
    elif isinstance(value, list):
        for v in value:
            yield from _walk(v, key)
    else:
        yield key, value


def test_committed_summaries_hold_relative_run_paths_and_one_late_change_per_arm():
    """Results can be moved and re-analysed (no machine paths), and no two arms share one late-change
    block (a migration once gave every arm the same three values)."""
    for path in sorted(Path("docs").glob("*_summary.json")):
        leaves = list(_walk(json.loads(path.read_text())))
        assert not [v for _, v in leaves if isinstance(v, str) and v.startswith("/")], path.name
        late = [json.dumps(v, sort_keys=True) for k, v in leaves if k == "late_change"
                and any(b.get("n") for b in v.values() if isinstance(b, dict))]
        assert len(late) == len(set(late)), f"{path.name}: arms share a late-change block"

@pytest.mark.parametrize("page", ["README.md", "docs/results.md"])
def test_the_results_pages_show_what_the_summaries_print(page):
    """Every table block in the README and the results page is what `tables docs` prints today."""
    text = Path(page).read_text()
    assert tables.refresh(text, tables.render(Path("docs"))) == text, \
        f"{page} is stale: run python -m irmarl.experiments.tables docs --write {page}"


def test_finetune_table_reads_millimetres_and_rates():
    metric = lambda mean: metric_block([mean, mean])  # noqa: E731
    s = {"table": {"fine-tuned, strong": {"return": metric(3.0), "taken_fraction": metric(0.96),
                                          "move_miss_rate": metric(0.0125), "tracking_error_mean": metric(0.016),
                                          "tracking_error_p95": metric(0.059)}}, "comparisons": []}
    row = tables.finetune(s)["finetune"].splitlines()[2]
    assert row == ("| fine-tuned, strong | 3.000 [3.000, 3.000] | 0.960 [0.960, 0.960] | 0.0125 [0.0125, 0.0125] "
                   "| 16.0 / 59.0 |")


def test_an_arm_on_its_own_budget_says_so_in_its_row():
    summary = json.loads(Path("docs/targeted_summary.json").read_text())
    own = {"seeds": 3, "total_steps": 32_000, "workers": 1, "quick": False, "steps_per_run": 32_000}
    summary["arms"]["willis"]["budget"] = own
    table = tables.targeted(summary)["targeted"]
    assert "| willis (3 seeds x 0.032 M) |" in table
    assert "| reputation, threshold |" in table  # on the summary's budget: no label


def test_reciprocity_windows_and_headline_read_the_screen_as_it_stopped():
    """A screen's budget is where it stopped (2 M of a 5 M schedule), and its standing windows print per arm."""
    window = {k: metric_block([v, v]) for k, v in (("learner_help_rate", 0.1), ("learner_good_share", 0.25),
                                                   ("received_premium", 1.3), ("discriminator_helps", 1.5))}
    arm = {"learner_help_rate": metric_block([0.06, 0.08]), "standing_over_training": {"0-0.1 M": window},
           "budget": {"stopped_at": [2_000_000, 2_000_000]}, "late_change": {"taken_fraction": metric_block([0.05, -0.1])}}
    s = {"experiment": "reciprocity_screen", "arms": {"d=1, b/c=10, real": arm}, "comparisons": [],
         "budget": {"seeds": 2, "steps_per_run": 5_000_000, "stop_at": 2_000_000}}
    rows = tables.reciprocity(s)["reciprocity_screen_windows"].splitlines()
    assert rows[2] == ("| d=1, b/c=10, real | 0-0.1 M | 0.100 [0.100, 0.100] | 0.250 [0.250, 0.250] "
                       "| 1.300 [1.300, 1.300] | 1.500 [1.500, 1.500] |")
    assert tables.reciprocity(s)["reciprocity_screen"].splitlines()[2].endswith("| 2 M, not flat |")  # no until-flat
    line = tables.headline({"reciprocity_screen": s}).splitlines()[2]
    assert "| 2 seeds x 2 M |" in line and "d=1: b/c=10 0.070 [" in line
