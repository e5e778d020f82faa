"""Recorded sequences: PNG / npz / NYU round trips, segmentation, bad files, track and show."""

import json

import cv2
import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL

import hand_fit_env
import optimizers
from hand_fit_env import Camera, DepthSequence, SyntheticSequence
from hand_fit_env.camera import RegionOfInterest
from hand_fit_env.cli import main
from hand_fit_env.segmentation import segment_depth_band
from hand_fit_env.sequences import (
    NYU_CAMERA,
    SequenceFileError,
    load_recording,
    make_sequence,
    save_npz,
    save_nyu_folder,
    save_png_folder,
)

FRAMES = 4


@pytest.fixture(scope="module")
def recorded(hand, renderer) -> DepthSequence:
    """The start of the paper sequence rendered at 160 x 120, in whole millimetres (what files can hold)."""
    paper = SyntheticSequence.paper(hand)
    rendered = paper.render(renderer)
    return DepthSequence(np.round(rendered.frames[:FRAMES]), SMALL, paper.ground_truth[:FRAMES], name="recorded")


@pytest.fixture(scope="module")
def saved(recorded, tmp_path_factory):
    root = tmp_path_factory.mktemp("saved")
    return {
        "png": save_png_folder(recorded, root / "png"),
        "npz": save_npz(recorded, root / "frames.npz"),
        "nyu": save_nyu_folder(recorded, root / "nyu"),
    }


def track(sequence, frames=3):
    env = gym.make("HandFit-v0", sequence=sequence, tessellation=(12, 6))
    try:
        return hand_fit_env.track(env, optimizers.make("psopf"), 120, seed=0, max_frames=frames)
    finally:
        env.close()


@pytest.mark.slow
def test_every_format_round_trips_frames_and_tracking_exactly(recorded, saved):
    reference = track(recorded)
    for kind, path in saved.items():
        loaded = load_recording(path)
        np.testing.assert_array_equal(loaded.frames, recorded.frames, err_msg=kind)
        np.testing.assert_array_equal(loaded.ground_truth, recorded.ground_truth, err_msg=kind)
        assert loaded.camera == recorded.camera, kind
        spec = f"nyu:{path}" if kind == "nyu" else str(path)  # intrinsics.json also says "nyu"
        result = track(spec)
        np.testing.assert_array_equal(result.estimates, reference.estimates, err_msg=kind)
        np.testing.assert_array_equal(result.matching_error, reference.matching_error, err_msg=kind)


def test_png_frames_sort_naturally_and_scale_to_mm(tmp_path):
    for k in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"f{k}.png"), np.full((3, 4), k, np.uint16))
    (tmp_path / "intrinsics.json").write_text(json.dumps(
        {"fx": 5.0, "fy": 5.0, "cx": 1.5, "cy": 1.0, "width": 4, "height": 3, "depth_scale": 0.5}))
    sequence = load_recording(tmp_path)
    assert [f.rsplit("/", 1)[-1] for f in sequence.files] == ["f1.png", "f2.png", "f10.png"]
    np.testing.assert_array_equal(sequence.frames[:, 0, 0], [0.5, 1.0, 5.0])
    assert sequence.camera == Camera(5.0, 5.0, 1.5, 1.0, 4, 3) and sequence.ground_truth is None


def test_nyu_encoding_is_green_high_byte_blue_low_byte(tmp_path):
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[..., 1], rgb[..., 2] = 2, 88  # G, B: (2 << 8) | 88 = 600 mm
    cv2.imwrite(str(tmp_path / "depth_1_0000001.png"), rgb[..., ::-1])
    sequence = load_recording(tmp_path, encoding="nyu")
    assert sequence.camera == NYU_CAMERA
    assert np.all(sequence.frames == 600.0)


def write(path, image):
    assert cv2.imwrite(str(path), image)


