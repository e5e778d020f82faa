import numpy as np
import pytest

from hand_fit_env.objective import (
    ObjectiveWeights,
    likelihood,
    matching_error,
    pixel_sums,
    silhouette_term,
    unknown_pixels,
)

# 2 x 3 observed frame: hand at four pixels, one hole (0) inside at (1, 1)
OBSERVED = np.array([[600.0, 610.0, 0.0], [620.0, 0.0, 0.0]], dtype=np.float32)


def test_each_term_against_hand_computed_values():
    rendered = np.array(
        [
            [[600.0, 630.0, 700.0], [0.0, 0.0, 0.0]],  # hypothesis 0
            [[600.0, 610.0, 0.0], [620.0, 0.0, 0.0]],  # hypothesis 1: exact
        ],
        dtype=np.float32,
    )
    poses = np.array([[3.0, 4.0], [0.0, 0.0]])
    terms = matching_error(OBSERVED, rendered, poses, previous_estimate=np.zeros(2))
    # hypothesis 0: |diffs| clipped at 40: 0, 20, 40 (700 vs none), 40 (none vs 620) -> 100
    # union = pixels (0,0) (0,1) (0,2) (1,0) = 4 -> Ed = 25 mm
    assert terms.Ed[0] == pytest.approx(25.0)
    # Es: missed 1 of 3 observed + extra 1 of 3 rendered
    assert terms.Es[0] == pytest.approx(1 / 3 + 1 / 3)
    assert terms.Em[0] == pytest.approx(5.0)
    assert terms.E[0] == pytest.approx(1.0 * 25.0 + 2.22 * (2 / 3) + 0.005 * 5.0)
    assert terms.Ed[1] == 0.0 and terms.Es[1] == 0.0 and terms.E[1] == 0.0
    assert terms.E.dtype == np.float64 and terms.E.shape == (2,)


def test_constants_are_overridable():
    rendered = np.array([[[600.0, 630.0, 0.0], [620.0, 0.0, 0.0]]], dtype=np.float32)
    w = ObjectiveWeights(lambda_d=2.0, lambda_s=0.0, lambda_m=1.0, depth_clamp_mm=10.0)
    terms = matching_error(OBSERVED, rendered, np.array([[1.0]]), np.array([0.0]), w)
    assert terms.Ed[0] == pytest.approx(10.0 / 3)  # 20 clipped to 10, union of 3
    assert terms.E[0] == pytest.approx(2.0 * 10.0 / 3 + 1.0)
    with pytest.raises(ValueError, match="lambda_s"):
        ObjectiveWeights(lambda_s=-1.0)
    with pytest.raises(ValueError, match="depth_clamp_mm"):
        ObjectiveWeights(depth_clamp_mm=float("nan"))


def test_degenerate_cases_are_finite_and_documented():
    empty_obs = np.zeros((2, 3), np.float32)
    nothing = np.zeros((1, 2, 3), np.float32)
    something = np.array([[[600.0, 0, 0], [0, 0, 0]]], np.float32)
    poses = np.zeros((1, 2))
    both_empty = matching_error(empty_obs, nothing, poses)
    assert both_empty.Ed[0] == 0.0 and both_empty.Es[0] == 0.0
    only_model = matching_error(empty_obs, something, poses)
    assert only_model.Es[0] == 1.0 and only_model.Ed[0] == 40.0
    only_hand = matching_error(OBSERVED, nothing, poses)
    assert only_hand.Es[0] == 2.0  # the worst silhouette score
    assert only_hand.Ed[0] == 40.0  # every observed pixel unexplained, clipped
    assert np.isfinite(only_hand.E).all()


def test_nothing_rendered_never_beats_a_partial_match():
    partial = np.array([[[600.0, 0, 0], [0, 0, 0]]], np.float32)
    nothing = np.zeros((1, 2, 3), np.float32)
    rendered = np.concatenate([partial, nothing])
    sums = pixel_sums(OBSERVED, rendered, 40.0)
    es = silhouette_term(sums)
    assert es[0] < es[1]


