"""Where the tracking error on the noisy sequences comes from: the search, or the objective?

Measures, for each noisy sequence (the suite's four ``*-noisy`` sequences and, by default, one
shape-mismatch one), with the ray caster at 320 x 240 (the command line's camera) and
``--evaluations-per-frame`` evaluations per frame, per method and seed:

a. **Estimate against truth.** The sequence is tracked with :func:`optimizers.track`; the committed estimates
   are then replayed through a new environment reset with the same seed, so every frame is the same noisy
   frame and the previous estimate is the tracker's own (each replayed ``env.step`` must reproduce the
   tracker's ``E``; mismatches are counted). On each frame ``env.evaluate_terms`` scores the estimate and the
   ground-truth pose: ``E``, ``Ed``, ``Es``, ``Em`` (eq. 1). ``Em`` at the truth is taken against the
   **tracker's previous estimate**, which is what the search sees. A frame is a *search failure* where
   ``E(estimate) > E(truth)`` (the search missed a pose the objective prefers), *objective misleads* where
   ``E(estimate) <= E(truth)`` and the joint-angle error exceeds ``--large-error-deg``, else *fine*. The
   same split with the data terms alone (``Ed + lambda_s Es``) checks that ``Em`` does not decide it. The
   estimate with the truth's DIP angles put in is scored too: where that lowers ``E``, the search missed the
   distal joints; where it does not, the objective (given the estimate's other joints) holds them where they are.
b. **Truth-started search.** On each frame, ``--local-evaluations`` evaluations of the project's own search
   (:class:`optimizers.RefinedPSOPF`: one swarm iteration seeded at the truth, the elite particle on the truth
   itself, then its per-DOF parabolic refinement) started AT the truth, on the same frame and previous
   estimate: how far it drifts from the truth (joint-angle error, per joint group) and how much lower ``E``
   is there than at the truth; and the same search started at the estimate (does more refinement reach the
   truth's ``E``?). It is also run with the truth as the previous estimate ("truth-previous": an ideal tracker).
c. **Noise ablation.** The sequence's frames regenerated with each :class:`~hand_fit_env.noise.SensorNoise`
   component switched off (``no-*``), with one component on (``only-*``) and with none (``clean``), tracked
   again with ``--ablation-method``: mean joint-angle error and ``E`` at the truth per variant. The same
   seed gives the same noise draws in every variant (edge dropout is switched off as a probability of
   ``1e-12``, as measured; ``SensorNoise`` now keeps the holes' draws at 0 too).

Results go to ``--out``: ``frames.csv`` (one row per replayed frame), ``ablation.csv``, ``summary.json``,
``tables.md`` (the Markdown tables also printed), and ``tracks/`` (the tracking results, reused by a rerun).

Run (20 minutes on 2 cores with the defaults; a rerun reuses `--out`/tracks)::

    MUJOCO_GL=egl python scripts/noise_diagnosis.py --threads 1 --out /tmp/noise-diagnosis
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import hand_fit_env
import optimizers
from hand_fit_env import TrackResult
from hand_fit_env.model import HandModel
from hand_fit_env.noise import SensorNoise
from hand_fit_env.sequences import SUITE, SyntheticSequence
from hand_fit_env.settings import CLI_DEFAULTS, EnvSettings
from optimizers import RefinedPSOPF, SearchSpace

NOISY_SEQUENCES = tuple(name for name in SUITE if name.endswith("-noisy"))
#: edge dropout "off": never drops a pixel but draws the same random numbers as the default
EDGE_OFF = 1e-12
COMPONENTS = {
    "axial": {"axial_sigma_mm": 0.0, "axial_sigma_growth_mm_per_m2": 0.0},
    "quantisation": {"disparity_step_px": 0.0},
    "edge": {"edge_dropout": EDGE_OFF},
    "holes": {"holes_per_frame": 0.0},
}
VARIANTS = ("full", *(f"no-{c}" for c in COMPONENTS), "clean", *(f"only-{c}" for c in COMPONENTS))
KINDS = ("search", "objective", "fine")
TERMS = ("E", "Ed", "Es", "Em")
#: a rise of E on the line from the estimate to the truth above this counts as a barrier (part b)
BARRIER = 0.05


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--sequences", nargs="*", default=list(NOISY_SEQUENCES), help="noisy sequences (a, b, c)")
    parser.add_argument("--shape-sequences", nargs="*", default=["fast-motion@shape1-noisy"],
                        help="shape-mismatch sequences for a and b only (none: no argument)")
    parser.add_argument("--methods", nargs="+", default=["psopf-refine", "cma", "psopf"], help="trackers (a, b)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2],
                        help="seeds of the tracker and of the sensor noise")
    parser.add_argument("--evaluations-per-frame", type=int, default=1800, help="tracking budget per frame")
    parser.add_argument("--frames", type=int, default=None, help="track only the first N frames (None: all)")
    parser.add_argument("--local-evaluations", type=int, default=600,
                        help="evaluations of each truth- or estimate-started search (b); 0 skips b")
    parser.add_argument("--large-error-deg", type=float, default=3.0,
                        help="joint-angle error above which a frame with E(estimate) <= E(truth) is 'objective "
                             "misleads'")
    parser.add_argument("--ablation-method", default="psopf-refine", help="tracker of the noise ablation (c)")
    parser.add_argument("--ablation-seeds", nargs="*", type=int, default=None,
                        help="seeds of the ablation (None: --seeds)")
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=VARIANTS,
                        help="noise variants of c (none: skip c)")
    parser.add_argument("--backend", default="raycast", help="renderer")
    parser.add_argument("--threads", type=int, default=1, help="raycast threads per process")
    parser.add_argument("--dropout-rim-px", type=int, default=0,
                        help="the objective variant (hand-fit's --dropout-rim-px); 0: the paper's objective")
    parser.add_argument("--out", type=Path, default=Path("/tmp/noise-diagnosis"), help="results folder")
    return parser.parse_args(argv)


def variant_noise(variant: str) -> SensorNoise | None:
    """The sensor noise of an ablation variant (``None``: clean frames)."""
    if variant == "clean":
        return None
    if variant == "full":
        return SensorNoise()
    how, component = variant.split("-", 1)
    off = COMPONENTS[component] if how == "no" else {k: v for c, kw in COMPONENTS.items() if c != component
                                                     for k, v in kw.items()}
    return replace(SensorNoise(), **off)


def build_sequence(settings: EnvSettings, model: HandModel, name: str, variant: str = "full") -> Any:
    """The suite's sequence ``name``, or its ground truth and shape drawn with ``variant``'s noise."""
    base = settings.replace(sequence=name).load_sequence(model)
    if variant == "full":
        return base
    return SyntheticSequence(base.ground_truth.copy(), name=f"{name}[{variant}]", noise=variant_noise(variant),
                             shape=base.shape)


def tracked(settings: EnvSettings, sequence: Any, method: str, seed: int, args: argparse.Namespace) -> TrackResult:
    """``optimizers.track`` of ``sequence``, read from ``--out/tracks`` where an earlier run wrote it."""
    frames = "all" if args.frames is None else args.frames
    rim = f"__rim{settings.dropout_rim_px}" if settings.dropout_rim_px else ""  # the objective variant's own tracks
    stem = f"{sequence.name}__{method}__s{seed}__e{args.evaluations_per_frame}__f{frames}{rim}"
    path = args.out / "tracks" / f"{stem}.npz"
    if path.exists():
        return TrackResult.load(path)
    env = settings.make_env(sequence)
    try:
        started = time.perf_counter()
        result = hand_fit_env.track(env, optimizers.make(method), args.evaluations_per_frame, seed=seed,
                                  max_frames=args.frames)
        print(f"  tracked {sequence.name} {method} seed {seed}: {result.summary()['joint_angle_error_deg_mean']:.2f}"
              f" deg, {time.perf_counter() - started:.0f} s", flush=True)
    finally:
        env.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    result.save(path)
    return result


def local_search(env: Any, space: SearchSpace, start: np.ndarray, budget: int, rng: np.random.Generator
                 ) -> np.ndarray:
    """The best pose of ``budget`` evaluations of RefinedPSOPF (one swarm iteration, then its refinement)
    started at ``start`` on the environment's current frame and previous estimate."""
    search = RefinedPSOPF(swarm_share=1e-6)  # one iteration of 60 particles, the rest is refinement
    search.start(space, start, budget, rng)
    search.begin_frame()
    spent = 0
    while spent < budget and not search.frame_done():
        poses = np.clip(search.ask(), space.lower, space.upper)
        search.tell(env.evaluate(poses))
        spent += poses.shape[0]
    return search.estimate()


