"""The ASP data set on disk: one folder, an index of JSON lines, one depth image per sample.

    DIR/index.jsonl       one JSON object per line, one line per sample, oldest first
    DIR/images/<id>.png   the sample's depth frame: 16-bit PNG of depth along the optical axis
                          in 0.1 mm units (DEPTH_UNIT_M); 0 = no data (NaN). Lossless at that
                          resolution, 10x finer than the sensor noise; depths up to 6.5 m.

An index line holds everything else: the camera model (intrinsics + T_cell_camera), the
workspace box the policy planned in, the grasp (u, v in pixels, closing angle, FGE score),
the action, success 0/1, the object count in the bin before the attempt, the source (fake,
sim, real), a scene id (one bin fill: its attempts are correlated, so they share a split), a
Unix timestamp and free-form `extra` (outcome, attempt number, ...).

Crash safety: a sample's image is written to a temporary name, fsynced and renamed into place
(and the directory fsynced) BEFORE its index line is appended, flushed and fsynced. A kill at
any moment leaves at worst an image no line points to (ignored) or a torn last line without
its newline (skipped by readers, cut off by the next writer). Appending never rewrites an
earlier sample.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from core.actions import ACTION_NAMES, action_by_name
from core.observation import CameraModel, DepthFrame

FORMAT_VERSION = 1
DEPTH_UNIT_M = 1e-4
SOURCES = ("fake", "sim", "real")
INDEX_NAME = "index.jsonl"
IMAGES_DIR = "images"


class DatasetError(ValueError):
    """A data set folder or sample that cannot be read or written as asked; the message says which."""


@dataclass(frozen=True)
class GraspLabel:
    u_px: float
    v_px: float
    angle_image_rad: float | None = None  # unknown for some imported real data
    fge_score: float | None = None


@dataclass(frozen=True)
class SampleRecord:
    """One sample as the index holds it; the depth frame is read on demand (`Dataset.frame`)."""

    sample_id: str
    image: str  # relative to the data set folder (absolute in a `Dataset.merged` union)
    camera: CameraModel
    workspace_xy_m: tuple[float, float, float, float] | None
    grasp: GraspLabel
    action: str
    success: bool
    objects: int | None
    source: str
    scene_id: str
    timestamp_s: float
    extra: dict = field(default_factory=dict)

    @property
    def action_index(self) -> int:
        return ACTION_NAMES.index(self.action)


# ---------------------------------------------------------------------------- encoding


def encode_depth_png(depth_m: np.ndarray) -> np.ndarray:
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d)
    if valid.any() and (d[valid].max() >= 65535 * DEPTH_UNIT_M or d[valid].min() <= 0):
        raise DatasetError(
            f"depth values must be in (0, {65535 * DEPTH_UNIT_M:.2f}) m to be stored, got "
            f"{d[valid].min():.4f}..{d[valid].max():.4f} m"
        )
    units = np.zeros(d.shape, np.uint16)
    units[valid] = np.clip(np.rint(d[valid] / DEPTH_UNIT_M), 1, 65534)  # 0 is kept for no data
    return units


def decode_depth_png(units: np.ndarray) -> np.ndarray:
    depth = units.astype(np.float32) * np.float32(DEPTH_UNIT_M)
    depth[units == 0] = np.nan
    return depth


def _camera_dict(camera: CameraModel) -> dict:
    return {
        "width_px": camera.width_px,
        "height_px": camera.height_px,
        "fx_px": camera.fx_px,
        "fy_px": camera.fy_px,
        "cx_px": camera.cx_px,
        "cy_px": camera.cy_px,
        "T_cell_camera": np.asarray(camera.T_cell_camera, float).tolist(),
    }


def _camera_from(d: dict) -> CameraModel:
    return CameraModel(
        int(d["width_px"]),
        int(d["height_px"]),
        float(d["fx_px"]),
        float(d["fy_px"]),
        float(d["cx_px"]),
        float(d["cy_px"]),
        np.array(d["T_cell_camera"], dtype=float).reshape(4, 4),
    )


def _record_from_line(line: dict) -> SampleRecord:
    g = line["grasp"]
    ws = line.get("workspace_xy_m")
    return SampleRecord(
        sample_id=str(line["id"]),
        image=str(line["image"]),
        camera=_camera_from(line["camera"]),
        workspace_xy_m=None if ws is None else tuple(float(x) for x in ws),
        grasp=GraspLabel(float(g["u_px"]), float(g["v_px"]), g.get("angle_image_rad"), g.get("fge_score")),
        action=action_by_name(line["action"]).name,
        success=bool(line["success"]),
        objects=line.get("objects"),
        source=str(line["source"]),
        scene_id=str(line["scene_id"]),
        timestamp_s=float(line["timestamp_s"]),
        extra=dict(line.get("extra") or {}),
    )


# ---------------------------------------------------------------------------- reading


class Dataset:
    """The samples of a data set folder, in the order they were appended."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.name = str(self.root)  # for messages; a `merged` union names all its folders
        index = self.root / INDEX_NAME
        if not index.is_file():
            raise DatasetError(f"{self.root} is not a data set: no {INDEX_NAME} in it")
        self.records: list[SampleRecord] = []
        self.torn_tail = False  # the last line was cut off mid-write (a killed writer); it was skipped
        raw = index.read_bytes()
        lines = raw.split(b"\n")
        if lines and lines[-1] == b"":
            lines.pop()
        elif lines:  # no newline at the end: the last append never finished
            lines.pop()
            self.torn_tail = True
        for number, text in enumerate(lines, start=1):
            try:
                self.records.append(_record_from_line(json.loads(text)))
            except (ValueError, KeyError, TypeError) as bad:
                raise DatasetError(f"{index} line {number} is not a valid sample: {bad}") from None

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self):
        return iter(self.records)

    def frame(self, record: SampleRecord) -> DepthFrame:
        path = self.root / record.image
        units = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if units is None:
            raise DatasetError(f"sample {record.sample_id}: image {path} is missing or unreadable")
        if units.dtype != np.uint16 or units.shape != (record.camera.height_px, record.camera.width_px):
            raise DatasetError(
                f"sample {record.sample_id}: image {path} is {units.dtype} {units.shape}, expected "
                f"uint16 ({record.camera.height_px}, {record.camera.width_px})"
            )
        return DepthFrame(decode_depth_png(units), record.camera, stamp_s=record.timestamp_s)

    def scenes(self) -> list[str]:
        return sorted({r.scene_id for r in self.records})

    @classmethod
    def merged(cls, roots: list[str | Path]) -> Dataset:
        """The samples of several folders as one (say fresh and worn-in sim piles), in the order given.

        Each image path is made absolute so it still resolves; a sample id in two of them (one
        folder named twice, or a copy) is refused, since it would be trained on twice.
        """
        if not roots:
            raise DatasetError("no data set folder given")
        parts = [cls(root) for root in roots]
        if len(parts) == 1:
            return parts[0]
        union = parts[0]
        seen: dict[str, Path] = {}
        records = []
        for part in parts:
            for record in part.records:
                if record.sample_id in seen:
                    raise DatasetError(
                        f"sample {record.sample_id} is in both {seen[record.sample_id]} and "
                        f"{part.root}: give each data set folder once"
                    )
                seen[record.sample_id] = part.root
                records.append(dataclasses.replace(record, image=str((part.root / record.image).resolve())))
        union.records = records
        union.name = " + ".join(part.name for part in parts)
        union.torn_tail = any(part.torn_tail for part in parts)
        return union


