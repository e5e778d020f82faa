"""Library baselines behind ask/tell: pycma's CMA-ES (``"cma"``) and the nevergrad family (``"ng:<name>"``).

Covers the adapters (:mod:`optimizers.cma_es`, :mod:`optimizers.nevergrad_family`), their shared
pieces (:mod:`optimizers.common`), the family registry of :mod:`optimizers.registry` and what
``hand-fit bench`` does with them (``--list ng``, name validation, a missing extra).

Tracking runs use the ray caster at 160 x 120 (``SMALL``) for a few frames with small budgets;
protocol checks that need no images drive an optimizer directly on a cheap quadratic.
"""

from __future__ import annotations

import importlib.util
import json
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("numba", reason="the [raycast] extra (numba) is part of [dev]")

from helpers import SMALL  # noqa: E402

import hand_fit_env  # noqa: E402, F401  (registers HandFit-v0)
import optimizers  # noqa: E402
import optimizers.registry as registry  # noqa: E402
from hand_fit_env.cli import main  # noqa: E402
from optimizers import CMAES, GaussianPSO, NevergradOptimizer, OptimizerError, SearchSpace  # noqa: E402
from optimizers.common import BestOfFrame, SerialBLAS, check_positive_sigma, check_told, import_extra  # noqa: E402

HAVE_CMA = importlib.util.find_spec("cma") is not None
HAVE_NEVERGRAD = importlib.util.find_spec("nevergrad") is not None
needs_cma = pytest.mark.skipif(not HAVE_CMA, reason="pycma is in the [baselines] extra (part of [dev])")
needs_ng = pytest.mark.skipif(not HAVE_NEVERGRAD, reason="nevergrad is in the [baselines] extra (part of [dev])")

NG_NAMES = ("ng:NGOpt", "ng:TwoPointsDE", "ng:OnePlusOne", "ng:PSO", "ng:TBPSA")
ALL_METHODS = [pytest.param("cma", marks=needs_cma)] + [pytest.param(n, marks=needs_ng) for n in NG_NAMES]
CMA_DEFAULT_POPSIZE = 13  # 4 + floor(3 ln 26) for the bundled hand
EXTRA = "hand-fit-env[baselines]"


# --------------------------------------------------------------------------------------------- helpers
@pytest.fixture(scope="module")
def env():
    e = gym.make("HandFit-v0", backend="raycast", camera=SMALL)
    yield e
    e.close()


@pytest.fixture
def restore_registries(monkeypatch):
    """Any family or name a test registers disappears afterwards (the module's own tables come back)."""
    monkeypatch.setattr(registry, "_FAMILIES", dict(registry._FAMILIES))
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))


def spy(optimizer: optimizers.Optimizer) -> list[dict[str, list[np.ndarray]]]:
    """Record, per frame, every batch ``ask()`` returned and every ``tell()`` argument."""
    frames: list[dict[str, list[np.ndarray]]] = []
    begin, ask, tell = optimizer.begin_frame, optimizer.ask, optimizer.tell

    def begin_frame():
        frames.append({"asked": [], "errors": []})
        begin()

    def spied_ask():
        poses = ask()
        frames[-1]["asked"].append(np.array(poses, dtype=np.float64))
        return poses

    def spied_tell(errors):
        frames[-1]["errors"].append(np.array(errors, dtype=np.float64))
        tell(errors)

    optimizer.begin_frame, optimizer.ask, optimizer.tell = begin_frame, spied_ask, spied_tell
    return frames


def drive(optimizer, model, budget: int, frames: int, *, lower=None, upper=None, initial=None, seed: int = 0):
    """The :func:`optimizers.track` loop without an environment, on a quadratic around ``initial``.

    Returns the batch sizes per frame and every asked pose; asserts nothing itself."""
    lower = np.asarray(model.lower if lower is None else lower, dtype=np.float64)
    upper = np.asarray(model.upper if upper is None else upper, dtype=np.float64)
    initial = np.asarray(model.rest_pose if initial is None else initial, dtype=np.float64)
    target = np.clip(initial + 3.0, lower, upper)
    space = SearchSpace(lower, upper, tuple(model.dof_names), model.finger_dofs)
    optimizer.start(space, initial, budget, np.random.default_rng(seed))
    sizes, asked = [], []
    for _ in range(frames):
        optimizer.begin_frame()
        frame_sizes, spent = [], 0
        while spent < budget and not optimizer.frame_done():
            poses = np.asarray(optimizer.ask(), dtype=np.float64)
            asked.append(poses)
            frame_sizes.append(poses.shape[0])
            spent += poses.shape[0]
            optimizer.tell(np.sum(((poses - target) / (upper - lower)) ** 2, axis=1))
        sizes.append(frame_sizes)
    return sizes, np.concatenate(asked)


