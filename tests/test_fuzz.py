"""Fuzzing with hypothesis: random shapes, dtypes, NaN/inf, huge, negative and empty inputs.

Each case is checked against an oracle written here: a valid input gives a correct
result, anything else a ValueError or TypeError. Nothing else may come out.
"""

import gymnasium as gym
import numpy as np
import pytest
from helpers import SMALL
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hand_fit_env import Camera, DepthSequence, matching_error
from hand_fit_env.objective import likelihood

D = 26
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
DTYPES = st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.int32, np.uint8, np.int8, np.bool_,
                          np.complex128, np.str_, object])


def values(dtype, lo: float, hi: float):
    """Elements for ``dtype``: mostly in [lo, hi], sometimes NaN, inf, huge or negative."""
    if dtype in (np.str_, object):
        return st.sampled_from(["0", "x", "1.5"])
    if dtype == np.bool_:
        return st.booleans()
    if dtype == np.complex128:
        return st.complex_numbers(max_magnitude=1e3, allow_nan=False)
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return st.integers(max(info.min, int(lo)), min(info.max, int(hi))) | st.sampled_from([info.min, info.max])
    width = 16 if dtype == np.float16 else 32 if dtype == np.float32 else 64
    special = st.sampled_from([np.nan, np.inf, -np.inf, 1e300 if width == 64 else 6e4, -1.0])
    return st.floats(lo, hi, width=width) | special


@st.composite
def arrays(draw, shapes, lo: float, hi: float):
    dtype = draw(DTYPES)
    shape = draw(shapes)
    return draw(hnp.arrays(dtype, shape, elements=values(dtype, lo, hi)))


def is_real(arr: np.ndarray) -> bool:
    return arr.dtype != bool and (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer))


@pytest.fixture(scope="module", params=["reject", "clip"])
def env(request):
    env = gym.make("HandFit-v0", camera=SMALL, tessellation=(12, 6), out_of_bounds=request.param)
    env.reset(seed=0)
    yield env
    env.close()


def pose_oracle(hand, arr: np.ndarray, one_pose: bool):
    """What evaluate()/step() must do with ``arr``: ``None`` (raise) or the valid (N, D) batch."""
    if not is_real(arr):
        return None
    batch = arr[None, :] if arr.ndim == 1 else arr
    if batch.ndim != 2 or batch.shape[1] != D or (one_pose and arr.ndim != 1):
        return None
    batch = batch.astype(np.float64)
    if not np.all(np.isfinite(batch)):
        return None
    tolerance = hand.model.bound_tolerance  # float rounding of a bound counts as the bound
    outside = np.any((batch < hand.model.lower - tolerance) | (batch > hand.model.upper + tolerance), axis=1)
    if outside.any() and hand.out_of_bounds == "reject":
        return None
    return np.clip(batch, hand.model.lower, hand.model.upper)


POSE_SHAPES = st.one_of(st.just((D,)), st.tuples(st.integers(0, 3), st.just(D)), st.tuples(st.integers(0, 30)),
                        st.tuples(st.integers(0, 2), st.integers(0, 30)), st.tuples(st.integers(1, 2), st.just(D),
                                                                                   st.integers(1, 2)))


@FUZZ
@given(data=st.data())
def test_evaluate_gives_a_correct_result_or_a_clear_error(env, data):
    hand = env.unwrapped
    # poses near the current estimate, so valid draws are in bounds and render a hand
    arr = data.draw(arrays(POSE_SHAPES, -60.0, 60.0))
    if is_real(arr) and arr.shape[-1:] == (D,) and arr.dtype != np.uint8 and np.issubdtype(arr.dtype, np.floating):
        arr = (arr + hand.previous_estimate).astype(arr.dtype)
    expected = pose_oracle(hand, arr, one_pose=False)
    before = hand.evaluations["total"]
    if expected is None:
        with pytest.raises((ValueError, TypeError)):
            hand.evaluate(arr)
        assert hand.evaluations["total"] == before  # a refused call counts nothing
        return
    errors = hand.evaluate(arr)
    assert errors.shape == (expected.shape[0],) and errors.dtype == np.float64
    assert np.all(np.isfinite(errors)) and np.all(errors >= 0)
    assert hand.evaluations["total"] == before + expected.shape[0]
    if expected.shape[0]:
        reference = hand.evaluate(expected)  # same poses as a clean float64 batch: same errors
        np.testing.assert_allclose(errors, reference, rtol=0, atol=0.01)


