"""TrackResult: what a tracking run produced, saved as JSON or npz."""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hand_fit_env.files import check_npy_header, write_atomic

#: attribute of :class:`TrackResult` -> the name of its member in saved files (``.json`` key, ``.npz``
#: member), in the order written. The attributes were renamed (one name per quantity, as the env's
#: ``step`` info names it); the files keep the names they had before, so a result written before and
#: after the rename is the same bytes and files written before still load. This table is the one place
#: that maps the two.
_FILE_KEYS = {
    "estimates": "estimates",
    "matching_error": "matching_errors",
    "joint_angle_error_deg": "joint_angle_errors",
    "evaluations": "evaluations",
    "wall_time_s": "wall_time_s",
    "keypoint_errors_mm": "keypoint_errors_mm",
    "relocated_frames": "relocated_frames",
    "anytime": "anytime",
}

#: thresholds (mm) of the fraction-of-frames curve (:meth:`TrackResult.fraction_within_mm`)
CURVE_THRESHOLDS_MM = np.arange(0.0, 81.0)


@dataclass
class TrackResult:
    """Per-frame results of one (method, sequence, seed) run of ``T`` frames and ``D`` DOF.

    Attributes:
        method, sequence, seed: what ran (the registry name, the sequence's name, the seed or ``None``).
        evaluations_per_frame: the budget of each frame (evaluations), as given to ``track``.
        dof_names: the ``D`` pose dimensions' names.
        estimates: ``(T, D)`` committed poses, mm and degrees.
        matching_error: ``(T,)`` ``E`` of each committed pose (the env's ``matching_error``).
        joint_angle_error_deg: ``(T,)`` mean absolute finger-joint error in degrees (the env's
            ``joint_angle_error_deg``), or ``None`` without ground truth.
        evaluations: ``(T,)`` hypotheses scored per frame (at most ``evaluations_per_frame``).
        wall_time_s: ``(T,)`` seconds per frame (search and step), or ``None`` where the
            timing was kept apart (see ``save(..., timing=False)``).
        params: the optimizer's parameters (JSON-friendly).
        keypoint_errors_mm: ``(T, K)`` 3-D distance in mm per frame and known keypoint between the
            estimate's and the true keypoints (the env's ``keypoint_errors_mm``), or ``None`` where the
            sequence has no keypoints.
        keypoint_names: the ``K`` keypoints' names (``[]`` without keypoints).
        relocated_frames: ``(R,)`` int64 the frames re-initialised after a lost track, or ``None`` where the
            tracking did not re-initialise (files without them read as ``None``).
        anytime: ``(M, 3)`` rows ``(frame, evaluations, best E)``: within each frame the best ``E`` scored after
            that many of its evaluations, at each one that improved it (:attr:`optimizers.tracking.TrackRecord.
            anytime`), or ``None`` (files written before it).
        subset_keypoints: the keypoints (among ``keypoint_names``) of a dataset's standard evaluation subset
            (NYU's 14 joints, ICVL's 16, MSRA's 21, those of them with a counterpart of ours), ``[]`` elsewhere.
    """

    method: str
    sequence: str
    seed: int | None
    evaluations_per_frame: int
    dof_names: list[str]
    estimates: np.ndarray
    matching_error: np.ndarray
    joint_angle_error_deg: np.ndarray | None
    evaluations: np.ndarray
    wall_time_s: np.ndarray | None
    params: dict[str, Any] = field(default_factory=dict)
    keypoint_errors_mm: np.ndarray | None = None
    keypoint_names: list[str] = field(default_factory=list)
    relocated_frames: np.ndarray | None = None
    subset_keypoints: list[str] = field(default_factory=list)
    anytime: np.ndarray | None = None

    @property
    def keypoint_error_mm(self) -> np.ndarray | None:
        """``(T,)`` mean keypoint error per frame (mm; ``errors.csv``'s ``keypoint_error_mm``), or ``None``."""
        return None if self.keypoint_errors_mm is None else np.mean(self.keypoint_errors_mm, axis=1)

    def fraction_within_mm(self, thresholds_mm: np.ndarray = CURVE_THRESHOLDS_MM) -> np.ndarray:
        """The field's curve (NYU, MSRA, ICVL): per threshold ``x`` (mm), the fraction of frames whose worst
        keypoint error is at most ``x``; ``(len(thresholds_mm),)``. ``ValueError`` without keypoints."""
        if self.keypoint_errors_mm is None:
            raise ValueError(f"{self.sequence}: no keypoints, so no keypoint errors")
        worst = np.max(self.keypoint_errors_mm, axis=1)
        return np.mean(worst[None, :] <= np.asarray(thresholds_mm, dtype=np.float64)[:, None], axis=1)

    @property
    def num_frames(self) -> int:
        """``T``, the number of frames tracked."""
        return int(self.matching_error.shape[0])

    def summary(self) -> dict[str, float]:
        """Table 1 statistics, each ``<attribute>_<statistic>`` over the frames.

        ``matching_error_mean``; ``evaluations_mean`` (evaluations spent per frame, on average);
        ``wall_time_s_mean`` (seconds per frame; where the timing was kept); where there is
        ground truth ``joint_angle_error_deg_mean`` / ``_std`` / ``_max`` (degrees); and where there are
        keypoints, in mm: ``keypoint_error_mm_mean`` (over frames and keypoints), ``keypoint_error_mm_max``
        (the worst keypoint of the worst frame), ``tip_error_mm_mean`` (the five fingertips) and
        ``<finger>_tip_error_mm_mean`` per fingertip, and on a dataset ``subset_error_mm_mean`` (the
        mean over :attr:`subset_keypoints`, the field's standard subset). The first frame, which a recording
        starts from a guess, also alone: ``first_frame_matching_error``, ``first_frame_joint_angle_error_deg``,
        ``first_frame_keypoint_error_mm``.
        """
        out = {
            "matching_error_mean": float(np.mean(self.matching_error)),
            "evaluations_mean": float(np.mean(self.evaluations)),
            "first_frame_matching_error": float(self.matching_error[0]),
        }
        if self.wall_time_s is not None:
            out["wall_time_s_mean"] = float(np.mean(self.wall_time_s))
        if self.joint_angle_error_deg is not None:
            j = self.joint_angle_error_deg
            out.update(joint_angle_error_deg_mean=float(np.mean(j)), joint_angle_error_deg_std=float(np.std(j)),
                       joint_angle_error_deg_max=float(np.max(j)), first_frame_joint_angle_error_deg=float(j[0]))
        if self.keypoint_errors_mm is not None:
            errors = self.keypoint_errors_mm
            out.update(keypoint_error_mm_mean=float(np.mean(errors)), keypoint_error_mm_max=float(np.max(errors)),
                       first_frame_keypoint_error_mm=float(np.mean(errors[0])))
            tips = [i for i, name in enumerate(self.keypoint_names) if name.endswith("_tip")]
            if tips:
                out["tip_error_mm_mean"] = float(np.mean(errors[:, tips]))
            for i in tips:
                out[f"{self.keypoint_names[i]}_error_mm_mean"] = float(np.mean(errors[:, i]))
            subset = [self.keypoint_names.index(n) for n in self.subset_keypoints if n in self.keypoint_names]
            if subset:
                out["subset_error_mm_mean"] = float(np.mean(errors[:, subset]))
        return out

    def per_keypoint_mm(self) -> dict[str, float]:
        """Each keypoint's mean 3-D error over the frames (mm), by name; ``{}`` without keypoints."""
        if self.keypoint_errors_mm is None:
            return {}
        return {name: float(np.mean(self.keypoint_errors_mm[:, i])) for i, name in enumerate(self.keypoint_names)}

    def save(self, path: str | Path, timing: bool = True, extra_meta: dict[str, Any] | None = None) -> Path:
        """Write to ``path`` atomically (:func:`~hand_fit_env.files.write_atomic`): ``.json`` (text) or ``.npz``
        (binary, :meth:`npz_bytes`), by suffix.

        Both formats are byte-deterministic: the same result gives the same bytes
        (npz members carry a fixed timestamp). ``timing=False`` leaves out
        ``wall_time_s``, the one field that differs between identical runs.
        ``extra_meta`` (JSON-friendly) is stored with the metadata and read back by
        :meth:`load_meta`. Arrays are stored under the names of :data:`_FILE_KEYS`.
        """
        path = Path(path)
        if path.suffix == ".json":
            meta, arrays = self._stored(timing, extra_meta)
            meta.update({key: value.tolist() for key, value in arrays.items()})
            return write_atomic(path, json.dumps(meta, indent=1))
        if path.suffix == ".npz":
            return write_atomic(path, self.npz_bytes(timing, extra_meta))
        raise ValueError(f"save() writes .json or .npz files, got {path.name!r}")

    def npz_bytes(self, timing: bool = True, extra_meta: dict[str, Any] | None = None) -> bytes:
        """The bytes :meth:`save` writes to a ``.npz`` file (for writing elsewhere: a bench worker sends them)."""
        meta, arrays = self._stored(timing, extra_meta)
        return _npz_bytes({"meta": np.array(json.dumps(meta, sort_keys=True)), **arrays})

    def _stored(self, timing: bool, extra_meta: dict[str, Any] | None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        meta = {"method": self.method, "sequence": self.sequence, "seed": self.seed,
                "evaluations_per_frame": self.evaluations_per_frame, "dof_names": self.dof_names,
                "params": self.params, **(extra_meta or {})}
        if self.keypoint_errors_mm is not None:  # absent otherwise, as in files written before keypoints
            meta["keypoint_names"] = list(self.keypoint_names)
        if self.subset_keypoints:  # absent elsewhere, so other files keep their bytes
            meta["subset_keypoints"] = list(self.subset_keypoints)
        arrays = {key: np.asarray(getattr(self, attribute)) for attribute, key in _FILE_KEYS.items()
                  if getattr(self, attribute) is not None and (timing or attribute != "wall_time_s")}
        return meta, arrays

    @staticmethod
    def load_meta(path: str | Path) -> dict[str, Any]:
        """The metadata of a saved result (method, sequence, seed, params, extra_meta) without its arrays.

        Raises:
            ResultFileError: the file is not a readable result (named, with the cause).
        """
        path = Path(path)
        if path.suffix == ".json":
            return {k: v for k, v in _read_json_result(path).items() if k not in _FILE_KEYS.values()}
        return _read_npz(path, arrays=False)[0]

    @classmethod
    def load(cls, path: str | Path) -> TrackResult:
        """Read a file written by :meth:`save` (by this version or an earlier one: the file names are the same);
        :meth:`load_with_meta` explains the errors."""
        return cls.load_with_meta(path)[0]

    @classmethod
    def load_with_meta(cls, path: str | Path) -> tuple[TrackResult, dict[str, Any]]:
        """The result in ``path`` and its whole metadata (what :meth:`load_meta` gives), read once.

        Raises:
            ResultFileError: the file is not a readable result: damaged, cut, an array header that claims more
                values than the file holds (checked before anything is allocated), metadata that is not a JSON
                object or nests too deep, a missing array or key (named, with the cause).
            ValueError: not a ``.json`` or ``.npz`` name.
        """
        path = Path(path)
        if path.suffix == ".json":
            data = _read_json_result(path)
            try:
                stored = {attribute: np.asarray(data.pop(key)) for attribute, key in _FILE_KEYS.items()
                          if key in data}
            except Exception as exc:  # a value numpy cannot make an array of
                raise ResultFileError(f"{path}: not a readable result file ({type(exc).__name__}: {exc})") from exc
            meta = data
        elif path.suffix == ".npz":
            meta, stored = _read_npz(path, arrays=True)
        else:
            raise ValueError(f"load() reads .json or .npz files, got {path.name!r}")
        try:
            return cls._from_stored(meta, stored), meta
        except Exception as exc:  # a key missing, a value of the wrong kind: the file is not a result
            raise ResultFileError(f"{path}: not a readable result file ({type(exc).__name__}: {exc})") from exc

    @classmethod
    def _from_stored(cls, meta: dict[str, Any], stored: dict[str, np.ndarray]) -> TrackResult:
        """The result of a file's metadata and arrays (``KeyError``, ``TypeError``... where they are not one)."""

        def optional(attribute: str) -> np.ndarray | None:
            return np.asarray(stored[attribute], dtype=np.float64) if attribute in stored else None

        return cls(
            method=meta["method"], sequence=meta["sequence"], seed=meta["seed"],
            evaluations_per_frame=int(meta["evaluations_per_frame"]), dof_names=list(meta["dof_names"]),
            estimates=np.asarray(stored["estimates"], dtype=np.float64),
            matching_error=np.asarray(stored["matching_error"], dtype=np.float64),
            joint_angle_error_deg=optional("joint_angle_error_deg"),
            evaluations=np.asarray(stored["evaluations"], dtype=np.int64),
            wall_time_s=optional("wall_time_s"),
            params=dict(meta.get("params", {})),
            keypoint_errors_mm=optional("keypoint_errors_mm"),
            keypoint_names=list(meta.get("keypoint_names", [])),
            subset_keypoints=list(meta.get("subset_keypoints", [])),
            anytime=None if "anytime" not in stored else np.asarray(stored["anytime"], dtype=np.float64).reshape(-1, 3),
            relocated_frames=None if "relocated_frames" not in stored else np.asarray(stored["relocated_frames"],
                                                                                      dtype=np.int64),
        )


class ResultFileError(ValueError):
    """A result file that cannot be read as one; the message names the file and the cause."""


#: the largest metadata a result file may hold (bytes of JSON)
_MAX_META_BYTES = 16 * 1024 * 1024


def _read_json_result(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError:
        raise
    except Exception as exc:  # bad UTF-8, bad JSON, nesting too deep (RecursionError)
        raise ResultFileError(f"{path}: not a readable result file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict):
        raise ResultFileError(f"{path}: not a readable result file (expected a JSON object, got {type(data).__name__})")
    return data


def _read_npz(path: Path, arrays: bool) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """``(meta, stored arrays)`` of a result ``.npz``; every member's header checked against the bytes it holds
    before its array is read (a header that claims 5e9 values is damage, not a 37 GiB allocation)."""
    try:
        with zipfile.ZipFile(path) as archive:
            members = {info.filename: info for info in archive.infolist()}
            for info in members.values():
                _check_member(archive, info)
            with archive.open("meta.npy") as member:
                text = str(np.lib.format.read_array(member, allow_pickle=False))
            if len(text) > _MAX_META_BYTES:
                raise ValueError(f"metadata of {len(text)} bytes")
            meta = json.loads(text)
            if not isinstance(meta, dict):
                raise ValueError(f"metadata is a {type(meta).__name__}, not a JSON object")
            stored = {}
            if arrays:
                for attribute, key in _FILE_KEYS.items():
                    if f"{key}.npy" in members:
                        with archive.open(f"{key}.npy") as member:
                            stored[attribute] = np.lib.format.read_array(member, allow_pickle=False)
    except OSError:  # not damage: a missing file, the disk or the permissions (raised as they are)
        raise
    except Exception as exc:  # anything a damaged archive, header or metadata raises
        raise ResultFileError(f"{path}: not a readable result file ({type(exc).__name__}: {exc})") from exc
    return meta, stored


def _check_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """``ValueError`` unless ``info`` is an ``.npy`` member whose header fits the bytes it holds
    (:func:`~hand_fit_env.files.check_npy_header`)."""
    if not info.filename.endswith(".npy"):
        raise ValueError(f"member {info.filename!r} is not an array")
    with archive.open(info) as member:
        try:
            check_npy_header(member, info.file_size)
        except ValueError as exc:
            raise ValueError(f"member {info.filename!r}: {exc}") from None


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """What ``np.savez`` writes, with fixed member timestamps, so equal arrays give equal bytes."""
    data = io.BytesIO()
    with zipfile.ZipFile(data, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, value in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asanyarray(value), allow_pickle=False)
            archive.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buffer.getvalue())
    return data.getvalue()
