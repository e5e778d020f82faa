"""Statistics of the bench summary against hand computations: t intervals, Wilcoxon, ranks, the leaderboard."""

import json
import math

import numpy as np
import pytest

from hand_fit_env.benchmarks import report
from hand_fit_env.benchmarks.jobs import BenchJob
from hand_fit_env.benchmarks.stats import (
    average_ranks,
    student_t_central,
    t_halfwidth,
    t_quantile,
    wilcoxon_signed_rank,
)
from hand_fit_env.model import HandModel
from hand_fit_env.results import TrackResult
from hand_fit_env.settings import EnvSettings


@pytest.mark.parametrize(("df", "expected"), [(1, 12.706), (2, 4.303), (3, 3.182), (4, 2.776), (5, 2.571),
                                              (9, 2.262), (10, 2.228), (30, 2.042)])
def test_t_quantiles_match_the_printed_table(df, expected):
    assert t_quantile(0.95, df) == pytest.approx(expected, abs=5e-4)


def test_t_distribution_closed_forms():
    assert student_t_central(0.0, 7) == 0.0
    assert student_t_central(1.0, 1) == pytest.approx(0.5, abs=1e-12)  # Cauchy: P(|T| <= 1) = 1/2
    assert student_t_central(1.0, 2) == pytest.approx(1 / math.sqrt(3), abs=1e-12)  # t / sqrt(2 + t^2)
    theta = math.atan(2.0 / math.sqrt(3))  # df 3: (2 / pi) (theta + sin(theta) cos(theta))
    assert student_t_central(2.0, 3) == pytest.approx(2 / math.pi * (theta + math.sin(theta) * math.cos(theta)), 1e-12)
    assert t_quantile(0.99, 4) == pytest.approx(4.604, abs=5e-4)
    with pytest.raises(ValueError, match="integer >= 1"):
        student_t_central(1.0, 0)
    with pytest.raises(ValueError, match=r"\(0, 1\)"):
        t_quantile(1.0, 3)


def test_t_halfwidth_by_hand():
    # values 1, 2, 3, 4, 5: mean 3, sample std sqrt(2.5), t(0.975, 4) = 2.7764
    assert t_halfwidth(np.array([1.0, 2, 3, 4, 5])) == pytest.approx(2.7764451 * math.sqrt(2.5) / math.sqrt(5), 1e-6)
    assert math.isnan(t_halfwidth(np.array([2.0])))
    assert math.isnan(t_halfwidth(np.array([1.0, np.nan])))
    assert t_halfwidth(np.array([4.0, 4.0, 4.0])) == 0.0


def test_average_ranks_share_ties():
    np.testing.assert_array_equal(average_ranks(np.array([3.0, 1.0, 3.0, 2.0])), [3.5, 1.0, 3.5, 2.0])
    np.testing.assert_array_equal(average_ranks(np.array([5.0, 5.0, 5.0])), [2.0, 2.0, 2.0])


def test_wilcoxon_exact_p_values_by_hand():
    # all five positive: W+ = 15, only 1 of 32 sign patterns reaches it, two-sided p = 2/32
    assert wilcoxon_signed_rank(np.array([1.0, 2, 3, 4, 5])) == (15.0, 0.0625, 5)
    # W+ = 2 + 4 + 5 + 6 = 17, i.e. W- = 4: 7 of 64 subsets of {1..6} sum to <= 4 -> p = 14/64
    assert wilcoxon_signed_rank(np.array([-1.0, 2, -3, 4, 5, 6])) == (17.0, 14 / 64, 6)
    # a zero is dropped; |d| ties 1,1 and 2,2 take ranks 1.5 and 3.5: W+ = 1.5 + 1.5 + 3.5 + 5 = 11.5.
    # Doubled ranks 3,3,7,7,10 (sum 30): patterns with W- doubled >= 7 ... enumerated by hand below
    w, p, n = wilcoxon_signed_rank(np.array([1.0, 1, 2, -2, 3, 0]))
    doubled = [3, 3, 7, 7, 10]
    sums = [sum(r for r, bit in zip(doubled, f"{k:05b}", strict=True) if bit == "1") for k in range(32)]
    observed = 23  # 2 * 11.5
    expected = min(1.0, 2 * min(sum(s <= observed for s in sums), sum(s >= observed for s in sums)) / 32)
    assert (w, n) == (11.5, 5) and p == pytest.approx(expected) and p == pytest.approx(0.375)
    assert wilcoxon_signed_rank(np.zeros(4)) == (0.0, 1.0, 0)
    with pytest.raises(ValueError, match="1-D"):
        wilcoxon_signed_rank(np.array([1.0, np.nan]))