def test_shapes_are_checked():
    with pytest.raises(ValueError, match=r"\(N, 2, 3\)"):
        matching_error(OBSERVED, np.zeros((1, 3, 2), np.float32), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        matching_error(OBSERVED[0], np.zeros((1, 2, 3), np.float32), np.zeros((1, 2)))


def test_batch_equals_one_at_a_time(rng):
    observed = np.where(rng.random((12, 16)) < 0.5, rng.uniform(500, 700, (12, 16)), 0).astype(np.float32)
    rendered = np.where(rng.random((5, 12, 16)) < 0.5, rng.uniform(500, 700, (5, 12, 16)), 0).astype(np.float32)
    poses = rng.normal(size=(5, 26))
    prev = rng.normal(size=26)
    batch = matching_error(observed, rendered, poses, prev)
    single = [matching_error(observed, rendered[i:i + 1], poses[i:i + 1], prev).E[0] for i in range(5)]
    np.testing.assert_allclose(batch.E, single, rtol=1e-12)


def test_likelihood_is_eq_2():
    e = np.array([0.0, 0.1, 1.0])
    np.testing.assert_allclose(likelihood(e, 10.0), np.exp(-10.0 * e))


# ------------------------------------------------------------------ dropout_rim_px (ours, not the paper's)
def test_unknown_pixels_are_the_no_data_pixels_within_the_rim():
    observed = np.zeros((5, 7), dtype=np.float32)
    observed[2, 3] = 500.0
    assert unknown_pixels(observed, 0) is None
    one = unknown_pixels(observed, 1)
    assert one.dtype == bool and one.sum() == 4 and one[1, 3] and one[3, 3] and one[2, 2] and one[2, 4]
    two = unknown_pixels(observed, 2)
    ys, xs = np.nonzero(two)
    assert two.sum() == 12 and set(np.abs(ys - 2) + np.abs(xs - 3)) == {1, 2}  # city-block distance 1 or 2
    assert not two[2, 3]  # the hand pixel itself is known
    edge = np.zeros((3, 3), dtype=np.float32)
    edge[0, 0] = 1.0
    assert unknown_pixels(edge, 1).sum() == 2  # nothing beyond the image's border
    with pytest.raises(ValueError, match="rim_px"):
        unknown_pixels(observed, -1)


def test_unknown_pixels_add_to_no_sum():
    # OBSERVED's hand: (0,0) (0,1) (1,0); the hole (1,1) and (0,2), (1,2) are no data
    rendered = np.array([[[600.0, 630.0, 700.0], [0.0, 650.0, 0.0]]], dtype=np.float32)
    unknown = np.array([[False, False, True], [False, True, False]])
    paper = pixel_sums(OBSERVED, rendered, 40.0)
    left_out = pixel_sums(OBSERVED, rendered, 40.0, unknown)
    # paper: 0 + 20 + 40 (700, no data) + 40 (no model at 620) + 40 (650 in the hole) = 140 over 5 pixels
    assert paper.depth_residual[0] == 140.0 and paper.union[0] == 5 and paper.rendered[0] == 4
    # (0,2) and (1,1) add nothing: 0 + 20 + 40 over (0,0) (0,1) (1,0)
    assert left_out.depth_residual[0] == 60.0 and left_out.union[0] == 3
    assert left_out.rendered[0] == 2 and left_out.extra[0] == 0 and left_out.missed[0] == 1
    assert left_out.observed[0] == paper.observed[0] == 3
    w = ObjectiveWeights(dropout_rim_px=1)
    terms = matching_error(OBSERVED, rendered, np.zeros((1, 1)), weights=w)
    expected = pixel_sums(OBSERVED, rendered, 40.0, unknown_pixels(OBSERVED, 1))
    assert terms.Ed[0] == pytest.approx(expected.depth_residual[0] / expected.union[0])
    assert terms.Ed[0] < matching_error(OBSERVED, rendered, np.zeros((1, 1))).Ed[0]


def test_bad_unknown_masks_and_rims_are_refused():
    rendered = np.zeros((1, 2, 3), dtype=np.float32)
    with pytest.raises(ValueError, match="only no-data pixels"):
        pixel_sums(OBSERVED, rendered, 40.0, OBSERVED > 0)
    with pytest.raises(ValueError, match=r"\(2, 3\) bool mask"):
        pixel_sums(OBSERVED, rendered, 40.0, np.zeros((3, 2), dtype=bool))
    with pytest.raises(ValueError, match=r"\(2, 3\) bool mask"):
        pixel_sums(OBSERVED, rendered, 40.0, np.zeros((2, 3)))
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="dropout_rim_px"):
            ObjectiveWeights(dropout_rim_px=bad)
    assert ObjectiveWeights(dropout_rim_px=2.0).dropout_rim_px == 2


def test_one_sided_pixels_count_only_where_drawn():
    """A one-sided pixel drawn is scored as any observed pixel drawn; not drawn, it adds to no sum: each
    hypothesis's sums equal those against the frame without the one-sided pixels it does not draw."""
    rng = np.random.default_rng(7)
    observed = np.where(rng.random((12, 16)) < 0.6, rng.uniform(500, 700, (12, 16)), 0).astype(np.float32)
    rendered = np.where(rng.random((5, 12, 16)) < 0.5, rng.uniform(480, 720, (5, 12, 16)), 0).astype(np.float32)
    rendered[0] = 0  # draws nothing
    one_sided = (observed > 0) & (np.arange(16)[None, :] >= 10)
    unknown = (observed == 0) & (np.arange(12)[:, None] < 2)
    got = pixel_sums(observed, rendered, 40.0, unknown, one_sided)
    for i in range(5):
        alone = np.where(one_sided & (rendered[i] == 0), np.float32(0), observed)
        want = pixel_sums(alone, rendered[i:i + 1], 40.0, unknown)
        for name in ("depth_residual", "union", "observed", "rendered", "missed", "extra"):
            assert getattr(got, name)[i] == pytest.approx(getattr(want, name)[0], rel=1e-12), (i, name)
    assert got.observed[0] == np.count_nonzero(observed > 0) - np.count_nonzero(one_sided)
    assert np.all(got.observed[1:] > got.observed[0])  # each draws some of them
    with pytest.raises(ValueError, match="only observed hand pixels can be one-sided"):
        pixel_sums(observed, rendered, 40.0, None, observed == 0)
    with pytest.raises(ValueError, match="one_sided must be an"):
        pixel_sums(observed, rendered, 40.0, None, one_sided[:, :5])