@FUZZ
@given(data=st.data())
def test_step_gives_a_correct_result_or_a_clear_error(env, data):
    hand = env.unwrapped
    try:
        hand.previous_estimate  # noqa: B018  (raises before reset and after the last frame)
    except RuntimeError:
        env.reset(seed=0)
    arr = data.draw(arrays(st.one_of(st.just((D,)), st.tuples(st.integers(0, 2), st.just(D))), -10.0, 10.0))
    if is_real(arr) and np.issubdtype(arr.dtype, np.floating) and arr.shape == (D,):
        arr = (arr + hand.previous_estimate).astype(arr.dtype)
    expected = pose_oracle(hand, arr, one_pose=True)
    frame = hand.frame_index
    if expected is None:
        with pytest.raises((ValueError, TypeError)):
            env.step(arr)
        assert hand.frame_index == frame  # a refused step does not advance
        return
    obs, reward, terminated, truncated, info = env.step(arr)
    assert np.isfinite(reward) and reward <= 0 and info["frame"] == frame
    np.testing.assert_array_equal(obs["previous_estimate"], expected[0])


@FUZZ
@given(data=st.data())
def test_the_objective_gives_a_correct_result_or_a_clear_error(data):
    n = data.draw(st.integers(0, 3))
    observed = data.draw(arrays(st.sampled_from([(6, 5), (5,), (2, 6, 5)]), 0.0, 3000.0))
    rendered = data.draw(arrays(st.sampled_from([(n, 6, 5), (n, 5, 6), (6, 5)]), 0.0, 3000.0))
    poses = data.draw(arrays(st.sampled_from([(n, 4), (n + 1, 4), (4,)]), -100.0, 100.0))
    arrays_ok = [is_real(a) and np.all(np.isfinite(a.astype(np.float64))) for a in (observed, rendered, poses)]
    valid = (all(arrays_ok) and observed.shape == (6, 5) and rendered.shape == (n, 6, 5) and poses.shape == (n, 4)
             and observed.min(initial=0) >= 0 and rendered.min(initial=0) >= 0)
    if not valid:
        with pytest.raises((ValueError, TypeError)):
            matching_error(observed, rendered, poses)
        return
    terms = matching_error(observed, rendered, poses)
    assert terms.E.shape == (n,) and np.all(np.isfinite(terms.E)) and np.all(terms.Es <= 2) and np.all(terms.Ed >= 0)
    # oracle for Es on the silhouettes
    z = observed.astype(np.float32) > 0
    for k in range(n):
        r = rendered[k].astype(np.float32) > 0
        missed = (z & ~r).sum() / z.sum() if z.any() else 0.0
        extra = (r & ~z).sum() / r.sum() if r.any() else (1.0 if z.any() else 0.0)
        assert terms.Es[k] == pytest.approx(missed + extra)
    lik = likelihood(terms.E, 10.0)
    assert np.all((lik > 0) | (terms.E > 70)) and np.all(lik <= 1)


DEPTH_CAMERA = Camera(fx=10.0, fy=10.0, cx=2.0, cy=1.5, width=5, height=4)


@FUZZ
@given(frames=arrays(st.sampled_from([(2, 4, 5), (0, 4, 5), (2, 5, 4), (4, 5), (1, 1, 4, 5)]), 0.0, 5000.0))
def test_depth_sequences_accept_depth_frames_or_say_why_not(frames):
    as64 = frames.astype(np.float64) if is_real(frames) else None
    valid = (as64 is not None and frames.ndim == 3 and frames.shape[0] > 0 and frames.shape[1:] == (4, 5)
             and bool(np.all(np.isfinite(as64))) and as64.min(initial=0) >= 0
             and bool(np.all(np.isfinite(frames.astype(np.float32)))))  # 1e300 overflows float32
    if not valid:
        with pytest.raises((ValueError, TypeError)):
            DepthSequence(frames, DEPTH_CAMERA)
        return
    sequence = DepthSequence(frames, DEPTH_CAMERA)
    assert len(sequence) == frames.shape[0]
    np.testing.assert_array_equal(sequence.observed_depth(1), frames[1].astype(np.float32))


@FUZZ
@given(truth=arrays(st.sampled_from([(2, D), (3, D), (2,), (2, D, 1)]), -50.0, 50.0))
def test_depth_sequences_accept_ground_truth_or_say_why_not(truth):
    frames = np.full((2, 4, 5), 600.0)
    valid = (is_real(truth) and truth.shape == (2, D) and bool(np.all(np.isfinite(truth.astype(np.float64)))))
    if not valid:
        with pytest.raises((ValueError, TypeError)):
            DepthSequence(frames, DEPTH_CAMERA, ground_truth=truth)
        return
    sequence = DepthSequence(frames, DEPTH_CAMERA, ground_truth=truth)
    np.testing.assert_array_equal(sequence.ground_truth, truth.astype(np.float64))
