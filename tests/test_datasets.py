"""NYU, ICVL and MSRA 2015 read from files written in exactly their layouts (hand_fit_env.sequences.datasets.
conventions cites each detail): depth as written, keypoints in our camera frame equal to those that drew the
frame, 0 mm for the true pose, damaged files refused by name, frame ranges, the field's crop."""

from __future__ import annotations

import struct

import cv2
import gymnasium as gym
import numpy as np
import pytest

from hand_fit_env.sequences import SequenceFileError, make_sequence
from hand_fit_env.sequences.datasets import load_dataset, parse_dataset_name
from hand_fit_env.sequences.datasets.conventions import ICVL, MSRA, NYU, JointConvention

scipy_io = pytest.importorskip("scipy.io", reason="NYU's annotations are a .mat file: the [datasets] extra")
FRAMES = 3


def dataset_joints(convention: JointConvention, ours: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """``(T, J, 3)`` joints of ``convention`` in our camera frame: the matched ones from our keypoints
    ``(T, 21, 3)``, the others 15 mm beside our wrist (any point will do: they are not scored)."""
    index = {n: i for i, n in enumerate(names)}
    joints = np.repeat(ours[:, [index["wrist"]]] + [15.0, 0.0, 0.0], len(convention.names), axis=1)
    for j, name in enumerate(convention.names):
        if name in convention.ours:
            joints[:, j] = ours[:, index[convention.ours[name]]]
    return joints


@pytest.fixture(scope="module")
def truth(hand, paper_frames):
    poses = paper_frames[1][:FRAMES]
    return poses, hand.keypoints(poses), hand.keypoint_names


def depth_frames(shape: tuple[int, int], seed: int) -> np.ndarray:
    """Whole-mm depth as a camera gives it: a far wall with a little noise, a near blob, a band of no data."""
    rng = np.random.default_rng(seed)
    height, width = shape
    frames = (1500 + rng.integers(-3, 4, size=(FRAMES, *shape))).astype(np.uint16)
    rows, columns = np.mgrid[:height, :width]
    for t in range(FRAMES):
        blob = (rows - height // 2) ** 2 + (columns - width // 2 - 5 * t) ** 2 < (height // 5) ** 2
        frames[t][blob] = 600 + t
    frames[:, : height // 8] = 0
    return frames


def write_nyu(folder, joints_ours: np.ndarray, frames: np.ndarray, kinects: int = 3) -> None:
    """joint_data.mat (joint_names, joint_uvd, joint_xyz: kinects x T x 36 x 3, y up) and depth_k_t.png
    (RGB, depth = (G << 8) | B) as NYU's test folder holds them."""
    folder.mkdir()
    xyz = np.stack([joints_ours + [100.0 * k, 0.0, 0.0] for k in range(kinects)]) * [1.0, -1.0, 1.0]
    uvd = np.concatenate([NYU.camera.project(xyz * [1.0, -1.0, 1.0]), xyz[..., 2:]], axis=-1)
    names = np.empty((1, len(NYU.names)), dtype=object)
    names[0, :] = NYU.names
    scipy_io.savemat(folder / "joint_data.mat", {"joint_names": names, "joint_uvd": uvd, "joint_xyz": xyz})
    for k in range(1, kinects + 1):
        for t, frame in enumerate(frames):
            bgr = np.zeros((*frame.shape, 3), np.uint8)
            bgr[..., 0], bgr[..., 1] = frame & 0xFF, frame >> 8
            assert cv2.imwrite(str(folder / f"depth_{k}_{t + 1:07d}.png"), bgr)
            assert cv2.imwrite(str(folder / f"rgb_{k}_{t + 1:07d}.png"), bgr[..., ::-1])  # beside, never read


def write_icvl(root, joints_ours: np.ndarray, frames: np.ndarray) -> object:
    """Testing/test_seq_1.txt (a PNG path and u v d per joint per line) and Testing/Depth/test_seq_1/*.png."""
    (root / "Testing" / "Depth" / "test_seq_1").mkdir(parents=True)
    uv = ICVL.camera.project(joints_ours)
    lines = []
    for t, frame in enumerate(frames):
        name = f"test_seq_1/image_{t:04d}.png"
        assert cv2.imwrite(str(root / "Testing" / "Depth" / name), frame)
        values = np.column_stack([uv[t], joints_ours[t, :, 2]]).ravel()
        lines.append(name + " " + " ".join(repr(float(v)) for v in values))
    labels = root / "Testing" / "test_seq_1.txt"
    labels.write_text("\n".join(lines) + "\n")
    return labels


def msra_bin(frame: np.ndarray, box: tuple[int, int, int, int]) -> bytes:
    left, top, right, bottom = box
    header = struct.pack("<6i", frame.shape[1], frame.shape[0], left, top, right, bottom)
    return header + frame[top:bottom, left:right].astype("<f4").tobytes()


def write_msra(root, joints_ours: np.ndarray, frames: np.ndarray) -> object:
    """P0/5/joint.txt (the count, then 63 numbers a line: y up, z negative) and P0/5/00000t_depth.bin."""
    folder = root / "P0" / "5"
    folder.mkdir(parents=True)
    stored = joints_ours * [1.0, -1.0, -1.0]
    (folder / "joint.txt").write_text(f"{FRAMES}\n" + "".join(
        " ".join(repr(float(v)) for v in stored[t].ravel()) + "\n" for t in range(FRAMES)))
    for t, frame in enumerate(frames):
        (folder / f"{t:06d}_depth.bin").write_bytes(msra_bin(frame, (40, 30, 200, 190)))
    return folder


@pytest.fixture(scope="module")
def datasets(truth, tmp_path_factory):
    poses, ours, names = truth
    root = tmp_path_factory.mktemp("datasets")
    nyu_frames = depth_frames((480, 640), 0)
    write_nyu(root / "nyu", dataset_joints(NYU, ours, names), nyu_frames)
    icvl_frames = depth_frames((240, 320), 1)
    labels = write_icvl(root / "icvl", dataset_joints(ICVL, ours, names), icvl_frames)
    msra_frames = depth_frames((240, 320), 2).astype(np.float32) + 0.25
    msra_in_box = np.zeros_like(msra_frames)
    msra_in_box[:, 30:190, 40:200] = msra_frames[:, 30:190, 40:200]
    msra = write_msra(root / "msra", dataset_joints(MSRA, ours, names), msra_frames)
    return {"nyu": (f"nyu:{root / 'nyu'}", nyu_frames), "icvl": (f"icvl:{labels}", icvl_frames),
            "msra": (f"msra:{msra}", msra_in_box)}


@pytest.mark.parametrize("dataset", ["nyu", "icvl", "msra"])
def test_a_dataset_reads_back_its_depth_and_the_keypoints_that_drew_it(dataset, datasets, truth, hand):
    name, frames = datasets[dataset]
    sequence = make_sequence(name, hand)
    assert sequence.lazy and len(sequence) == FRAMES and sequence.camera.shape == frames.shape[1:]
    for t in range(FRAMES):
        np.testing.assert_array_equal(sequence.observed_depth(t), frames[t].astype(np.float32))
    poses, ours, names = truth
    index = [names.index(n) for n in sequence.keypoint_names]
    np.testing.assert_allclose(sequence.keypoints, ours[:, index], atol=1e-6)  # mm, after each axis convention
    convention = {"nyu": NYU, "icvl": ICVL, "msra": MSRA}[dataset]
    assert set(sequence.keypoint_names) == set(convention.ours.values())
    assert sequence.dataset_joints.shape == (FRAMES, len(convention.names), 3)


@pytest.mark.parametrize("dataset", ["nyu", "icvl", "msra"])
def test_the_true_pose_scores_0_mm_on_every_matched_joint(dataset, datasets, truth):
    poses = truth[0]
    env = gym.make("HandFit-v0", sequence=datasets[dataset][0], backend="raycast", threads=1)
    try:
        for t in range(FRAMES):
            assert env.unwrapped.keypoint_errors_mm(poses[t], t).max() < 1e-6
    finally:
        env.close()


def test_nyu_reads_the_kinect_asked_for_and_a_frame_range(datasets, truth, hand):
    name = datasets["nyu"][0]
    second = make_sequence(f"{name}[1:,kinect=2]", hand)
    first = make_sequence(name, hand)
    assert len(second) == FRAMES - 1 and second.files[0].endswith("depth_2_0000002.png")
    np.testing.assert_allclose(second.keypoints, first.keypoints[1:] + [100.0, 0.0, 0.0], atol=1e-9)
    assert second.name.endswith("[1:,kinect=2]")


def test_the_field_s_crop_keeps_the_cube_around_the_annotated_centre(datasets, hand):
    name, frames = datasets["msra"]
    sequence, cropped = make_sequence(name, hand), make_sequence(f"{name}[crop=120]", hand)
    centre = sequence.dataset_joints[0, MSRA.indices(["middle_mcp"])[0]]
    kept = cropped.observed_depth(0) > 0
    assert 0 < kept.sum() < (sequence.observed_depth(0) > 0).sum()
    depth = sequence.observed_depth(0)
    assert np.all(np.abs(depth[kept] - centre[2]) <= 60.0)
    np.testing.assert_array_equal(cropped.observed_depth(0)[kept], depth[kept])


@pytest.mark.parametrize(("dataset", "damage", "message"), [
    ("nyu", lambda f: (f / "joint_data.mat").write_bytes(b"MATLAB 5.0 cut"), "joint_data.mat: not a readable MATLAB"),
    ("nyu", lambda f: (f / "depth_1_0000002.png").unlink(), "depth_1_0000002.png: no such depth file"),
    ("icvl", lambda f: f.write_text(f.read_text().replace(" ", "  x ", 1)), "test_seq_1.txt, line 1: expected"),
    ("icvl", lambda f: (f.parent / "Depth" / "test_seq_1" / "image_0001.png").write_bytes(b"\x89PNG"),
     "image_0001.png: not a PNG file"),
    ("msra", lambda f: (f / "joint.txt").write_text("5\n1 2 3\n"), "joint.txt: says 5 frames and holds 1"),
    ("msra", lambda f: (f / "000001_depth.bin").write_bytes(struct.pack("<6i", 320, 240, 0, 0, 400, 10)),
     "000001_depth.bin: header gives a 320 x 240 image and crop box"),
    ("msra", lambda f: (f / "000002_depth.bin").write_bytes((f / "000002_depth.bin").read_bytes()[:-4]),
     "000002_depth.bin: the crop box holds"),
])
def test_a_damaged_dataset_file_is_refused_by_name(dataset, damage, message, datasets, hand, tmp_path):
    import shutil

    name, _ = datasets[dataset]
    spec = parse_dataset_name(name)
    source = spec.path if dataset != "icvl" else str(parse_dataset_name(name).path).rsplit("/Testing/", 1)[0]
    copy = tmp_path / "copy"
    shutil.copytree(source, copy)
    target = copy / spec.path[len(source) + 1:] if dataset == "icvl" else copy
    damage(target)
    with pytest.raises(SequenceFileError, match=message):
        sequence = load_dataset(spec.spelled(str(target)))
        for t in range(len(sequence)):
            sequence.observed_depth(t)


def test_dataset_options_are_checked():
    assert parse_dataset_name("mm16:x") is None and parse_dataset_name("nyu:x").path == "x"
    assert parse_dataset_name("icvl:a[0:9,crop]").spelled() == "icvl:a[0:9,crop]"
    for bad in ("icvl:a[kinect=2]", "nyu:a[kinect=4]", "msra:a[crop=-1]", "nyu:a[frames]", "nyu:"):
        with pytest.raises(ValueError):
            parse_dataset_name(bad)


@pytest.mark.slow
def test_a_bench_on_a_dataset_reports_the_subset_the_per_joint_table_and_the_curve(datasets, tmp_path):
    import json

    from hand_fit_env.cli import main

    out = tmp_path / "bench"
    assert main(["bench", "--methods", "pso", "--sequence", datasets["nyu"][0], "--seeds", "1", "--frames", "2",
                 "--evaluations-per-frame", "60", "--backend", "raycast", "--threads", "1", "--start", "keypoints",
                 "--no-plots", "--out", str(out)]) == 0
    row = json.loads((out / "summary.json").read_text())["rows"][0]
    assert row["sequence"].endswith("[keypoints start]")
    assert set(row["subset_keypoints"]) == {NYU.ours[n] for n in NYU.evaluation if n in NYU.ours}
    assert len(row["within_mm"]) == 81 and set(row["per_keypoint_mm"]) == set(NYU.ours.values())
    subset_mean = np.mean([row["per_keypoint_mm"][n] for n in row["subset_keypoints"]])
    assert row["subset_error_mm_mean"] == pytest.approx(subset_mean)
    text = (out / "summary.md").read_text()
    assert "Per keypoint (mm)" in text and "index tip *" in text


@pytest.mark.slow
def test_a_track_run_on_a_dataset_holds_the_per_keypoint_table_and_the_curve(datasets, tmp_path):
    import csv

    from hand_fit_env.cli import main

    out = tmp_path / "run"
    assert main(["track", "--sequence", datasets["icvl"][0], "--method", "pso", "--evaluations-per-frame", "60",
                 "--backend", "raycast", "--threads", "1", "--start", "keypoints", "--no-video", "--quiet",
                 "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "keypoints.csv").open()))
    assert {r["keypoint"] for r in rows} == set(ICVL.ours.values())
    assert all(r["in_subset"] == "1" for r in rows)  # every matched ICVL joint is in its subset
    curve = list(csv.DictReader((out / "keypoint_curve.csv").open()))
    assert [float(r["within_mm"]) for r in curve] == list(range(81))
    fractions = [float(r["fraction_of_frames"]) for r in curve]
    assert fractions == sorted(fractions) and fractions[-1] <= 1.0
    assert (out / "keypoint_curve.png").stat().st_size > 1000
