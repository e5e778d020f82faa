"""The IOHprofiler export is what the ioh package's own logger writes for the same values, and iohinspector (a
reader of IOH data, not ours) reads it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hand_fit_env.cli import main

ioh = pytest.importorskip("ioh", reason="the [ioh] extra (part of [dev])")
iohinspector = pytest.importorskip("iohinspector", reason="the [ioh] extra (part of [dev])")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    pytest.importorskip("numba")
    root = tmp_path_factory.mktemp("ioh")
    assert main(["bench", "--methods", "psopf,pso", "--sequence", "fast-motion-noisy", "--seeds", "2", "--frames",
                 "2", "--evaluations-per-frame", "120", "--scale", "0.25", "--backend", "raycast", "--threads", "1",
                 "--no-plots", "--quiet", "--out", str(root / "bench")]) == 0
    assert main(["export", str(root / "bench"), "--out", str(root / "ioh"), "--quiet"]) == 0
    return root


def test_the_export_is_what_the_ioh_logger_writes_for_the_same_values(exported, tmp_path, monkeypatch):
    ours = exported / "ioh" / "pso"
    meta = json.loads(next(ours.glob("IOHprofiler_f1_*.json")).read_text())
    data = (ours / meta["scenarios"][0]["path"]).read_text()
    runs = [block.strip().splitlines() for block in data.split("evaluations raw_y") if block.strip()]
    first = np.array([[float(v) for v in line.split()] for line in runs[0]])
    # the same run through ioh's own logger: a function whose best so far is the recorded one at each evaluation
    evals = int(meta["scenarios"][0]["runs"][0]["evals"])
    values = [first[np.searchsorted(first[:, 0], e, side="right") - 1, 1] + (0 if e in first[:, 0] else 1.0)
              for e in range(1, evals + 1)]
    calls = iter(values)
    ioh.problem.wrap_real_problem(lambda x: next(calls), name=meta["function_name"],
                                  optimization_type=ioh.OptimizationType.MIN, lb=-1000, ub=1000)
    problem = ioh.get_problem(meta["function_name"], dimension=26, instance=0)
    monkeypatch.chdir(tmp_path)
    logger = ioh.logger.Analyzer(root=str(tmp_path), folder_name="theirs", algorithm_name="pso",
                                 algorithm_info="hand-fit bench")
    problem.attach_logger(logger)
    for _ in range(evals):
        problem(np.zeros(26))
    problem.reset()
    logger.close()
    theirs_meta_path = next((tmp_path / "theirs").glob("IOHprofiler_f*.json"))
    theirs = json.loads(theirs_meta_path.read_text())
    theirs_data = (theirs_meta_path.parent / theirs["scenarios"][0]["path"]).read_text()
    assert theirs_data.strip().splitlines() == ["evaluations raw_y", *runs[0]]  # line for line, digit for digit
    assert set(theirs) == set(meta) and theirs["attributes"] == meta["attributes"]
    assert theirs["maximization"] is meta["maximization"] is False and theirs["version"] == meta["version"]
    run, their_run = meta["scenarios"][0]["runs"][0], theirs["scenarios"][0]["runs"][0]
    assert set(run) == set(their_run) and run["evals"] == their_run["evals"]
    assert run["best"]["evals"] == their_run["best"]["evals"] and run["best"]["y"] == their_run["best"]["y"]


def test_iohinspector_reads_every_run_of_the_export(exported):
    manager = iohinspector.DataManager()
    for folder in sorted((exported / "ioh").iterdir()):
        manager.add_folder(str(folder))
    overview = manager.overview
    assert overview.height == 2 * 2 * 2  # methods x frames x seeds: one run each
    assert set(overview["algorithm_name"]) == {"psopf", "pso"} and set(overview["instance"]) == {0, 1}
    loaded = manager.load(monotonic=True)
    assert loaded.height > overview.height and (loaded["raw_y"] > 0).all()


def test_a_folder_without_jobs_is_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["export", str(tmp_path), "--out", str(tmp_path / "out")])
    assert exc.value.code == 2 and "not a bench folder" in capsys.readouterr().err
