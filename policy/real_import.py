"""Import the paper's real-robot data: one 8-bit height PNG per attempt, its labels in the file name.

Field orders found in the wild (each name: six or more `_`-separated fields, `.png`):

    u-v-action-clutter   {date}_{u}_{v}_{action}_{clutter}_{success}.png   the paper's data
    action-u-v-clutter   {date}_{action}_{u}_{v}_{clutter}_{success}.png   a reordered copy
    u-v-clutter-action   {date}_{u}_{v}_{clutter}_{action}_{success}.png   the authors' public training scripts

date: one or more fields of digits (and '-'), e.g. 20210827 or 20210827_141710; u, v: grasp pixel;
action: complexity 0..6 or a Table I name (dl, h, ...); clutter: a non-negative integer (a clutter
level in the authors' scripts, or the object count: say which with `clutter_is_objects`);
success: 0 or 1.

The order is detected over the whole folder, not per file: a layout is taken when it is the
only one under which every name parses with values in range (action <= 6, u and v inside
the image). Several fitting (e.g. every action and clutter value <= 4 and u, v tiny) is an
ambiguity error, none fitting a malformed-name error naming the file; `layout=` forces one.
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass
from pathlib import Path

import cv2

from core.actions import ACTION_NAMES, ACTIONS
from core.depth_images import MM_PER_LEVEL, MM_PER_PX, height_image_to_frame
from policy.dataset import DatasetWriter, GraspLabel, Sample

log = logging.getLogger(__name__)

LAYOUTS: dict[str, tuple[str, ...]] = {  # the five fields after the date, in file-name order
    "u-v-action-clutter": ("u", "v", "action", "clutter", "success"),
    "action-u-v-clutter": ("action", "u", "v", "clutter", "success"),
    "u-v-clutter-action": ("u", "v", "clutter", "action", "success"),
}
_DATE_FIELD = re.compile(r"^\d[\d-]*$")
_UINT = re.compile(r"^\d+$")


class RealNameError(ValueError):
    """A file name that is malformed, or a folder whose field order cannot be told."""


@dataclass(frozen=True)
class ParsedName:
    date: str
    u_px: int
    v_px: int
    action: str
    clutter: int
    success: bool


@dataclass(frozen=True)
class ImportReport:
    layout: str
    why: str  # how the layout was decided
    imported: int
    dataset_dir: Path


def parse_name(name: str, layout: str, image_size_px: tuple[int, int] | None = None) -> ParsedName:
    """Fields of one file name under `layout`; raises RealNameError saying what does not fit.

    `image_size_px` (width, height) of the frame the (u, v) refer to, for the range check.
    """
    if layout not in LAYOUTS:
        raise RealNameError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
    stem = Path(name).name
    if not stem.lower().endswith(".png"):
        raise RealNameError(f"{name}: not a .png file")
    parts = stem[:-4].split("_")
    if len(parts) < 6:
        raise RealNameError(f"{name}: {len(parts)} fields, expected date_f1_f2_f3_f4_success (at least 6)")
    date_parts, fields = parts[:-5], dict(zip(LAYOUTS[layout], parts[-5:]))
    if not all(_DATE_FIELD.match(p) for p in date_parts):
        raise RealNameError(f"{name}: date {'_'.join(date_parts)!r} is not digits")
    for key in ("u", "v", "clutter"):
        if not _UINT.match(fields[key]):
            raise RealNameError(f"{name}: {key} {fields[key]!r} is not a non-negative integer")
    if fields["success"] not in ("0", "1"):
        raise RealNameError(f"{name}: success {fields['success']!r} is not 0 or 1")
    action = fields["action"]
    if _UINT.match(action):
        if int(action) >= len(ACTIONS):
            raise RealNameError(f"{name}: action {action} is not a complexity 0..{len(ACTIONS) - 1}")
        action = ACTIONS[int(action)].name
    elif action not in ACTION_NAMES:
        raise RealNameError(f"{name}: action {action!r} is neither 0..6 nor one of {', '.join(ACTION_NAMES)}")
    u, v = int(fields["u"]), int(fields["v"])
    if image_size_px is not None and not (u < image_size_px[0] and v < image_size_px[1]):
        raise RealNameError(f"{name}: grasp ({u}, {v}) outside the {image_size_px[0]}x{image_size_px[1]} image")
    return ParsedName("_".join(date_parts), u, v, action, int(fields["clutter"]), fields["success"] == "1")


def detect_layout(names: list[str], image_sizes_px: list[tuple[int, int] | None] | None = None) -> tuple[str, str]:
    """(layout, why) for a folder's names; RealNameError when none or several fit them all."""
    if not names:
        raise RealNameError("no file names to detect a layout from")
    sizes = image_sizes_px or [None] * len(names)
    failures: dict[str, str] = {}
    for layout in LAYOUTS:
        for name, size in zip(names, sizes):
            try:
                parse_name(name, layout, size)
            except RealNameError as bad:
                failures[layout] = str(bad)
                break
    fitting = [layout for layout in LAYOUTS if layout not in failures]
    if len(fitting) == 1:
        others = "; ".join(f"not {k} ({why})" for k, why in failures.items())
        return fitting[0], f"{fitting[0]}: the only field order under which all {len(names)} names parse; {others}"
    if not fitting:
        raise RealNameError(
            "malformed file names: no known field order fits them all: "
            + "; ".join(f"{k}: {why}" for k, why in failures.items())
        )
    raise RealNameError(
        f"ambiguous file names: {len(names)} names parse under each of {', '.join(fitting)} "
        "(small values in every field); pass the layout explicitly"
    )