def split_by_scene(
    records: list[SampleRecord], validation_fraction: float = 0.2, salt: str = "asp-split-v1"
) -> tuple[list[SampleRecord], list[SampleRecord]]:
    """(training, validation), whole scenes to one side, decided by a hash of the scene id.

    Deterministic and stable as the data set grows: a scene never changes sides when others
    are added (except that with under ~1/fraction scenes one is forced to each side so that
    neither is empty).
    """
    if not 0.0 <= validation_fraction < 1.0:
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction}")

    def key(scene: str) -> float:
        return int(hashlib.sha256(f"{salt}:{scene}".encode()).hexdigest()[:12], 16) / 16**12

    scenes = sorted({r.scene_id for r in records}, key=key)
    validation = {s for s in scenes if key(s) < validation_fraction}
    if validation_fraction > 0 and len(scenes) >= 2:
        if not validation:
            validation = {scenes[0]}
        if len(validation) == len(scenes):
            validation.discard(scenes[-1])
    return ([r for r in records if r.scene_id not in validation], [r for r in records if r.scene_id in validation])


# ---------------------------------------------------------------------------- writing


def _optional_float(x) -> float | None:
    return None if x is None else float(x)


@dataclass(frozen=True)
class Sample:
    """A sample to append: the frame it planned on and what happened."""

    frame: DepthFrame
    workspace_xy_m: tuple[float, float, float, float] | None
    grasp: GraspLabel
    action: str
    success: bool
    objects: int | None
    source: str
    scene_id: str
    timestamp_s: float | None = None  # Unix time; now if None
    extra: dict = field(default_factory=dict)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class DatasetWriter:
    """Appends samples to a data set folder (created if missing). One writer per folder at a time."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.images = self.root / IMAGES_DIR
        self.images.mkdir(parents=True, exist_ok=True)
        self.index_path = self.root / INDEX_NAME
        self._cut_torn_tail()
        self._index = open(self.index_path, "ab")
        _fsync_dir(self.root)

    def _cut_torn_tail(self) -> None:
        """Drop a last line a killed writer left without its newline (it is no sample yet)."""
        if not self.index_path.exists():
            return
        raw = self.index_path.read_bytes()
        if raw and not raw.endswith(b"\n"):
            with open(self.index_path, "r+b") as f:
                f.truncate(raw.rfind(b"\n") + 1)
                f.flush()
                os.fsync(f.fileno())

    def append(self, sample: Sample) -> SampleRecord:
        line = self._line(sample)
        self._write_image(sample.frame.depth_m, self.root / line["image"])
        self._append_line((json.dumps(line, sort_keys=True) + "\n").encode())
        return _record_from_line(line)

    def _line(self, s: Sample) -> dict:
        action = action_by_name(s.action).name
        if s.source not in SOURCES:
            raise DatasetError(f"source must be one of {', '.join(SOURCES)}, got {s.source!r}")
        if not isinstance(s.scene_id, str) or not s.scene_id:
            raise DatasetError("scene_id must be a non-empty string")
        if s.objects is not None and (not isinstance(s.objects, (int, np.integer)) or s.objects < 0):
            raise DatasetError(f"objects must be a count >= 0 or None, got {s.objects!r}")
        if not isinstance(s.success, (bool, np.bool_)) and s.success not in (0, 1):
            raise DatasetError(f"success must be true/false or 0/1, got {s.success!r}")
        cam = s.frame.camera
        if s.frame.depth_m.shape != (cam.height_px, cam.width_px):
            raise DatasetError(
                f"depth is {s.frame.depth_m.shape} but the camera model is {cam.height_px}x{cam.width_px}"
            )
        if not (0 <= s.grasp.u_px < cam.width_px and 0 <= s.grasp.v_px < cam.height_px):
            raise DatasetError(
                f"grasp ({s.grasp.u_px}, {s.grasp.v_px}) lies outside the {cam.width_px}x{cam.height_px} image"
            )
        sample_id = uuid.uuid4().hex[:16]
        return {
            "v": FORMAT_VERSION,
            "id": sample_id,
            "image": f"{IMAGES_DIR}/{sample_id}.png",
            "camera": _camera_dict(cam),
            "workspace_xy_m": None if s.workspace_xy_m is None else [float(x) for x in s.workspace_xy_m],
            "grasp": {
                "u_px": float(s.grasp.u_px),
                "v_px": float(s.grasp.v_px),
                "angle_image_rad": _optional_float(s.grasp.angle_image_rad),
                "fge_score": _optional_float(s.grasp.fge_score),
            },
            "action": action,
            "complexity": action_by_name(action).complexity,
            "success": int(bool(s.success)),
            "objects": None if s.objects is None else int(s.objects),
            "source": s.source,
            "scene_id": s.scene_id,
            "timestamp_s": float(time.time() if s.timestamp_s is None else s.timestamp_s),
            "extra": s.extra,
        }

    def _write_image(self, depth_m: np.ndarray, final: Path) -> None:
        tmp = final.with_name(f".{final.stem}.tmp.png")
        ok, encoded = cv2.imencode(".png", encode_depth_png(depth_m))
        if not ok:
            raise DatasetError(f"could not encode the depth image for {final}")
        with open(tmp, "wb") as f:
            f.write(encoded.tobytes())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, final)
        _fsync_dir(final.parent)

    def _append_line(self, data: bytes) -> None:
        self._index.write(data)
        self._index.flush()
        os.fsync(self._index.fileno())

    def close(self) -> None:
        if not self._index.closed:
            self._index.close()

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