@pytest.mark.parametrize(("setup", "message"), [
    (lambda d: None, "no .png frames"),
    (lambda d: write(d / "a.png", np.full((120, 160), 60, np.uint8)), "expected 16-bit depth"),
    (lambda d: write(d / "a.png", np.full((120, 160, 3), 60, np.uint8)), "3 channels"),
    (lambda d: (write(d / "a.png", np.ones((120, 160), np.uint16)), write(d / "b.png", np.ones((60, 80), np.uint16))),
     "b.png: frame is 80 x 60 but a.png is 160 x 120"),
    (lambda d: (write(d / "a.png", np.ones((120, 160), np.uint16)),
                (d / "b.png").write_bytes(b"\x89PNG\r\n\x1a\n")), "b.png: not a PNG file"),
    (lambda d: (write(d / "b.png", np.ones((120, 160), np.uint16)),
                (d / "a.png").write_bytes((d / "b.png").read_bytes()[:40])), "a.png: not a readable image"),
    (lambda d: (write(d / "a.png", np.ones((120, 160), np.uint16)), (d / "intrinsics.json").write_text(
        json.dumps({"fx": 5, "fy": 5, "cx": 1, "cy": 1, "width": 640, "height": 480}))),
     "frames are 160 x 120 but"),
    (lambda d: (write(d / "a.png", np.ones((100, 100), np.uint16))),
     "frames are 100 x 100 but the default Kinect v1 camera is 100 x 75"),
    (lambda d: (write(d / "a.png", np.ones((120, 160), np.uint16)), np.save(d / "poses.npy", np.zeros((5, 26)))),
     "poses.npy: ground truth must be (T, D) with T = 1"),
    (lambda d: (write(d / "a.png", np.ones((120, 160), np.uint16)), (d / "intrinsics.json").write_text("{oops")),
     "intrinsics.json: not readable JSON"),
    (lambda d: (write(d / "a.png", np.ones((120, 160), np.uint16)), (d / "intrinsics.json").write_text(
        json.dumps({"fx": 140, "fy": 140, "cx": 79.5}))), "intrinsics miss ['cy', 'width', 'height']; give all"),
] + [
    (lambda d, bad=bad: (write(d / "a.png", np.ones((120, 160), np.uint16)), (d / "intrinsics.json").write_text(
        json.dumps({"fx": 140.0, "fy": 140.0, "cx": 79.5, "cy": 59.5, "width": 160, "height": 120} | bad))), message)
    for bad, message in [
        ({"cx": -1e6}, "cx=-1e+06 px lies far outside the 160 x 120 image"),
        ({"cx": 100, "cy": -300}, "cy=-300 px lies far outside"),
        ({"fx": "oops"}, "camera fx (pixels) must be a finite number, got 'oops'"),
        ({"fx": 1e12}, "fx=1e+12 px gives a field of view of"),
        ({"fx": True}, "camera fx (pixels) must be a finite number, got True"),
        ({"width": 160.7}, "camera width (pixels) must be an integer >= 1, got 160.7"),
    ]
])
def test_bad_folders_say_which_file_and_what_is_wrong(tmp_path, setup, message):
    setup(tmp_path)
    with pytest.raises(SequenceFileError) as exc:
        load_recording(tmp_path)
    assert message in str(exc.value)
    assert str(tmp_path) in str(exc.value)


def test_bad_numpy_files_and_paths(tmp_path):
    np.savez(tmp_path / "x.npz", frames=np.zeros((2, 120, 160)))
    with pytest.raises(SequenceFileError, match="needs a 'depth' array"):
        load_recording(tmp_path / "x.npz")
    (tmp_path / "cut.npy").write_bytes(b"\x93NUMPY garbage")
    with pytest.raises(SequenceFileError, match="cut.npy: not a readable NumPy file"):
        load_recording(tmp_path / "cut.npy")
    np.savez(tmp_path / "whole.npz", depth=np.full((2, 120, 160), 600.0))
    (tmp_path / "truncated.npz").write_bytes((tmp_path / "whole.npz").read_bytes()[:-300])
    with pytest.raises(SequenceFileError, match="truncated.npz: not a readable NumPy file, truncated or damaged"):
        load_recording(tmp_path / "truncated.npz")
    np.save(tmp_path / "neg.npy", np.full((2, 120, 160), -5.0))
    with pytest.raises(SequenceFileError, match="neg.npy: frames must be finite depth values >= 0"):
        load_recording(tmp_path / "neg.npy")
    with pytest.raises(SequenceFileError, match="no such file"):
        load_recording(tmp_path / "missing")
    with pytest.raises(ValueError, match="unknown sequence"):
        make_sequence("no-such-sequence", None)