# --- the summary's columns on a tiny table -------------------------------------------------------------------

MODEL = HandModel()
# per-seed mean joint errors (deg): each result has two frames whose errors average to these
TABLE = {
    ("seq-a", "psopf"): [2.0, 3.0, 4.0],
    ("seq-a", "ours"): [1.0, 2.5, 2.0],
    ("seq-a", "pf"): [5.0, 6.0, 8.0],
    ("seq-b", "psopf"): [1.0, 1.0, 1.0],
    ("seq-b", "ours"): [2.0, 2.0, 2.0],
    ("seq-b", "pf"): [1.0, 1.0, 1.0],
}


def _result(sequence, method, seed, mean_error):
    joint = np.array([mean_error - 0.5, mean_error + 0.5])
    return TrackResult(method=method, sequence=sequence, seed=seed, evaluations_per_frame=60,
                       dof_names=list(MODEL.dof_names), estimates=np.tile(MODEL.rest_pose, (2, 1)),
                       matching_error=np.array([0.5, 0.5 + seed]), joint_angle_error_deg=joint,
                       evaluations=np.array([60, 60]), wall_time_s=np.array([0.1, 0.1]))


@pytest.fixture(scope="module")
def tiny_rows():
    results = [(BenchJob(method, seed, 60, EnvSettings(sequence=sequence, backend="raycast")),
                _result(sequence, method, seed, value))
               for (sequence, method), values in TABLE.items() for seed, value in enumerate(values)]
    return report.summary_rows(results, ["psopf", "ours", "pf"], model=MODEL, reference="psopf")


def _row(rows, sequence, method):
    return next(r for r in rows if r["sequence"] == sequence and r["method"] == method)


def test_confidence_interval_of_the_mean_by_hand(tiny_rows):
    row = _row(tiny_rows, "seq-a", "psopf")  # 2, 3, 4: mean 3, sample std 1
    assert row["score_metric"] == "joint_angle_error_deg_mean"
    assert row["joint_angle_error_deg_mean"] == pytest.approx(3.0)
    assert row["joint_angle_error_deg_mean_ci95"] == pytest.approx(4.3026527 / math.sqrt(3), rel=1e-6)
    assert row["score"] == row["joint_angle_error_deg_mean"]
    assert row["score_ci95"] == row["joint_angle_error_deg_mean_ci95"]
    # mean E per seed: 0.5, 1.0, 1.5 -> mean 1, sample std 0.5
    assert row["matching_error_mean_ci95"] == pytest.approx(4.3026527 * 0.5 / math.sqrt(3), rel=1e-6)


def test_paired_comparison_with_the_reference_by_hand(tiny_rows):
    ours = _row(tiny_rows, "seq-a", "ours")  # differences -1, -0.5, -2: mean -7/6, better on all 3
    assert ours["reference"] == "psopf" and ours["vs_reference_seeds"] == 3
    assert ours["vs_reference_mean"] == pytest.approx(-7 / 6)
    sd = np.std([-1.0, -0.5, -2.0], ddof=1)
    assert ours["vs_reference_ci95"] == pytest.approx(4.3026527 * sd / math.sqrt(3), rel=1e-6)
    assert ours["vs_reference_p"] == pytest.approx(0.25)  # 3 of 3 negative: 2 * 1/8
    assert ours["vs_reference_better"] == 3
    same = _row(tiny_rows, "seq-b", "pf")  # identical to the reference: no non-zero difference
    assert same["vs_reference_mean"] == 0.0 and same["vs_reference_p"] == 1.0 and same["vs_reference_better"] == 0
    reference = _row(tiny_rows, "seq-a", "psopf")
    assert math.isnan(reference["vs_reference_mean"]) and math.isnan(reference["vs_reference_p"])