def run_bench(argv: list[str], tmp_path) -> list[str]:
    return [*argv, "--frames", "1", "--seeds", "1", "--evaluations-per-frame", "60", "--backend", "raycast",
            "--scale", "0.25", "--no-plots", "--quiet", "--out", str(tmp_path)]


# ------------------------------------------------------------------- 1. tracking: budget, batches, estimate
@pytest.mark.parametrize("name", ALL_METHODS)
def test_tracks_three_frames_spending_exactly_the_budget(env, name):
    """250 is no multiple of cma's 13 nor of nevergrad's batch of 60: the last batch is the remainder."""
    optimizer = optimizers.make(name)
    frames = spy(optimizer)
    result = hand_fit_env.track(env, optimizer, 250, seed=0, max_frames=3)

    assert result.method == name
    assert result.estimates.shape == (3, env.unwrapped.model.dim)
    assert result.evaluations.tolist() == [250, 250, 250]
    assert np.all(np.isfinite(result.matching_error)) and result.joint_angle_error_deg is not None
    assert len(frames) == 3
    expected = [CMA_DEFAULT_POPSIZE] * 19 + [3] if name == "cma" else [60] * 4 + [10]
    for t, frame in enumerate(frames):
        assert [a.shape[0] for a in frame["asked"]] == expected, t
        assert [e.shape[0] for e in frame["errors"]] == expected, t
        # the estimate is the best pose scored in the frame: the env scores it again at step()
        poses, errors = np.concatenate(frame["asked"]), np.concatenate(frame["errors"])
        best = int(np.argmin(errors))
        np.testing.assert_array_equal(result.estimates[t], poses[best])
        assert result.matching_error[t] == pytest.approx(errors[best], rel=1e-9, abs=1e-12)
    json.dumps(result.params)  # results files need JSON-friendly parameters