def test_a_frame_without_a_hand_is_reported_and_shifts_nothing(recorded):
    frames = recorded.frames.copy()
    frames[1] = 0.0  # frame 1: nothing in the depth band
    holed = DepthSequence(frames, SMALL, recorded.ground_truth)
    env = gym.make("HandFit-v0", sequence=holed, tessellation=(12, 6))
    _, info = env.reset(seed=0)
    assert info["observed_pixels"] > 0
    truth = recorded.ground_truth
    obs, _, _, _, info = env.step(truth[0])
    assert info["observed_pixels"] > 0 and not obs["depth"].any()  # frame 1 is shown empty
    obs, reward, _, _, info = env.step(truth[1])
    assert info["frame"] == 1 and info["observed_pixels"] == 0 and np.isfinite(reward)
    np.testing.assert_array_equal(obs["depth"], env.unwrapped.observed_frame(2))
    assert obs["depth"].any()  # frame 2 is frame 2, not shifted
    env.close()


def test_segmentation_keeps_the_nearest_blob_and_leaves_holes_as_no_data():
    depth = np.zeros((60, 80), np.float32)
    depth[:, :] = 1500.0  # a wall
    depth[10:40, 10:30] = 600.0  # the hand
    depth[20, 15] = 0.0  # a hole in the hand
    depth[45:55, 60:75] = 640.0  # another object in the band, not touching the hand
    depth[2, 70] = 300.0  # a stray near pixel
    out = segment_depth_band(depth, band_mm=150.0)
    hand = np.zeros_like(depth, bool)
    hand[10:40, 10:30] = True
    hand[20, 15] = False
    np.testing.assert_array_equal(out > 0, hand)
    assert out[20, 15] == 0.0 and np.all(out[hand] == 600.0)
    right_half = np.zeros_like(depth, bool)
    right_half[:, 40:] = True
    masked = segment_depth_band(depth, band_mm=150.0, mask=right_half)
    assert np.all(masked[45:55, 60:75] == 640.0) and not masked[:, :40].any()  # the user's mask decides
    assert not segment_depth_band(np.zeros((4, 4))).any()
    big = np.full((480, 640), 1500.0, np.float32)  # a small hand in a large frame, joined to the wall
    big[200:240, 300:330] = 600.0
    assert (segment_depth_band(big) > 0).sum() == 40 * 30
    with pytest.raises(ValueError, match="band_mm"):
        segment_depth_band(depth, band_mm=0)
    with pytest.raises(ValueError, match="mask has shape"):
        segment_depth_band(depth, mask=np.ones((2, 2), bool))


def test_masks_on_a_depth_sequence_cut_the_frames():
    frames = np.full((2, 120, 160), 600.0)
    masks = np.zeros((2, 120, 160), bool)
    masks[:, 40:80, 60:100] = True
    sequence = DepthSequence(frames, SMALL, masks=masks)
    assert (sequence.observed_depth(0) > 0).sum() == 40 * 40
    with pytest.raises(ValueError, match="masks must be"):
        DepthSequence(frames, SMALL, masks=masks[:, :10])


@pytest.mark.slow
def test_track_writes_a_run_and_show_redraws_it(saved, tmp_path, capsys):
    from hand_fit_env import drawing

    run = tmp_path / "run"
    assert main(["track", "--sequence", str(saved["png"]), "--method", "pso", "--evaluations-per-frame", "60",
                 "--frames", "3", "--strip-frames", "0,2", "--quiet", "--out", str(run)]) == 0
    names = {p.name for p in run.iterdir()}
    assert {"run.json", "estimates.npz", "estimates.csv", "errors.csv", "strip.png"} <= names
    assert names & {"tracking.mp4", "tracking.avi"}
    result = hand_fit_env.TrackResult.load(run / "estimates.npz")
    rows = (run / "estimates.csv").read_text().splitlines()
    assert rows[0].split(",")[:3] == ["frame", "global_tx", "global_ty"] and len(rows) == 4
    assert float(rows[3].split(",")[1]) == pytest.approx(result.estimates[2, 0], abs=1e-5)
    errors = (run / "errors.csv").read_text().splitlines()
    assert errors[0].startswith("frame,matching_error,joint_angle_error_deg") and len(errors) == 4
    strip = cv2.imread(str(run / "strip.png"))
    assert strip.shape[0] >= drawing.HEADER_HEIGHT + 2 * 240 and strip.shape[1] > 3 * 160  # header, zoomed crop
    video = next(p for p in run.iterdir() if p.name.startswith("tracking."))
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    capture.release()

    again = tmp_path / "again"
    assert main(["show", str(run), "--out", str(again), "--strip-frames", "0,2"]) == 0
    redrawn = cv2.imread(str(again / "strip.png"))
    np.testing.assert_array_equal(redrawn, strip)  # same estimates, same frames, same pictures
    with pytest.raises(SystemExit):
        main(["show", str(tmp_path)])
    assert "not a run folder" in capsys.readouterr().err