def test_leaderboard_ranks_by_hand(tiny_rows):
    board = report.leaderboard(tiny_rows)
    # seq-a: ours 1.83 < psopf 3 < pf 6.33 -> 1, 2, 3. seq-b: psopf = pf = 1 (ranks 1.5), ours 2 -> 3.
    by_method = {e["method"]: e for e in board}
    assert by_method["ours"]["rank:seq-a"] == 1 and by_method["ours"]["rank:seq-b"] == 3
    assert by_method["psopf"]["rank:seq-b"] == by_method["pf"]["rank:seq-b"] == 1.5
    assert by_method["psopf"]["mean_rank"] == pytest.approx(1.75)
    assert by_method["ours"]["mean_rank"] == pytest.approx(2.0)
    assert by_method["pf"]["mean_rank"] == pytest.approx(2.25)
    assert [e["method"] for e in board] == ["psopf", "ours", "pf"]
    assert by_method["ours"]["score:seq-a"] == pytest.approx(5.5 / 3)
    assert by_method["ours"]["sequences"] == 2


def test_markdown_shows_the_interval_comparison_and_leaderboard(tiny_rows):
    md = report.markdown(tiny_rows)
    ours = next(line for line in md.splitlines() if line.startswith("| seq-a | ours |"))
    cells = [c.strip() for c in ours.strip("|").split("|")]
    half = 4.3026527 * np.std([1.0, 2.5, 2.0], ddof=1) / math.sqrt(3)
    mean = 5.5 / 3
    assert cells[5] == f"{mean:.2f} [{max(mean - half, 0.0):.2f}, {mean + half:.2f}]"  # an error: from 0
    assert cells[9].startswith("-1.17 [") and cells[10] == "0.25" and cells[11] == "3/3"
    assert "Leaderboard at 60 evaluations/frame" in md
    board_lines = [line for line in md.splitlines() if line.startswith("| 1 | psopf |")]
    assert board_lines == ["| 1 | psopf | 1.75 | 2 (3.00) | 1.5 (1.00) |"]


def test_one_seed_shows_no_spread_or_interval():
    results = [(BenchJob("pso", 0, 60, EnvSettings(sequence="seq", backend="raycast")), _result("seq", "pso", 0, 2.0))]
    rows = report.summary_rows(results, ["pso"], model=MODEL, reference=None)
    line = report.markdown(rows).splitlines()[2]
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[5] == "2.00 [n/a]" and cells[6] == "0.50 ± n/a" and "0.00" not in cells[5]


def test_summary_json_holds_the_leaderboard(tiny_rows, tmp_path):
    report.write_summary(tmp_path, tiny_rows, {"methods": ["psopf", "ours", "pf"]})
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert [e["method"] for e in saved["leaderboard"]] == ["psopf", "ours", "pf"]
    assert saved["rows"][0]["vs_reference_mean"] is None  # NaN as null
    assert (tmp_path / "leaderboard.csv").read_text().splitlines()[0].startswith(
        "evaluations_per_frame,method,mean_rank,sequences,mean_score")


def test_an_error_interval_is_shown_from_zero_a_difference_s_is_not():
    assert report._ci(0.5, 2.0) == "0.50 [0.00, 2.50]"  # two seeds: t = 12.7 makes wide intervals
    assert report._ci(-0.5, 2.0, signed=True) == "-0.50 [-2.50, +1.50]"
    assert report._ci(3.0, 1.0) == "3.00 [2.00, 4.00]"


def test_a_summary_says_which_objective_it_ranks_on():
    from hand_fit_env.objective import ObjectiveWeights

    assert report.objective_label(ObjectiveWeights()) == "paper"
    assert report.objective_label(ObjectiveWeights(lambda_m=0.015)) == "variant: lambda_m=0.015 (paper 0.005)"
    assert report.objective_label(ObjectiveWeights(dropout_rim_px=2)) == "variant: dropout_rim_px=2 (paper 0)"
    jobs = [(BenchJob(m, 0, 60, EnvSettings(sequence="seq", backend="raycast", lambda_m=0.015)),
             _result("seq", m, 0, e)) for m, e in (("pso", 2.0), ("psopf", 1.0))]
    rows = report.summary_rows(jobs, ["pso", "psopf"], model=MODEL, reference="psopf")
    assert {r["objective"] for r in rows} == {"variant: lambda_m=0.015 (paper 0.005)"}
    assert "(objective: variant: lambda_m=0.015 (paper 0.005))" in report.leaderboard_markdown(rows)


def test_results_on_two_objectives_are_not_summarised_together():
    jobs = [(BenchJob("pso", 0, 60, EnvSettings(sequence="seq", backend="raycast", lambda_m=lm)),
             _result("seq", "pso", 0, 2.0)) for lm in (0.005, 0.015)]
    with pytest.raises(ValueError, match="different objectives"):
        report.summary_rows(jobs, ["pso"], model=MODEL)