@needs_cma
def test_cma_remainder_batch_is_scored_but_not_told_to_pycma(env):
    optimizer = optimizers.make("cma")
    generations = []
    original_begin = optimizer.begin_frame

    def begin_frame():
        generations.append(optimizer.generations)  # those of the frame before (0 before the first)
        original_begin()
        assert optimizer.generations == 0  # a fresh evolution strategy each frame

    optimizer.begin_frame = begin_frame
    hand_fit_env.track(env, optimizer, 250, seed=1, max_frames=2)
    generations.append(optimizer.generations)
    assert generations[0] == 0
    with pytest.raises(AttributeError):
        optimizer.generations = 0  # read-only
    assert generations[1:] == [250 // CMA_DEFAULT_POPSIZE] * 2  # 19 full generations, the 3 left over not told


@needs_cma
@pytest.mark.parametrize(("budget", "popsize", "expected"), [
    (1801, None, [13] * 138 + [7]),
    (1800, None, [13] * 138 + [6]),
    (130, None, [13] * 10),  # divisible: no remainder batch
    (101, 10, [10] * 10 + [1]),
    (5, None, [5]),  # budget below the default popsize: one generation of the whole budget
    (2, None, [2]),
])
def test_cma_batches_follow_the_budget(hand, budget, popsize, expected):
    optimizer = CMAES(popsize=popsize)
    sizes, asked = drive(optimizer, hand, budget, 2)
    assert sizes == [expected, expected]
    full = budget // min(popsize or CMA_DEFAULT_POPSIZE, budget)
    assert optimizer.generations == full
    assert np.all(asked >= hand.lower) and np.all(asked <= hand.upper)


@needs_ng
@pytest.mark.parametrize(("budget", "batch", "expected"), [(50, 7, [7] * 7 + [1]), (20, 60, [20]), (120, 60, [60, 60])])
def test_nevergrad_batches_follow_the_budget(hand, budget, batch, expected):
    sizes, _ = drive(optimizers.make("ng:TwoPointsDE", batch=batch), hand, budget, 2)
    assert sizes == [expected, expected]


@needs_cma
def test_cma_refuses_a_budget_below_one_generation(hand):
    optimizer = CMAES()
    with pytest.raises(ValueError, match="at least 2"):
        optimizer.start(SearchSpace.of(hand), hand.rest_pose, 1, np.random.default_rng(0))


# ----------------------------------------------------------------------------------- 2. determinism
@pytest.mark.parametrize("name", ALL_METHODS)
def test_same_seed_same_run_other_seed_other_run(env, name):
    def run(seed):
        return hand_fit_env.track(env, optimizers.make(name), 130, seed=seed, max_frames=2)

    first, again, other = run(3), run(3), run(4)
    np.testing.assert_array_equal(first.estimates, again.estimates)
    np.testing.assert_array_equal(first.matching_error, again.matching_error)
    assert not np.array_equal(first.estimates, other.estimates)


@pytest.fixture
def global_numpy_state():
    """Tests that seed NumPy's global generator leave it as they found it."""
    state = np.random.get_state()  # noqa: NPY002  (the legacy global generator is the subject)
    yield
    np.random.set_state(state)  # noqa: NPY002


@pytest.mark.parametrize("name", ALL_METHODS)
def test_the_run_does_not_depend_on_numpys_global_generator(hand, name, global_numpy_state):
    def run(global_seed):
        np.random.seed(global_seed)  # noqa: NPY002
        _, asked = drive(optimizers.make(name), hand, 90, 2, seed=7)
        return asked

    np.testing.assert_array_equal(run(1), run(2))


@needs_cma
def test_cma_leaves_numpys_global_generator_alone(env, hand, global_numpy_state):
    np.random.seed(2024)  # noqa: NPY002
    before = np.random.get_state()  # noqa: NPY002
    hand_fit_env.track(env, optimizers.make("cma"), 60, seed=0, max_frames=2)
    drive(CMAES(popsize=7), hand, 50, 2)
    after = np.random.get_state()  # noqa: NPY002
    assert before[0] == after[0] and before[2:] == after[2:]
    np.testing.assert_array_equal(before[1], after[1])


# ------------------------------------------------------------------------------------------- 3. bounds
@pytest.mark.parametrize("name", ALL_METHODS)
def test_asked_poses_stay_in_bounds_when_started_on_the_bounds(hand, name):
    """Starting on a corner of the box (half the DOF at ``lower``, half at ``upper``), half of every
    unconstrained Gaussian sample would leave it."""
    lower, upper = np.asarray(hand.lower), np.asarray(hand.upper)
    corner = np.where(np.arange(hand.dim) % 2 == 0, lower, upper)
    optimizer = optimizers.make(name)
    sizes, asked = drive(optimizer, hand, 150, 2, initial=corner)
    assert sum(sizes[0]) == sum(sizes[1]) == 150
    assert np.all(np.isfinite(asked))
    assert np.all(asked >= lower) and np.all(asked <= upper)
    estimate = optimizer.estimate()
    assert np.all(estimate >= lower) and np.all(estimate <= upper)


@pytest.mark.parametrize("name", ALL_METHODS)
def test_asked_poses_stay_in_a_narrow_box(hand, name):
    """A box 8 units wide around the start, 2-4 transition std devs: many samples would fall outside."""
    rest = np.asarray(hand.rest_pose)
    lower = np.maximum(rest - 4.0, hand.lower)
    upper = np.minimum(rest + 4.0, hand.upper)
    optimizer = optimizers.make(name)
    optimizer.start(SearchSpace(lower, upper, tuple(hand.dof_names), hand.finger_dofs), rest, 120,
                    np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(2):
        optimizer.begin_frame()
        while not optimizer.frame_done():
            poses = optimizer.ask()
            assert poses.ndim == 2 and poses.shape[1] == hand.dim
            assert np.all(poses >= lower) and np.all(poses <= upper)
            optimizer.tell(rng.random(poses.shape[0]))


def test_track_rejects_an_out_of_bounds_ask(env):
    """The guard the bounds tests rely on: a method that leaves the box fails the run."""

    class Escapes(GaussianPSO):
        def ask(self):
            poses = np.array(super().ask())
            poses[0, 0] = 1e9
            return poses

    with pytest.raises(OptimizerError, match="outside"):
        hand_fit_env.track(env, Escapes(), 60, seed=0, max_frames=1)


# ------------------------------------------------------------------------------- 4. cma's arguments
@needs_cma
@pytest.mark.parametrize("option", CMAES.RESERVED_OPTIONS)
def test_cma_refuses_options_it_sets_itself(option):
    with pytest.raises(ValueError, match=option):
        optimizers.make("cma", options={option: None})


@needs_cma
def test_cma_refuses_bounds_with_the_reason():
    with pytest.raises(ValueError, match=r"bounds.*popsize=, sigma= and sigma_scale="):
        CMAES(options={"bounds": [np.zeros(26), np.ones(26)], "CMA_diagonal": True})


@needs_cma
def test_cma_accepts_other_pycma_options(hand):
    optimizer = optimizers.make("cma", options={"CMA_diagonal": True, "CMA_elitist": True})
    sizes, asked = drive(optimizer, hand, 40, 1)
    assert sizes == [[13, 13, 13, 1]]
    assert optimizer.params()["options"] == {"CMA_diagonal": True, "CMA_elitist": True}
    assert np.all(asked >= hand.lower) and np.all(asked <= hand.upper)


@needs_cma
@pytest.mark.parametrize("sigma", [0.0, np.r_[np.ones(25), 0.0]])
def test_cma_refuses_a_zero_sigma(env, hand, sigma):
    optimizer = CMAES(sigma=sigma)  # >= 0 passes the early check; cma needs > 0 for every DOF
    with pytest.raises(ValueError, match="sigma > 0"):
        optimizer.start(SearchSpace.of(hand), hand.rest_pose, 1800, np.random.default_rng(0))
    with pytest.raises(ValueError, match="sigma > 0"):
        hand_fit_env.track(env, CMAES(sigma=sigma), 60, seed=0, max_frames=1)


@needs_cma
@pytest.mark.parametrize("kwargs", [{"sigma": -1.0}, {"sigma": [np.nan]}, {"popsize": 1}, {"popsize": 2.5},
                                    {"sigma_scale": 0.0}, {"sigma_scale": -1.0}])
def test_cma_refuses_bad_arguments_when_made(kwargs):
    with pytest.raises(ValueError):
        CMAES(**kwargs)


@needs_cma
def test_cma_sigma_of_the_wrong_length_is_refused_at_start(hand):
    with pytest.raises(ValueError, match=r"\(26,\)"):
        CMAES(sigma=np.ones(5)).start(SearchSpace.of(hand), hand.rest_pose, 1800, np.random.default_rng(0))


@needs_cma
def test_cma_tell_checks_the_number_of_errors(hand):
    optimizer = CMAES()
    optimizer.start(SearchSpace.of(hand), hand.rest_pose, 60, np.random.default_rng(0))
    optimizer.begin_frame()
    asked = optimizer.ask()
    with pytest.raises(ValueError, match=r"\(13,\)"):
        optimizer.tell(np.ones(asked.shape[0] - 1))


# ------------------------------------------------------------------------------- 5. nevergrad names
@needs_ng
def test_unknown_nevergrad_name_suggests_close_matches():
    with pytest.raises(ValueError) as info:
        optimizers.make("ng:twopointsde")
    message = str(info.value)
    assert "hand-fit bench --list ng" in message
    assert "ng:TwoPointsDE" in message
    assert "'twopointsde'" in message


@needs_ng
def test_unknown_nevergrad_name_without_a_close_match():
    with pytest.raises(ValueError, match="hand-fit bench --list ng") as info:
        NevergradOptimizer("Zzzzzzzzzzzzzzzzzzzzzz")
    assert "close matches" not in str(info.value)


def test_a_family_prefix_alone_names_no_member():
    with pytest.raises(ValueError, match=r"'ng:' names no member of the 'ng' family; use ng:<name>"):
        optimizers.make("ng:")


def test_is_known():
    assert optimizers.is_known("ng:Anything")  # the family says later whether the member exists
    assert optimizers.is_known("ng:NGOpt")
    assert optimizers.is_known("cma") and optimizers.is_known("pso")
    assert not optimizers.is_known("nope")
    assert not optimizers.is_known("ng:")
    assert not optimizers.is_known("ng")
    assert not optimizers.is_known("zz:Foo")


def test_unknown_name_lists_the_families():
    with pytest.raises(ValueError, match=r"unknown optimizer 'nope'.*cma.*ng:<name>"):
        optimizers.make("nope")


@needs_ng
def test_nevergrad_params_and_name(hand):
    optimizer = optimizers.make("ng:OnePlusOne", batch=12, sigma=1.5)
    assert isinstance(optimizer, NevergradOptimizer)
    assert optimizer.name == "ng:OnePlusOne"
    params = optimizer.params()
    assert params["optimizer"] == "OnePlusOne" and params["batch"] == 12 and params["sigma"] == 1.5
    json.dumps(params)
    sizes, _ = drive(optimizer, hand, 30, 1)
    assert sizes == [[12, 12, 6]]


@needs_ng
@pytest.mark.parametrize("kwargs", [{"batch": 0}, {"batch": 1.5}, {"sigma": -1.0}])
def test_nevergrad_refuses_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        NevergradOptimizer("NGOpt", **kwargs)


@needs_ng
def test_nevergrad_refuses_a_zero_sigma(hand):
    optimizer = NevergradOptimizer("NGOpt", sigma=np.r_[np.ones(25), 0.0])
    with pytest.raises(ValueError, match="ng:NGOpt needs sigma > 0"):
        optimizer.start(SearchSpace.of(hand), hand.rest_pose, 1800, np.random.default_rng(0))


# ------------------------------------------------------------------------------- 6. a missing extra
def test_cma_without_pycma_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma -> ImportError
    with pytest.raises(ImportError, match=r"'cma' needs the 'cma' package") as info:
        optimizers.make("cma")
    assert EXTRA in str(info.value)


def test_nevergrad_without_nevergrad_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "nevergrad", None)
    with pytest.raises(ImportError, match=r"'ng:NGOpt' needs the 'nevergrad' package") as info:
        optimizers.make("ng:NGOpt")
    assert EXTRA in str(info.value)


def test_import_extra():
    assert import_extra("json", "whatever") is json
    with pytest.raises(ImportError, match=r"optimizer 'x' needs the 'no_such_module_here' package: "
                                          r"pip install 'hand-fit-env\[special\]'"):
        import_extra("no_such_module_here", "x", extra="special")


@needs_cma
def test_serial_blas_without_threadpoolctl_is_a_no_op(monkeypatch, hand):
    monkeypatch.setitem(sys.modules, "threadpoolctl", None)
    serial = SerialBLAS()
    with serial():
        pass
    sizes, _ = drive(CMAES(), hand, 26, 1)  # cma still runs
    assert sizes == [[13, 13]]


# ------------------------------------------------------------------------------- 7. shared pieces
def test_best_of_frame_keeps_the_lowest_error():
    best = BestOfFrame(np.zeros(2))
    np.testing.assert_array_equal(best.pose, [0.0, 0.0])
    assert best.error == np.inf
    best.update(np.array([[1.0, 1.0], [2.0, 2.0]]), np.array([0.5, 0.3]))
    np.testing.assert_array_equal(best.pose, [2.0, 2.0])
    best.update(np.array([[3.0, 3.0]]), np.array([0.4]))  # worse: kept
    np.testing.assert_array_equal(best.pose, [2.0, 2.0])
    best.update(np.array([[4.0, 4.0]]), np.array([0.3]))  # a tie does not replace
    np.testing.assert_array_equal(best.pose, [2.0, 2.0])
    poses = np.array([[5.0, 5.0]])
    best.update(poses, np.array([0.1]))
    poses[0, 0] = -1.0  # a copy, not a view of the caller's array
    np.testing.assert_array_equal(best.pose, [5.0, 5.0])
    assert best.error == 0.1


def test_check_told_and_check_positive_sigma():
    np.testing.assert_array_equal(check_told([1, 2, 3], 3), [1.0, 2.0, 3.0])
    assert check_told([1, 2, 3], 3).dtype == np.float64
    with pytest.raises(ValueError, match=r"expects \(3,\) errors.*\(2,\)"):
        check_told([1, 2], 3)
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        check_told(np.ones((2, 3)), 3)
    sigma = np.array([1.0, 2.0])
    assert check_positive_sigma(sigma, "x") is sigma
    with pytest.raises(ValueError, match="x needs sigma > 0"):
        check_positive_sigma(np.array([1.0, 0.0]), "x")


# ------------------------------------------------------------------------------ 8. the family registry
def _toy_family(member: str, **params):
    if member != "ok":
        raise ValueError(f"toy has no member {member!r}")
    return GaussianPSO(**params)


@pytest.mark.parametrize("prefix", ["", "a:b", ":", "ng:", 3, None])
def test_register_family_refuses_bad_prefixes(restore_registries, prefix):
    with pytest.raises(ValueError, match="prefix must be a non-empty string without ':'"):
        optimizers.register_family(prefix, _toy_family, "toy")


def test_register_family_refuses_a_factory_that_is_not_callable(restore_registries):
    with pytest.raises(TypeError, match="callable"):
        optimizers.register_family("toy", "not a factory", "toy")
    assert "toy" not in optimizers.families()


def test_register_family_overwrite_rule(restore_registries):
    optimizers.register_family("toy", _toy_family, "first")
    with pytest.raises(ValueError, match="already registered; pass overwrite=True"):
        optimizers.register_family("toy", _toy_family, "second")
    assert optimizers.families()["toy"] == "first"
    optimizers.register_family("toy", _toy_family, "second", overwrite=True)
    assert optimizers.families()["toy"] == "second"
    with pytest.raises(ValueError, match="already registered"):
        optimizers.register_family("ng", _toy_family, "not nevergrad")
    assert "nevergrad" in optimizers.families()["ng"]


def test_a_registered_family_makes_its_members(restore_registries):
    optimizers.register_family("toy", _toy_family, "a toy family")
    assert list(optimizers.families()) == sorted(optimizers.families())
    assert optimizers.is_known("toy:anything") and not optimizers.is_known("toy:")
    made = optimizers.make("toy:ok", particles=7)
    assert isinstance(made, GaussianPSO) and made.name == "toy:ok"
    with pytest.raises(ValueError, match="toy has no member 'other'"):
        optimizers.make("toy:other")
    with pytest.raises(ValueError, match="names no member"):
        optimizers.make("toy:")
    # an exact registered name wins over the family
    optimizers.register("toy:special", lambda: GaussianPSO())
    assert optimizers.make("toy:special").name == "toy:special"
    # a family factory must return an Optimizer
    optimizers.register_family("bad", lambda member: object(), "returns junk")
    with pytest.raises(TypeError, match="not an optimizers.Optimizer"):
        optimizers.make("bad:x")


def test_one_record_per_name(restore_registries):
    record = registry.spec("psopf-refine")
    assert isinstance(record, registry.OptimizerSpec) and record.name == "psopf-refine"
    assert record.origin == "registered" and record.description == optimizers.describe("psopf-refine")
    assert record.load() is optimizers.RefinedPSOPF
    with pytest.raises(AttributeError):  # frozen: a name's record is replaced, never edited
        record.description = "other"
    member = registry.spec("ng:NGOpt")
    assert member.origin == "family ng" == optimizers.origin("ng:NGOpt")
    assert member.description == optimizers.families()["ng"] == optimizers.describe("ng:NGOpt")
    optimizers.register("toy-pso", GaussianPSO, description="a toy")
    assert registry._REGISTRY["toy-pso"] == registry.OptimizerSpec("toy-pso", GaussianPSO, "a toy", "registered")
    optimizers.register("toy-pso", GaussianPSO, overwrite=True)  # a new record: the old description goes with it
    assert optimizers.describe("toy-pso").startswith("GaussianPSO: Single-hypothesis Gaussian PSO tracker")
    optimizers.unregister("toy-pso")
    assert "toy-pso" not in registry._REGISTRY
    optimizers.register_family("toy", _toy_family, "a toy family")
    assert registry._FAMILIES["toy"] == registry.FamilySpec("toy", _toy_family, "a toy family")
    for unknown in ("nope", "toy"):
        with pytest.raises(ValueError, match=f"unknown optimizer '{unknown}'"):
            optimizers.origin(unknown)
        with pytest.raises(ValueError, match=f"unknown optimizer '{unknown}'"):
            optimizers.describe(unknown)


def test_the_registry_fixture_cleans_up():
    assert "toy" not in optimizers.families() and "bad" not in optimizers.families()
    assert "ng" in optimizers.families()
    assert "toy:special" not in optimizers.available()


# ------------------------------------------------------------------------------------- 9. the bench CLI
@needs_ng
def test_bench_list_ng_prints_every_nevergrad_name(capsys):
    import nevergrad

    assert main(["bench", "--list", "ng"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines and all(line.startswith("ng:") for line in lines)
    assert "ng:NGOpt" in lines and "ng:TwoPointsDE" in lines
    assert lines == sorted(f"ng:{name}" for name in nevergrad.optimizers.registry)


@needs_cma
def test_bench_list_shows_cma_and_the_family(capsys):
    assert main(["bench", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    cma_line = [line for line in lines if line.split()[0] == "cma"]
    assert len(cma_line) == 1 and "CMA-ES" in cma_line[0] and "cannot be made" not in cma_line[0]
    assert "unavailable" not in cma_line[0]
    family = [line for line in lines if line.startswith("ng:<name>")]
    assert len(family) == 1 and "hand-fit bench --list ng" in family[0]
    prior = [line for line in lines if line.startswith("prior:<name>")]
    assert len(prior) == 1 and "motion prior" in prior[0] and "--list prior" not in prior[0]  # no such listing


def test_bench_list_says_which_extra_is_missing(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "cma", None)
    assert main(["bench", "--list"]) == 0
    cma_line = next(line for line in capsys.readouterr().out.splitlines() if line.split()[0] == "cma")
    assert "unavailable" in cma_line and "hand-fit-env[baselines]" in cma_line


def test_bench_list_ng_without_nevergrad_is_a_usage_error(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "nevergrad", None)
    with pytest.raises(SystemExit) as info:
        main(["bench", "--list", "ng"])
    assert info.value.code == 2
    assert EXTRA in capsys.readouterr().err


@needs_ng
def test_bench_refuses_an_unknown_nevergrad_member(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", *run_bench(["--methods", "pso,ng:Foo"], tmp_path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "ng:Foo" in err and "'Foo'" in err and "hand-fit bench --list ng" in err
    assert not (tmp_path / "jobs").exists()


def test_bench_refuses_an_unknown_name(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", *run_bench(["--methods", "pso,zz:Foo"], tmp_path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "methods: unknown ['zz:Foo']" in err and "ng:<name>" in err


def test_bench_without_pycma_names_the_extra(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "cma", None)
    with pytest.raises(SystemExit) as info:
        main(["bench", *run_bench(["--methods", "cma"], tmp_path)])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "method cma" in err and EXTRA in err


@needs_cma
def test_bench_refuses_cma_at_a_budget_of_one(tmp_path, capsys):
    argv = run_bench(["--methods", "cma"], tmp_path)
    argv[argv.index("--evaluations-per-frame") + 1] = "1"
    with pytest.raises(SystemExit) as info:
        main(["bench", *argv])
    assert info.value.code == 2
    assert "cma needs at least 2 evaluations per frame" in capsys.readouterr().err


@needs_cma
@needs_ng
def test_bench_runs_the_baselines(tmp_path):
    assert main(["bench", *run_bench(["--methods", "cma,ng:OnePlusOne"], tmp_path)]) == 0
    names = sorted(p.name for p in (tmp_path / "jobs").glob("*.npz"))
    assert len(names) == 2 and any("cma" in n for n in names) and any("OnePlusOne" in n for n in names)
    rows = json.loads((tmp_path / "summary.json").read_text())["rows"]
    assert sorted(r["method"] for r in rows) == ["cma", "ng:OnePlusOne"]
    assert all(r["evaluations_used_per_frame"] == 60 for r in rows)


@pytest.mark.parametrize("name", ALL_METHODS + ["pf", "pso", "psopf", "psopf-refine", "psopf-es"])
def test_an_optimizer_pickled_mid_frame_continues_identically(name):
    import pickle

    from hand_fit_env import HandModel

    hand = HandModel()
    space = SearchSpace.of(hand)

    def score(poses):
        return np.sum((poses - hand.rest_pose - 2.0) ** 2, axis=1)

    optimizer = optimizers.make(name)
    optimizer.start(space, hand.rest_pose, 400, np.random.default_rng(0))
    optimizer.begin_frame()
    optimizer.tell(score(optimizer.ask()))
    copy = pickle.loads(pickle.dumps(optimizer))
    for _ in range(3):
        if optimizer.frame_done():
            break
        asked, asked_copy = optimizer.ask(), copy.ask()
        np.testing.assert_array_equal(asked_copy, asked)
        optimizer.tell(score(asked))
        copy.tell(score(asked_copy))
    np.testing.assert_array_equal(copy.estimate(), optimizer.estimate())
