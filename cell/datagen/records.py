"""What a datagen run leaves in its folder: the samples of a scene, then its line in `datagen.jsonl`.

The one writer is the process that runs the job (workers only compute). A scene's samples are appended to the
data set first and its log line last, so a resumed run skips the logged scenes and writes only the samples a
scene cut off mid-write still lacks: nothing is duplicated.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from policy.dataset import INDEX_NAME, Dataset, DatasetWriter, GraspLabel, Sample

LOG_NAME = "datagen.jsonl"


def _json_clean(value):
    """JSON-safe copy: NaN and numpy scalars to plain values."""
    if isinstance(value, dict):
        return {k: _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else round(float(value), 4)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class SceneLog:
    """`datagen.jsonl`: one line per finished scene, appended and fsynced after its samples."""

    def __init__(self, root: Path):
        self.path = root / LOG_NAME
        self.finished: dict[str, dict] = {}
        if self.path.exists():
            raw = self.path.read_bytes()
            if raw and not raw.endswith(b"\n"):  # a killed writer's torn last line: no scene yet
                with open(self.path, "r+b") as f:
                    f.truncate(raw.rfind(b"\n") + 1)
                    f.flush()
                    os.fsync(f.fileno())
                raw = raw[: raw.rfind(b"\n") + 1]
            for line in raw.splitlines():
                entry = json.loads(line)
                self.finished[entry["scene_id"]] = entry
        self._file = open(self.path, "ab")

    def append(self, entry: dict) -> None:
        self._file.write((json.dumps(_json_clean(entry), sort_keys=True) + "\n").encode())
        self._file.flush()
        os.fsync(self._file.fileno())
        self.finished[entry["scene_id"]] = entry

    def close(self) -> None:
        self._file.close()


def existing_samples(root: Path) -> dict[str, set[tuple[int, str]]]:
    """(grasp rank, action) of the samples already in the data set, per scene id (what a resumed scene must not
    write again)."""
    if not (root / INDEX_NAME).exists():
        return {}
    have: dict[str, set[tuple[int, str]]] = {}
    for record in Dataset(root):
        have.setdefault(record.scene_id, set()).add((record.extra.get("grasp_rank"), record.action))
    return have


def write_scene(writer: DatasetWriter, result: dict, already: set[tuple[int, str]]) -> int:
    """Append the scene's samples that are not in the data set yet; returns how many were written."""
    written = _write_grasp(
        writer, result, result["grasp"], result["records"], result.get("held"), already, {"label": result["label"]}
    )
    for other in result.get("contrast", []):
        written += _write_grasp(
            writer, result, other["grasp"], other["records"], other["held"], already, {"contrast": True}
        )
    return written


def _write_grasp(writer: DatasetWriter, result: dict, g: dict, records: list[dict], held, already, tag: dict) -> int:
    successes = action_successes(records)
    written = 0
    for r in records:
        if (g["rank"], r["action"]) in already:
            continue
        extra = tag | {
            "outcome": r["outcome"],
            "successes": successes,
            "grasp_rank": g["rank"],
            "grasp_candidates": g["candidates"],
            "seed": result["seed"],
            "kind": result["kind"],
            "judge": r.get("judge"),
            "placed": r.get("placed"),
            "hold_n": r.get("hold_n"),
            "peak_n": r.get("peak_n"),
            "action_sim_s": r.get("action_sim_s"),
            "slipped_in": r.get("slipped_in"),
            "held": held,
        }
        if "wear_in" in result:
            extra["wear_in"] = result["wear_in"]
        for key in ("settled_success", "settled_outcome", "settled_at"):
            if key in r:
                extra[key] = r[key]
        writer.append(
            Sample(
                frame=result["frame"],
                workspace_xy_m=result["workspace"],
                grasp=GraspLabel(float(g["u_px"]), float(g["v_px"]), float(g["angle_image_rad"]), float(g["score"])),
                action=r["action"],
                success=bool(r["success"]),
                objects=result["objects"],
                source="sim",
                scene_id=result["scene_id"],
                extra=_json_clean(extra),
            )
        )
        written += 1
    return written


def action_successes(records: list[dict]) -> dict[str, int]:
    return {r["action"]: int(bool(r["success"])) for r in records}


def lock_folder(root: Path):
    """One writer per data set folder: a second `cell datagen` on it stops at once (the lock goes with us)."""
    import fcntl

    handle = open(root / ".datagen.lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise RuntimeError(f"{root} is being written by another datagen run") from None
    return handle
