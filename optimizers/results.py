"""TrackResult: what a tracking run produced, saved as JSON or npz."""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

_ARRAYS = ("estimates", "matching_errors", "joint_angle_errors", "evaluations", "wall_time_s")


@dataclass
class TrackResult:
    """Per-frame results of one (method, sequence, seed) run.

    Attributes:
        estimates: ``(T, D)`` committed poses, mm and degrees.
        matching_errors: ``(T,)`` ``E`` of each committed pose.
        joint_angle_errors: ``(T,)`` mean absolute finger-joint error in degrees, or
            ``None`` without ground truth.
        evaluations: ``(T,)`` hypotheses scored per frame.
        wall_time_s: ``(T,)`` seconds per frame (search and step), or ``None`` where the
            timing was kept apart (see ``save(..., timing=False)``).
    """

    method: str
    sequence: str
    seed: int | None
    evaluations_per_frame: int
    dof_names: list[str]
    estimates: np.ndarray
    matching_errors: np.ndarray
    joint_angle_errors: np.ndarray | None
    evaluations: np.ndarray
    wall_time_s: np.ndarray | None
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.matching_errors.shape[0])

    def summary(self) -> dict[str, float]:
        """Table 1 statistics: mean / std / max of the per-frame joint-angle error (degrees),
        mean matching error, mean evaluations and wall time per frame."""
        out = {
            "mean_matching_error": float(np.mean(self.matching_errors)),
            "evaluations_per_frame": float(np.mean(self.evaluations)),
        }
        if self.wall_time_s is not None:
            out["wall_time_per_frame_s"] = float(np.mean(self.wall_time_s))
        if self.joint_angle_errors is not None:
            j = self.joint_angle_errors
            out.update(joint_error_mean=float(np.mean(j)), joint_error_std=float(np.std(j)),
                       joint_error_max=float(np.max(j)))
        return out

    def save(self, path: str | Path, timing: bool = True, extra_meta: dict[str, Any] | None = None) -> Path:
        """Write to ``path``: ``.json`` (text) or ``.npz`` (binary), by suffix.

        Both formats are byte-deterministic: the same result gives the same bytes
        (npz members carry a fixed timestamp). ``timing=False`` leaves out
        ``wall_time_s``, the one field that differs between identical runs.
        ``extra_meta`` (JSON-friendly) is stored with the metadata and read back by
        :meth:`load_meta`.
        """
        path = Path(path)
        meta = {"method": self.method, "sequence": self.sequence, "seed": self.seed,
                "evaluations_per_frame": self.evaluations_per_frame, "dof_names": self.dof_names,
                "params": self.params, **(extra_meta or {})}
        names = [n for n in _ARRAYS if getattr(self, n) is not None and (timing or n != "wall_time_s")]
        arrays = {name: np.asarray(getattr(self, name)) for name in names}
        if path.suffix == ".json":
            meta.update({name: value.tolist() for name, value in arrays.items()})
            path.write_text(json.dumps(meta, indent=1))
        elif path.suffix == ".npz":
            _write_npz(path, {"meta": np.array(json.dumps(meta, sort_keys=True)), **arrays})
        else:
            raise ValueError(f"save() writes .json or .npz files, got {path.name!r}")
        return path

    @staticmethod
    def load_meta(path: str | Path) -> dict[str, Any]:
        """The metadata of a saved result (method, sequence, seed, params, extra_meta) without its arrays."""
        path = Path(path)
        if path.suffix == ".json":
            data = json.loads(path.read_text())
            return {k: v for k, v in data.items() if k not in _ARRAYS}
        with np.load(path, allow_pickle=False) as npz:
            return json.loads(str(npz["meta"]))

    @classmethod
    def load(cls, path: str | Path) -> TrackResult:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if path.suffix == ".json":
            data = json.loads(path.read_text())
            arrays = {name: np.asarray(data.pop(name)) for name in _ARRAYS if name in data}
            meta = data
        elif path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as npz:
                meta = json.loads(str(npz["meta"]))
                arrays = {name: npz[name] for name in _ARRAYS if name in npz.files}
        else:
            raise ValueError(f"load() reads .json or .npz files, got {path.name!r}")
        return cls(
            method=meta["method"], sequence=meta["sequence"], seed=meta["seed"],
            evaluations_per_frame=int(meta["evaluations_per_frame"]), dof_names=list(meta["dof_names"]),
            estimates=np.asarray(arrays["estimates"], dtype=np.float64),
            matching_errors=np.asarray(arrays["matching_errors"], dtype=np.float64),
            joint_angle_errors=(np.asarray(arrays["joint_angle_errors"], dtype=np.float64)
                                if "joint_angle_errors" in arrays else None),
            evaluations=np.asarray(arrays["evaluations"], dtype=np.int64),
            wall_time_s=(np.asarray(arrays["wall_time_s"], dtype=np.float64) if "wall_time_s" in arrays else None),
            params=dict(meta.get("params", {})),
        )


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` with fixed member timestamps, so equal arrays give equal bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, value in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asanyarray(value), allow_pickle=False)
            archive.writestr(zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0)), buffer.getvalue())