def import_real_folder(
    source_dir: str | Path,
    dataset_dir: str | Path,
    layout: str = "auto",
    uv_reference_px: tuple[int, int] | None = None,
    clutter_is_objects: bool = False,
    mm_per_px: float = MM_PER_PX,
    mm_per_level: float = MM_PER_LEVEL,
) -> ImportReport:
    """Append every `*.png` of `source_dir` to the data set at `dataset_dir` (source "real").

    `uv_reference_px` (width, height): the frame the names' (u, v) refer to when it is not the
    stored image (the authors' scripts resize to 512x512 first); they are scaled to the image.
    Nothing is written unless every name parses.
    """
    files = sorted(Path(source_dir).glob("*.png"))
    if not files:
        raise RealNameError(f"{source_dir}: no .png files to import")
    images = []
    for path in files:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None or image.dtype.name != "uint8":
            raise RealNameError(f"{path}: not an 8-bit PNG height image")
        if image.ndim == 3:
            image = image[..., 0]
        images.append(image)
    sizes = [uv_reference_px or (im.shape[1], im.shape[0]) for im in images]
    names = [p.name for p in files]
    if layout == "auto":
        layout, why = detect_layout(names, sizes)
    else:
        why = f"{layout}: given by the caller"
    parsed = [parse_name(n, layout, s) for n, s in zip(names, sizes)]
    log.info("importing %d real samples from %s; field order %s", len(files), source_dir, why)

    with DatasetWriter(dataset_dir) as writer:
        for path, image, p, size in zip(files, images, parsed, sizes):
            frame = height_image_to_frame(image, mm_per_px=mm_per_px, mm_per_level=mm_per_level)
            sx, sy = image.shape[1] / size[0], image.shape[0] / size[1]
            writer.append(
                Sample(
                    frame=frame,
                    workspace_xy_m=None,  # the real images are cropped to the bin already
                    grasp=GraspLabel(min(p.u_px * sx, image.shape[1] - 1), min(p.v_px * sy, image.shape[0] - 1)),
                    action=p.action,
                    success=p.success,
                    objects=p.clutter if clutter_is_objects else None,
                    source="real",
                    scene_id=f"real-{p.date}",
                    timestamp_s=_date_to_unix(p.date),
                    extra={"file": path.name, "clutter": p.clutter, "layout": layout},
                )
            )
    return ImportReport(layout, why, len(files), Path(dataset_dir))


def _date_to_unix(date: str) -> float:
    digits = date.replace("_", "").replace("-", "")
    for fmt in ("%Y%m%d%H%M%S", "%Y%m%d%H%M", "%Y%m%d"):
        try:
            return time.mktime(time.strptime(digits, fmt))
        except ValueError:
            continue
    return 0.0
