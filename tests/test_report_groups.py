"""Per-joint-group errors in the bench summary: HandModel.dof_groups, the group columns, the second table."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from helpers import job_file

import hand_fit_env
from hand_fit_env.benchmarks import report
from hand_fit_env.benchmarks.jobs import BenchJob
from hand_fit_env.cli import main
from hand_fit_env.model import HandModel
from hand_fit_env.sequences import make_sequence
from hand_fit_env.settings import EnvSettings

FINGERS = ("index", "middle", "ring", "little")
# written out by hand, independently of HandModel.dof_groups
EXPECTED = {
    "dip": [f"{f}_dip_flex" for f in FINGERS],
    "pip": [f"{f}_pip_flex" for f in FINGERS],
    "mcp_flex": [f"{f}_mcp_flex" for f in FINGERS],
    "mcp_abd": [f"{f}_mcp_abd" for f in FINGERS],
    "thumb": ["thumb_tm_flex", "thumb_tm_abd", "thumb_mcp_flex", "thumb_ip_flex"],
    "global_translation": ["global_tx", "global_ty", "global_tz"],
    "global_rotation": ["global_rx", "global_ry", "global_rz"],
}
COLUMNS = {"dip": "group_dip_deg", "pip": "group_pip_deg", "mcp_flex": "group_mcp_flex_deg",
           "mcp_abd": "group_mcp_abd_deg", "thumb": "group_thumb_deg",
           "global_translation": "group_global_translation_mm", "global_rotation": "group_global_rotation_deg"}
SMALL = ["--methods", "pso,psopf", "--seeds", "2", "--frames", "2", "--scale", "0.25", "--evaluations-per-frame",
         "60", "--backend", "raycast", "--threads", "1", "--no-plots", "--quiet"]


def test_the_bundled_hand_has_seven_disjoint_groups_covering_every_dof(hand):
    groups = hand.dof_groups()
    assert list(groups) == list(EXPECTED)  # in this order
    for name, indices in groups.items():
        assert indices.dtype == np.int64 and not indices.flags.writeable
        assert sorted(hand.dof_names[i] for i in indices) == sorted(EXPECTED[name]), name
        assert list(indices) == sorted(indices)  # pose order
    assert [len(v) for v in groups.values()] == [4, 4, 4, 4, 4, 3, 3]
    every = np.concatenate(list(groups.values()))
    assert len(every) == len(set(every.tolist())) == hand.dim == 26  # disjoint and covering
    assert set(groups["global_translation"]) == set(hand.translation_dofs)
    finger = np.concatenate([groups[g] for g in ("dip", "pip", "mcp_flex", "mcp_abd", "thumb")])
    assert sorted(finger) == sorted(hand.finger_dofs)  # the five finger groups are the joint-angle error's DOF
    assert list(report.group_columns(hand)) == list(COLUMNS.values())


def test_a_model_with_other_names_has_fewer_groups(tmp_path):
    path = tmp_path / "other.xml"
    path.write_text("""<mujoco><worldbody><body name="palm" pos="0 0 0.4">
      <joint name="global_tx" type="slide" axis="1 0 0" range="-0.1 0.1"/>
      <joint name="wrist_bend" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="sphere" size="0.01"/>
      <body name="f" pos="0 0 0.02"><joint name="index_pip_flex" type="hinge" axis="1 0 0" range="0 1.5"/>
        <geom type="sphere" size="0.01"/></body>
    </body></worldbody></mujoco>""")
    model = HandModel(path)
    groups = model.dof_groups()
    assert {k: v.tolist() for k, v in groups.items()} == {"pip": [2], "global_translation": [0]}
    assert list(report.group_columns(model)) == ["group_pip_deg", "group_global_translation_mm"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    out = tmp_path_factory.mktemp("groups")
    assert main(["bench", *SMALL, "--out", str(out)]) == 0
    return out


def test_group_errors_recomputed_from_the_saved_estimates_and_the_ground_truth(tiny_run, hand):
    rows = json.loads((tiny_run / "summary.json").read_text())["rows"]
    assert [r["method"] for r in rows] == ["pso", "psopf"]
    truth = make_sequence("paper-synthetic", HandModel()).ground_truth
    names = list(hand.dof_names)
    for row in rows:
        results = [hand_fit_env.TrackResult.load(job_file(tiny_run, f"paper-synthetic__{row['method']}__e60__seed{k}"))
                   for k in (0, 1)]
        for group, column in COLUMNS.items():
            columns = [names.index(n) for n in EXPECTED[group]]
            per_seed = []
            for r in results:
                estimates = r.estimates
                assert estimates.shape == (2, 26)
                per_frame = [np.mean([abs(estimates[t, j] - truth[t, j]) for j in columns]) for t in range(2)]
                per_seed.append(np.mean(per_frame))
            assert row[column] == pytest.approx(np.mean(per_seed), abs=1e-12), column
            assert row[f"{column}_spread"] == pytest.approx(np.std(per_seed), abs=1e-12), column
        # the five finger groups hold 4 DOF each: their mean is the joint-angle error's mean
        finger = [row[COLUMNS[g]] for g in ("dip", "pip", "mcp_flex", "mcp_abd", "thumb")]
        assert np.mean(finger) == pytest.approx(row["joint_angle_error_deg_mean"], abs=1e-12)

    with open(tiny_run / "summary.csv") as handle:
        csv_rows = list(csv.DictReader(handle))
    for column in COLUMNS.values():
        assert float(csv_rows[1][column]) == pytest.approx(rows[1][column], rel=1e-12)
        assert f"{column}_spread" in csv_rows[1]


def test_the_markdown_keeps_table_1_and_adds_the_group_table(tiny_run):
    md = (tiny_run / "summary.md").read_text()
    table_1, _, rest = md.partition("\n\n")
    lines = table_1.splitlines()
    assert lines[0].startswith("| sequence | method | backend | evaluations/frame | seeds | "
                               "joint error mean (deg) [95 % CI] |")
    assert len(lines) == 4 and lines[2].startswith("| paper-synthetic | pso | raycast | 60 | 2 | ")
    group_table = rest[rest.index("Per joint group"):].split("\n\nLeaderboard")[0]
    group_lines = [line for line in group_table.splitlines() if line.startswith("|")]
    assert group_lines[0] == ("| sequence | method | backend | evaluations/frame | seeds | DIP (deg) | PIP (deg) "
                              "| MCP flex (deg) | MCP abd (deg) | thumb (deg) | global transl. (mm) "
                              "| global rot. (deg) |")
    assert group_lines[1] == "| --- " * 12 + "|"
    assert len(group_lines) == 4
    json_rows = json.loads((tiny_run / "summary.json").read_text())["rows"]
    for line, row in zip(group_lines[2:], json_rows, strict=True):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[:5] == ["paper-synthetic", row["method"], "raycast", "60", "2"]
        assert cells[5] == f"{row['group_dip_deg']:.2f} ± {row['group_dip_deg_spread']:.2f}"
        translation = "group_global_translation_mm"
        assert cells[10] == f"{row[translation]:.2f} ± {row[f'{translation}_spread']:.2f}"


def _without_ground_truth(result):
    return hand_fit_env.TrackResult(result.method, "recording", result.seed, result.evaluations_per_frame,
                                  result.dof_names, result.estimates, result.matching_error, None,
                                  result.evaluations, None, result.params)


def test_results_without_ground_truth_give_nan_and_null(tiny_run, tmp_path, hand):
    loaded = hand_fit_env.TrackResult.load(job_file(tiny_run, "paper-synthetic__pso__e60__seed0"))
    result = _without_ground_truth(loaded)
    job = BenchJob("pso", 0, 60, EnvSettings(sequence="recording", backend="raycast"), frames=2)
    rows = report.summary_rows([(job, result)], ["pso"], ground_truth={"recording": None}, model=hand)
    assert all(math.isnan(rows[0][c]) and math.isnan(rows[0][f"{c}_spread"]) for c in COLUMNS.values())
    assert math.isnan(rows[0]["joint_angle_error_deg_mean"]) and rows[0]["matching_error_mean"] > 0
    default = report.summary_rows([(job, result)], ["pso"])[0]  # no mapping, bundled model: the same
    assert all(math.isnan(default[c]) for c in COLUMNS.values())
    report.write_summary(tmp_path, rows, {})
    saved = json.loads((tmp_path / "summary.json").read_text())["rows"][0]
    assert all(saved[c] is None and saved[f"{c}_spread"] is None for c in COLUMNS.values())
    md = (tmp_path / "summary.md").read_text()
    assert md.splitlines()[-1] == "| recording | pso | raycast | 60 | 1 | " + " | ".join(["-"] * 7) + " |"


def test_a_bench_on_a_recording_without_ground_truth_writes_nulls(tmp_path, hand):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    from hand_fit_env import Camera, DepthSequence
    from hand_fit_env.render import make_renderer
    from hand_fit_env.sequences import save_npz

    camera = Camera().scaled(0.25)
    with make_renderer(hand, camera, backend="raycast", threads=1) as renderer:
        depth = renderer.render(make_sequence("paper-synthetic", hand).ground_truth[:2])
    path = save_npz(DepthSequence(depth, camera), tmp_path / "rec.npz")  # no poses: no ground truth
    out = tmp_path / "out"
    assert main(["bench", "--methods", "pso", "--seeds", "1", "--evaluations-per-frame", "60", "--sequence",
                 str(path), "--backend", "raycast", "--threads", "1", "--out", str(out), "--quiet", "--no-plots"]) == 0
    row = json.loads((out / "summary.json").read_text())["rows"][0]
    assert row["joint_angle_error_deg_mean"] is None
    assert all(row[c] is None and row[f"{c}_spread"] is None for c in COLUMNS.values())
    assert row["matching_error_mean"] is not None
    assert "| - | - | - | - | - | - | - |" in (out / "summary.md").read_text()


def test_the_leaderboard_never_averages_degrees_with_matching_errors(tmp_path, hand):
    pytest.importorskip("numba", reason="the [raycast] extra is part of [dev]")
    from hand_fit_env import Camera, DepthSequence
    from hand_fit_env.render import make_renderer
    from hand_fit_env.sequences import save_npz

    camera = Camera().scaled(0.25)
    with make_renderer(hand, camera, backend="raycast", threads=1) as renderer:
        depth = renderer.render(make_sequence("paper-synthetic", hand).ground_truth[:2])
    path = save_npz(DepthSequence(depth, camera), tmp_path / "rec.npz")  # no ground truth
    out = tmp_path / "out"
    assert main(["bench", "--methods", "pso,psopf", "--seeds", "1", "--evaluations-per-frame", "60", "--frames", "2",
                 "--sequence", f"paper-synthetic,{path}", "--scale", "0.25", "--backend", "raycast", "--threads", "1",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    degrees = {r["method"]: r["joint_angle_error_deg_mean"] for r in summary["rows"]
               if r["sequence"] == "paper-synthetic"}
    for entry in summary["leaderboard"]:
        assert entry["sequences"] == 1 and entry["mean_score"] == pytest.approx(degrees[entry["method"]])
        assert entry[f"rank:{path}"] is None  # not ranked: it has no degrees to rank by