def test_intrinsics_json_numbers_may_be_written_as_strings(tmp_path):
    write(tmp_path / "a.png", np.full((120, 160), 600, np.uint16))
    (tmp_path / "intrinsics.json").write_text(json.dumps({"fx": "143.95", "fy": "143.95", "cx": "79.5", "cy": 59.5,
                                                          "width": "160", "height": 120}))
    assert load_recording(tmp_path).camera == Camera().scaled(0.25)


def test_intrinsics_json_may_hold_only_the_depth_scale(tmp_path):
    write(tmp_path / "a.png", np.full((120, 160), 60, np.uint16))
    (tmp_path / "intrinsics.json").write_text(json.dumps({"depth_scale": 10.0}))  # centimetres, default camera
    sequence = load_recording(tmp_path)
    assert sequence.camera == Camera().scaled(0.25) and sequence.frames.max() == 600.0


@pytest.mark.parametrize("camera", [Camera(cx=-1e6), Camera(fx=1e12, fy=1e12), Camera().scaled(0.5).crop(
    RegionOfInterest(0, 0, 100, 100))])
def test_gym_make_refuses_implausible_intrinsics(camera):
    with pytest.raises(ValueError, match="lies far outside|field of view"):
        gym.make("HandFit-v0", camera=camera)


def test_a_png_folder_is_read_one_frame_at_a_time(tmp_path):
    """Loading decodes frame 0 and checks every header; a frame is decoded when observed, one is kept; the
    digest (which decides a bench job's reuse) is the one of the same frames held in memory."""
    import tracemalloc

    from hand_fit_env.benchmarks.jobs import sequence_digest

    frames = np.arange(12 * 240 * 320, dtype=np.uint32).reshape(12, 240, 320) % 3000 + 300
    for t, frame in enumerate(frames):
        write(tmp_path / f"f{t:02d}.png", frame.astype(np.uint16))
    frame_bytes = 240 * 320 * 4
    tracemalloc.start()
    sequence = load_recording(tmp_path)
    loaded_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.reset_peak()
    seventh, eleventh = sequence.observed_depth(7), sequence.observed_depth(11)
    read_peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    np.testing.assert_array_equal(seventh, frames[7])
    np.testing.assert_array_equal(eleventh, frames[11])
    assert sequence.lazy and len(sequence) == 12 and sequence.stack_shape == (12, 240, 320)
    assert loaded_peak < 3 * frame_bytes and read_peak < 4 * frame_bytes  # the 12-frame stack is 12 frame_bytes
    assert sequence.files[3].endswith("f03.png")
    held = DepthSequence(frames, sequence.camera, name=sequence.name)
    assert sequence_digest(sequence) == sequence_digest(held)
    np.testing.assert_array_equal(sequence.frames, held.frames)


def test_a_frame_damaged_after_its_header_is_named_when_it_is_read(tmp_path, capsys):
    for name in ("a.png", "b.png"):
        write(tmp_path / name, np.full((120, 160), 500, np.uint16))
    (tmp_path / "b.png").write_bytes((tmp_path / "b.png").read_bytes()[:60])  # header intact, data cut
    sequence = load_recording(tmp_path)
    np.testing.assert_array_equal(sequence.observed_depth(0), 500)
    with pytest.raises(SequenceFileError, match="b.png: not a readable image"):
        sequence.observed_depth(1)
    with pytest.raises(SystemExit) as exc:
        main(["track", "--sequence", str(tmp_path), "--method", "pso", "--evaluations-per-frame", "60",
              "--quiet", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert "b.png: not a readable image" in err.splitlines()[-1] and "nothing was written" in err.splitlines()[-1]
    assert not (tmp_path / "run" / "estimates.npz").exists()


def test_a_mask_on_a_folder_keeps_it_read_on_demand(tmp_path):
    from hand_fit_env.sequences import apply_mask

    for t in range(3):
        write(tmp_path / f"f{t}.png", np.full((120, 160), 600 + t, np.uint16))
    mask = np.zeros((120, 160), bool)
    mask[10:20, 30:50] = True
    np.save(tmp_path.parent / "mask.npy", mask)
    masked = apply_mask(load_recording(tmp_path), tmp_path.parent / "mask.npy")
    assert masked.lazy and masked.masks.strides[0] == 0  # one (H, W) mask, not T copies
    frame = masked.observed_depth(2)
    assert (frame > 0).sum() == 200 and frame[15, 40] == 602