def pose_errors(model: HandModel, pose: np.ndarray, truth: np.ndarray, prefix: str) -> dict[str, float]:
    """Joint-angle error (deg, finger DOF) and the mean absolute error per joint group (deg; mm for
    ``global_translation``) of ``pose`` against ``truth``."""
    out = {f"{prefix}joint_deg": float(model.joint_angle_error_deg(pose, truth))}
    for group, index in model.dof_groups().items():
        out[f"{prefix}{group}"] = float(np.mean(np.abs(pose[index] - truth[index])))
    return out


def score(env: Any, poses: np.ndarray, labels: tuple[str, ...]) -> dict[str, float]:
    """``E, Ed, Es, Em`` of each pose, as ``<term>_<label>``."""
    terms = env.evaluate_terms(np.asarray(poses))
    return {f"{term}_{label}": float(getattr(terms, term)[i]) for i, label in enumerate(labels) for term in TERMS}


def line_barrier(env: Any, estimate: np.ndarray, truth: np.ndarray, error: float) -> float:
    """How far ``E`` rises above ``E(estimate)`` (``error``) on the straight line from the estimate to the truth
    (9 poses between them); <= 0 where the line runs downhill all the way."""
    if np.array_equal(estimate, truth):
        return 0.0
    alphas = np.linspace(0.0, 1.0, 11)[1:-1, None]
    return float(np.max(env.evaluate(estimate + alphas * (truth - estimate))) - error)


def replay(settings: EnvSettings, sequence: Any, result: TrackResult | None, seed: int, local: int,
           context: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per frame: the estimate and the truth scored on the frame the tracker saw (a); the truth- and
    estimate-started searches with ``local`` evaluations each (b; 0: none). ``result`` ``None`` replays the
    truth itself as the committed pose (the truth-previous reference)."""
    truth = sequence.ground_truth
    frames = len(truth) if result is None else result.num_frames
    estimates = truth[:frames] if result is None else result.estimates
    env = settings.make_env(sequence)
    rows, mismatches = [], 0
    try:
        env.reset(seed=seed)
        base = env.unwrapped
        space = SearchSpace.of(base.model)
        dip = base.model.dof_groups()["dip"]
        for t in range(frames):
            row = {**context, "seed": seed, "frame": t}
            true_dip = estimates[t].copy()
            true_dip[dip] = truth[t][dip]
            row.update(score(base, np.stack([estimates[t], truth[t], true_dip]), ("est", "truth", "est_true_dip")))
            row.update(pose_errors(base.model, estimates[t], truth[t], "est_"))
            if local:
                found = [local_search(base, space, start, local, np.random.default_rng([seed, t, k]))
                         for k, start in enumerate((truth[t], estimates[t]))]
                row.update(score(base, np.stack(found), ("loc_truth", "loc_est")))
                row.update(pose_errors(base.model, found[0], truth[t], "loc_truth_"))
                row["loc_est_joint_deg"] = float(base.model.joint_angle_error_deg(found[1], truth[t]))
                row["barrier"] = line_barrier(base, estimates[t], truth[t], row["E_est"])
            info = env.step(estimates[t])[4]
            if result is not None and not np.isclose(info["matching_error"], result.matching_error[t], atol=1e-9):
                mismatches += 1
            rows.append(row)
    finally:
        env.close()
    if mismatches:
        print(f"  WARNING: {sequence.name} {context.get('method')} seed {seed}: {mismatches} replayed frames "
              "did not reproduce the tracker's E", flush=True)
    for row in rows:
        row["replay_mismatches"] = mismatches
    return rows


def classify(rows: list[dict[str, Any]], weights: Any, large_error_deg: float) -> None:
    """Add ``kind`` (search / objective / fine), the same with data terms only (``kind_data``), and ``dE``."""
    for row in rows:
        row["dE"] = row["E_est"] - row["E_truth"]
        data = {k: weights.lambda_d * row[f"Ed_{k}"] + weights.lambda_s * row[f"Es_{k}"] for k in ("est", "truth")}
        row["dE_data"] = data["est"] - data["truth"]
        for key, delta in (("kind", row["dE"]), ("kind_data", row["dE_data"])):
            row[key] = "search" if delta > 0 else "objective" if row["est_joint_deg"] > large_error_deg else "fine"


def mean(rows: list[dict[str, Any]], key: str) -> float:
    values = [row[key] for row in rows if key in row]
    return float(np.mean(values)) if values else float("nan")


def share(rows: list[dict[str, Any]], test: Any) -> float:
    return float(np.mean([bool(test(row)) for row in rows])) if rows else float("nan")


def grouped(rows: list[dict[str, Any]], *keys: str) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    return groups


def table(headers: list[str], body: list[list[Any]]) -> str:
    """A Markdown table; floats with 3 significant decimals."""
    def cell(value: Any) -> str:
        return f"{value:.3g}" if isinstance(value, float) and abs(value) < 1 else (
            f"{value:.2f}" if isinstance(value, float) else str(value))
    lines = ["| " + " | ".join(headers) + " |", "|" + " --- |" * len(headers)]
    lines += ["| " + " | ".join(cell(v) for v in line) + " |" for line in body]
    return "\n".join(lines)


GROUP_LABELS = {"dip": "dip", "pip": "pip", "mcp_flex": "mcp flex", "mcp_abd": "mcp abd", "thumb": "thumb",
                "global_rotation": "rot (deg)", "global_translation": "trans (mm)"}


def table_a(rows: list[dict[str, Any]], weights: Any) -> tuple[str, list[dict[str, Any]]]:
    """Per sequence and method: the frame kinds, the mean term differences estimate - truth."""
    data = []
    for (sequence, method), group in grouped(rows, "sequence", "method").items():
        total = sum(r["est_joint_deg"] for r in group)
        data.append({
            "sequence": sequence, "method": method, "frames": len(group), "joint_deg": mean(group, "est_joint_deg"),
            "E_est": mean(group, "E_est"), "E_truth": mean(group, "E_truth"),
            **{f"{k}_pct": 100 * share(group, lambda r, k=k: r["kind"] == k) for k in KINDS},
            "search_data_only_pct": 100 * share(group, lambda r: r["kind_data"] == "search"),
            "dE": mean(group, "dE"), "dEd": float(np.mean([r["Ed_est"] - r["Ed_truth"] for r in group])),
            "dEs_weighted": weights.lambda_s * float(np.mean([r["Es_est"] - r["Es_truth"] for r in group])),
            "dEm_weighted": weights.lambda_m * float(np.mean([r["Em_est"] - r["Em_truth"] for r in group])),
            "joint_error_share_search_pct": 100 * sum(r["est_joint_deg"] for r in group if r["kind"] == "search")
            / total if total else float("nan"),
            "objective_above_near_truth_pct": 100 * share(
                [r for r in group if r["kind"] == "objective"], lambda r: r["E_est"] > r.get("E_loc_truth", np.inf)),
            "true_dip_lower_pct": 100 * share(group, lambda r: r["E_est_true_dip"] < r["E_est"]),
        })
    headers = ["sequence", "method", "frames", "joint err (deg)", "E(est)", "E(truth)", "search failure %",
               "objective misleads %", "fine %", "search failure % (Ed+Es only)", "mean dE", "mean dEd",
               "mean ls dEs", "mean lm dEm", "joint-error share in search-failure frames %",
               "objective-misleads frames with E(est) > min E near truth (b) %",
               "frames where the truth's DIP angles lower E(est) %"]
    keys = ["sequence", "method", "frames", "joint_deg", "E_est", "E_truth", "search_pct", "objective_pct",
            "fine_pct", "search_data_only_pct", "dE", "dEd", "dEs_weighted", "dEm_weighted",
            "joint_error_share_search_pct", "objective_above_near_truth_pct", "true_dip_lower_pct"]
    return table(headers, [[d[k] for k in keys] for d in data]), data


def table_groups(rows: list[dict[str, Any]], prefix: str, split: bool) -> tuple[str, list[dict[str, Any]]]:
    """Mean error per joint group of the poses ``<prefix>*`` per sequence and method, and per frame kind."""
    groups = list(GROUP_LABELS)
    data = []
    for (sequence, method), group in grouped(rows, "sequence", "method").items():
        parts = [("all", group)] + ([(k, [r for r in group if r["kind"] == k]) for k in KINDS] if split else [])
        for kind, part in parts:
            if part:
                data.append({"sequence": sequence, "method": method, "kind": kind,
                             "frames_pct": 100 * len(part) / len(group), "joint_deg": mean(part, f"{prefix}joint_deg"),
                             **{g: mean(part, f"{prefix}{g}") for g in groups}})
    headers = ["sequence", "method", "kind", "frames %", "joint err (deg)", *GROUP_LABELS.values()]
    body = [[d["sequence"], d["method"], d["kind"], d["frames_pct"], d["joint_deg"], *(d[g] for g in groups)]
            for d in data]
    return table(headers, body), data


def table_b(rows: list[dict[str, Any]]) -> tuple[str, list[dict[str, Any]]]:
    """Per sequence and previous estimate: the truth-started search's drift and E, the estimate-started one's."""
    data = []
    for (sequence, method), group in grouped(rows, "sequence", "method").items():
        drift = np.array([r["loc_truth_joint_deg"] for r in group])
        data.append({
            "sequence": sequence, "previous": method, "E_truth": mean(group, "E_truth"),
            "E_near_truth": mean(group, "E_loc_truth"),
            "E_drop": float(np.mean([r["E_truth"] - r["E_loc_truth"] for r in group])),
            "drift_joint_deg": float(drift.mean()), "drift_joint_deg_p90": float(np.percentile(drift, 90)),
            **{f"drift_{g}": mean(group, f"loc_truth_{g}") for g in GROUP_LABELS},
            "E_est": mean(group, "E_est"), "est_joint_deg": mean(group, "est_joint_deg"),
            "E_est_refined": mean(group, "E_loc_est"), "est_refined_joint_deg": mean(group, "loc_est_joint_deg"),
            "est_above_near_truth_pct": 100 * share(group, lambda r: r["E_est"] > r["E_loc_truth"]),
            "refined_below_truth_pct": 100 * share(group, lambda r: r["E_loc_est"] <= r["E_truth"]),
            "barrier_median": float(np.median([r["barrier"] for r in group])),
            "barrier_pct": 100 * share(group, lambda r: r["barrier"] > BARRIER),
        })
    headers = ["sequence", "previous estimate", "E(truth)", "min E near truth", "E drop", "drift joint (deg)",
               "drift p90 (deg)", *(f"drift {v}" for v in GROUP_LABELS.values()), "E(est)", "est joint (deg)",
               "E(est refined)", "est refined joint (deg)", "E(est) > min near truth %",
               "E(est refined) <= E(truth) %", "median barrier est->truth",
               f"barrier > {BARRIER} %"]
    keys = ["sequence", "previous", "E_truth", "E_near_truth", "E_drop", "drift_joint_deg", "drift_joint_deg_p90",
            *(f"drift_{g}" for g in GROUP_LABELS), "E_est", "est_joint_deg", "E_est_refined",
            "est_refined_joint_deg", "est_above_near_truth_pct", "refined_below_truth_pct", "barrier_median",
            "barrier_pct"]
    return table(headers, [[d[k] for k in keys] for d in data]), data


def table_c(rows: list[dict[str, Any]], sequences: list[str]) -> tuple[str, list[dict[str, Any]]]:
    """Per noise variant: mean joint error per sequence (+- sd over seeds) and over sequences, E at the truth."""
    data = []
    for (variant,), group in grouped(rows, "variant").items():
        entry: dict[str, Any] = {"variant": variant}
        for sequence in sequences:
            runs = grouped([r for r in group if r["sequence"] == sequence], "seed")
            per_seed = [mean(part, "est_joint_deg") for part in runs.values()]
            entry[sequence] = float(np.mean(per_seed)) if per_seed else float("nan")
            entry[f"{sequence}_sd"] = float(np.std(per_seed)) if per_seed else float("nan")
        entry["mean"] = float(np.nanmean([entry[s] for s in sequences]))
        entry.update({"E_truth": mean(group, "E_truth"), "Ed_truth": mean(group, "Ed_truth"),
                      "Es_truth": mean(group, "Es_truth"), "E_est": mean(group, "E_est"),
                      "search_pct": 100 * share(group, lambda r: r["kind"] == "search")})
        data.append(entry)
    headers = ["variant", *sequences, "mean over sequences", "E(truth)", "Ed(truth)", "Es(truth)", "E(est)",
               "search failure %"]
    body = [[d["variant"], *(f"{d[s]:.2f} ± {d[s + '_sd']:.2f}" for s in sequences), d["mean"], d["E_truth"],
             d["Ed_truth"], d["Es_truth"], d["E_est"], d["search_pct"]] for d in data]
    return table(headers, body), data


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    keys = list(dict.fromkeys(k for row in rows for k in row))
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


def diagnose(settings: EnvSettings, model: HandModel, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Parts a and b: every sequence, seed and method tracked and replayed, plus the truth-previous replay."""
    rows: list[dict[str, Any]] = []
    for name in [*args.sequences, *args.shape_sequences]:
        sequence = build_sequence(settings, model, name)
        for seed in args.seeds:
            started = time.perf_counter()
            if args.local_evaluations:
                rows += replay(settings, sequence, None, seed, args.local_evaluations,
                               {"sequence": name, "variant": "full", "method": "truth-previous"})
            for method in args.methods:
                result = tracked(settings, sequence, method, seed, args)
                rows += replay(settings, sequence, result, seed, args.local_evaluations,
                               {"sequence": name, "variant": "full", "method": method})
            print(f"{name} seed {seed}: replays done, {time.perf_counter() - started:.0f} s", flush=True)
    return rows


def ablate(settings: EnvSettings, model: HandModel, args: argparse.Namespace) -> list[dict[str, Any]]:
    """Part c: each noise variant tracked with the ablation method and replayed (no local searches)."""
    rows: list[dict[str, Any]] = []
    seeds = args.seeds if args.ablation_seeds is None else args.ablation_seeds
    for name in args.sequences:
        for variant in args.variants:
            sequence = build_sequence(settings, model, name, variant)
            for seed in seeds:
                result = tracked(settings, sequence, args.ablation_method, seed, args)
                rows += replay(settings, sequence, result, seed, 0,
                               {"sequence": name, "variant": variant, "method": args.ablation_method})
        print(f"{name}: ablation done", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    settings = CLI_DEFAULTS.replace(backend=args.backend, tessellation=None, threads=args.threads,
                                    dropout_rim_px=args.dropout_rim_px)
    model = HandModel(settings.model_path, settings.shape)
    weights = settings.weights
    rows = diagnose(settings, model, args)
    classify(rows, weights, args.large_error_deg)
    ablation = ablate(settings, model, args) if args.variants else []
    classify(ablation, weights, args.large_error_deg)
    tracker_rows = [r for r in rows if r["method"] != "truth-previous"]
    sections, summary = [], {"args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}}
    parts = [("a. estimate against truth (Em at the truth against the tracker's previous estimate)",
              "a_kinds", table_a(tracker_rows, weights)),
             ("a. mean error per joint group by frame kind", "a_groups", table_groups(tracker_rows, "est_", True))]
    if args.local_evaluations:
        parts += [("b. searches started at the truth and at the estimate", "b_local", table_b(rows)),
                  ("b. drift of the truth-started search per joint group", "b_drift",
                   table_groups(rows, "loc_truth_", False))]
    if ablation:
        parts.append((f"c. noise ablation ({args.ablation_method}, mean joint-angle error in deg, +- sd over seeds)",
                      "c_ablation", table_c(ablation, args.sequences)))
    for title, key, (text, data) in parts:
        sections.append(f"### {title}\n\n{text}\n")
        summary[key] = data
    summary["wall_time_s"] = time.perf_counter() - started
    summary["replay_mismatches"] = int(sum(r["replay_mismatches"] for r in rows + ablation if r["frame"] == 0))
    write_csv(args.out / "frames.csv", rows)
    if ablation:
        write_csv(args.out / "ablation.csv", ablation)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    (args.out / "tables.md").write_text("\n".join(sections))
    print("\n".join(sections))
    print(f"wall time {summary['wall_time_s']:.0f} s; results in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
