"""Module I: Fast Graspability Evaluation (FGE, Domae et al., ICRA 2014) on one top-down depth frame.

For each gripper rotation and each depth slice (fingertip level), a pixel is graspable when
the fingers' footprints hold nothing above the fingertips (collision map), the palm clears
everything between the fingers, and the region between the fingers holds object at least
`min_insertion_mm` above the fingertips (contact map). The graspability is the contact
fraction of that region, Gaussian-smoothed; candidates are its local maxima, spread apart.

Speed comes from three choices (the masks are rectangles):
- everything runs on a working grid of about `grid_mm` per cell, max-pooled from the
  frame (pooling by max keeps obstacles from shrinking);
- the image is rotated instead of the template (`cv2.warpAffine`), so each rectangle is
  axis-aligned: "highest thing under a finger" is a separable `cv2.dilate`, and contact
  counts are read from integral images;
- the collision test needs no slicing: the lowest collision-free fingertip level of a
  pixel is the highest thing under its fingers (or finger_length below the highest thing
  between them, for the palm). Each pixel then uses the deepest slice at or above that
  level (deepest = most contact, firmest grasp), so each slice's contact map is read only
  at the pixels that use it.

Two additions to Domae's score, both documented where they are computed:
- unknown (NaN) pixels are filled with an upper bound of the surface they hide (they are
  occlusion shadows beside raised objects), and never count as contact;
- the contact fraction is weighted by how well the closing direction follows the local
  height gradient, so that fingers close across a cable rather than obliquely along it
  (plain contact area grows as 1/cos of the obliqueness and would prefer oblique grasps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import cv2
import numpy as np

from core.observation import DepthFrame
from policy.plan import GraspCandidate, NoGraspFound

# Height given to cells outside the image: an obstacle nothing clears (m). Outside the
# frame is unknown, and in a bin it is usually the wall.
_OUTSIDE_M = np.float32(1.0e3)
# Height given to no-data cells in the contact map: below everything, so never contact.
_NO_CONTACT_M = np.float32(-1.0e3)
# A grasp centre has object all around it within this radius: on a cable, not on its edge.
_CORE_RADIUS_M = 1.5e-3


@dataclass(frozen=True)
class FgeParams:
    opening_mm: float = 40.0  # gap between the open fingers, along the closing direction
    finger_width_mm: float = 12.0  # finger extent across the closing direction
    finger_thickness_mm: float = 8.0  # finger extent along the closing direction
    finger_length_mm: float = 30.0  # how deep the fingers can reach below the top of what they grasp
    n_rotations: int = 8  # gripper rotations over [0, pi)
    slice_step_mm: float = 2.0  # fingertip levels, every step from the top of the scene down
    n_slices: int = 64  # with the step: reach below the scene top (128 mm: deeper than a bin rim)
    min_insertion_mm: float = 4.0  # fingertips at least this far below the top of the grasped thing
    # ... and at most this far: about one cable's thickness, so the fingers close on the top
    # cable and not also on the one it lies across (two harnesses in hand is a failed pick)
    max_insertion_mm: float = 9.0
    smoothing_sigma_mm: float = 3.0  # Gaussian on graspability: prefer grasps robust to position error
    min_distance_mm: float = 20.0  # candidates spread apart at least this far (in the image plane)
    border_margin_px: int = 10  # candidates kept away from the image border
    min_score: float = 0.05  # below this (smoothed contact fraction) a pixel is not a candidate
    top_k: int = 10
    grid_mm: float = 2.0  # working grid cell; must resolve the finger thickness (>= 2 cells)
    # Unknown pixels hide a surface at most this steep below its occluder (m per m, see
    # `_fill_unknown`): the sensor's grazing line of sight falls ~ camera height / baseline.
    occlusion_slope: float = 2.0
    alignment_weight: float = 1.0  # 0: plain Domae score; 1: fully weight closing across the gradient

    def __post_init__(self) -> None:
        positive = (
            "opening_mm",
            "finger_width_mm",
            "finger_thickness_mm",
            "finger_length_mm",
            "slice_step_mm",
            "min_insertion_mm",
            "max_insertion_mm",
            "grid_mm",
            "occlusion_slope",
        )
        non_negative = ("smoothing_sigma_mm", "min_distance_mm")
        counts = ("n_rotations", "n_slices", "top_k")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in counts or f.name == "border_margin_px":
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise ValueError(f"FgeParams.{f.name} must be an integer, got {value!r}")
            elif (
                isinstance(value, bool)
                or not isinstance(value, (int, float, np.integer, np.floating))
                or not math.isfinite(value)
            ):
                raise ValueError(f"FgeParams.{f.name} must be a finite number, got {value!r}")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"FgeParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ValueError(f"FgeParams.{name} must be >= 0, got {getattr(self, name)!r}")
        for name in counts:
            if getattr(self, name) < 1:
                raise ValueError(f"FgeParams.{name} must be >= 1, got {getattr(self, name)!r}")
        if self.border_margin_px < 0:
            raise ValueError(f"FgeParams.border_margin_px must be >= 0, got {self.border_margin_px!r}")
        if self.max_insertion_mm < self.min_insertion_mm:
            raise ValueError(
                f"FgeParams.max_insertion_mm ({self.max_insertion_mm}) must be at least "
                f"min_insertion_mm ({self.min_insertion_mm})"
            )
        if self.min_insertion_mm >= self.finger_length_mm:
            raise ValueError(
                f"FgeParams.min_insertion_mm ({self.min_insertion_mm}) must be below "
                f"finger_length_mm ({self.finger_length_mm}): the palm would touch the object"
            )
        if self.grid_mm > self.finger_thickness_mm / 2:
            raise ValueError(
                f"FgeParams.grid_mm ({self.grid_mm}) must be at most half of "
                f"finger_thickness_mm ({self.finger_thickness_mm}) to resolve the fingers"
            )
        if not 0.0 <= self.min_score <= 1.0:
            raise ValueError(f"FgeParams.min_score must be in [0, 1], got {self.min_score!r}")
        if not 0.0 <= self.alignment_weight <= 1.0:
            raise ValueError(f"FgeParams.alignment_weight must be in [0, 1], got {self.alignment_weight!r}")


def detect_grasps(
    frame: DepthFrame, params: FgeParams = FgeParams(), allowed_px: np.ndarray | None = None
) -> list[GraspCandidate]:
    """Ranked best first; raises NoGraspFound when nothing is graspable.

    `allowed_px` (bool, the frame's shape) restricts grasp centres to a region, e.g. the
    bin interior, so that the rim and what lies around the bin are never candidates.
    """
    frame.validate()
    if allowed_px is not None and allowed_px.shape != frame.depth_m.shape:
        raise ValueError(f"allowed_px has shape {allowed_px.shape}, the frame {frame.depth_m.shape}")
    grid = _WorkingGrid.build(frame, params)
    hand = _HandCells.build(params, grid.cell_m)
    slices = _Slices.build(grid, params)
    if slices.size == 0:
        raise NoGraspFound("nothing stands above the bin floor by the minimum finger insertion")

    smoothing_cells = params.smoothing_sigma_mm * 1e-3 / grid.cell_m
    alignment = _GradientAlignment.build(grid, hand, params.alignment_weight)
    angles = np.arange(params.n_rotations) * (math.pi / params.n_rotations)
    scores = np.empty((len(angles),) + grid.shape, np.float32)
    z_maps = np.empty_like(scores)
    # the slices reach n_slices * step below the scene's top; where nothing there is graspable (a harness
    # stood up against a wall tops a flat pile by more than that) the next sweep goes on below, to the floor
    sweep_m, below_top_m, swept = params.n_slices * params.slice_step_mm * 1e-3, 0.0, 0
    while slices.size:
        for r, angle in enumerate(angles):
            contact, z_maps[r] = _graspability_at_angle(grid, hand, slices, angle, params)
            contact *= alignment.weight(angle)
            scores[r] = _smooth(contact, smoothing_cells) * (contact > 0)
        candidates = _pick_candidates(scores, grid, params, allowed_px)
        if candidates:
            return [_to_grasp(frame, grid, c, angles, z_maps) for c in candidates]
        swept += slices.size
        below_top_m += sweep_m
        slices = _Slices.build(grid, params, below_top_m)
    raise NoGraspFound(
        f"no collision-free grasp scores above {params.min_score} "
        f"({params.n_rotations} rotations, {swept} slices down to the floor)"
    )


# ---------------------------------------------------------------------------- working grid


@dataclass(frozen=True)
class _WorkingGrid:
    """The frame's heights max-pooled onto cells of about `grid_mm`."""

    pool: int  # frame pixels per cell side
    cell_m: float  # cell size on the bin floor plane (at the frame's median depth)
    core_px: np.ndarray  # (H, W) frame heights eroded over CORE_RADIUS_M; no-data as _NO_CONTACT_M
    measured: np.ndarray  # cell heights from valid pixels only; _NO_CONTACT_M where none
    core: np.ndarray  # max-pooled core_px: a grasp centre must be inside the object, not on its edge
    obstacle: np.ndarray  # measured, with no-data cells filled by an upper bound

    @property
    def shape(self) -> tuple[int, int]:
        return self.measured.shape

    @staticmethod
    def build(frame: DepthFrame, params: FgeParams) -> _WorkingGrid:
        heights = _heights_cell(frame)
        valid = np.isfinite(heights)
        # median depth from every 4th pixel of every 4th row: the same scale, 16x cheaper
        sample = frame.depth_m[::4, ::4]
        sample = sample[np.isfinite(sample)]
        median_depth = float(np.median(sample if sample.size else frame.depth_m[valid]))
        m_per_px = frame.camera.metres_per_pixel(median_depth)
        pool = max(1, int(round(params.grid_mm * 1e-3 / m_per_px)))
        heights_px = np.where(valid, heights, _NO_CONTACT_M).astype(np.float32)
        radius = max(1, int(round(_CORE_RADIUS_M / m_per_px)))
        core_px = cv2.erode(
            heights_px,
            np.ones((2 * radius + 1, 2 * radius + 1), np.uint8),
            borderType=cv2.BORDER_CONSTANT,
            borderValue=float(_NO_CONTACT_M),
        )
        measured = _max_pool(heights_px, pool)
        known = measured > _NO_CONTACT_M / 2
        cell_m = pool * m_per_px
        obstacle = _fill_unknown(measured, known, params.occlusion_slope * cell_m)
        return _WorkingGrid(pool, cell_m, core_px, measured, _max_pool(core_px, pool), obstacle)


def _heights_cell(frame: DepthFrame) -> np.ndarray:
    """Same as `frame.heights_cell()`, without building the (H, W, 3) point array (5x faster)."""
    cam = frame.camera
    R, t = cam.T_cell_camera[:3, :3], cam.T_cell_camera[:3, 3]
    x = ((np.arange(cam.width_px) - cam.cx_px) / cam.fx_px).astype(np.float32)
    y = ((np.arange(cam.height_px) - cam.cy_px) / cam.fy_px).astype(np.float32)
    z_per_depth = np.float32(R[2, 0]) * x[None, :] + np.float32(R[2, 1]) * y[:, None] + np.float32(R[2, 2])
    return frame.depth_m * z_per_depth + np.float32(t[2])


def _max_pool(image: np.ndarray, pool: int) -> np.ndarray:
    if pool == 1:
        return image.copy()
    h, w = image.shape
    padded = cv2.copyMakeBorder(image, 0, (-h) % pool, 0, (-w) % pool, cv2.BORDER_CONSTANT, value=float(_NO_CONTACT_M))
    # anchor (0, 0): each output pixel is the max of the block starting at it
    blocks = cv2.dilate(
        padded,
        np.ones((pool, pool), np.uint8),
        anchor=(0, 0),
        borderType=cv2.BORDER_CONSTANT,
        borderValue=float(_NO_CONTACT_M),
    )
    return np.ascontiguousarray(blocks[::pool, ::pool])


def _fill_unknown(measured: np.ndarray, known: np.ndarray, drop_per_cell_m: float) -> np.ndarray:
    """Give no-data cells an upper bound of the height they hide, on the safe side for the fingers.

    In these top-down scans no-data pixels are occlusion shadows: the sensor's line of sight
    to them grazes a raised edge nearby, so the hidden surface lies below that edge by at
    least `occlusion_slope` x the distance to it. The bound max(h_known - slope * distance)
    over known cells is therefore never below the truth, yet it lets a finger go down into a
    shadow a finger's width away from a cable, which treating unknown as obstacle would
    forbid beside every raised cable. Where the bound falls below the floor, it is the floor.
    (Dropouts of another cause, e.g. a specular part, are not covered by this bound.)
    """
    filled = np.where(known, measured, _NO_CONTACT_M).astype(np.float32)
    if known.all():
        return filled
    unknown = ~known
    top = float(measured[known].max()) if known.any() else 0.0
    n_steps = int(math.ceil(max(top, 0.0) / drop_per_cell_m)) + 1
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(n_steps):  # grows one cell per step (chessboard distance: a higher, safe bound)
        grown = cv2.dilate(filled, kernel) - np.float32(drop_per_cell_m)
        np.copyto(filled, np.maximum(filled, grown), where=unknown)
    np.copyto(filled, np.maximum(filled, np.float32(0.0)), where=unknown)
    return filled


@dataclass(frozen=True)
class _Slices:
    """Depth slices from the top of the scene downward, none with fingertips below the floor (z = 0).

    Slice s: fingertips at `tip_m[s]`; contact is object at or above `contact_m[s]`, which is
    `min_insertion_mm` higher (written as top - s * step so that slice 0 contains the top).
    """

    tip_m: np.ndarray
    contact_m: np.ndarray

    @property
    def size(self) -> int:
        return self.tip_m.size

    @staticmethod
    def build(grid: _WorkingGrid, params: FgeParams, below_top_m: float = 0.0) -> _Slices:
        """`n_slices` from `below_top_m` under the top of the scene down (fewer where the floor comes first)."""
        # top of the scene ignoring specks under 3x3 cells (sensor outliers), which would
        # otherwise pull every slice up; they stay obstacles in the collision test
        opened = cv2.morphologyEx(grid.measured, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        known = opened > _NO_CONTACT_M / 2
        if not known.any():
            return _Slices(np.empty(0, np.float32), np.empty(0, np.float32))
        top = opened[known].max() - np.float32(below_top_m)
        contact = top - np.arange(params.n_slices, dtype=np.float32) * np.float32(params.slice_step_mm * 1e-3)
        tip = contact - np.float32(params.min_insertion_mm * 1e-3)
        keep = tip >= 0.0
        return _Slices(tip[keep], contact[keep])


# ---------------------------------------------------------------------------- hand template


@dataclass(frozen=True)
class _HandCells:
    """The gripper's rectangles in working-grid cells, closing along +x of a rotated grid.

    Contact region: columns |dx| <= gap_half, rows |dy| <= rows_half. Each finger:
    `finger_cols` columns just outside the contact region, same rows.
    """

    gap_half: int
    finger_cols: int
    rows_half: int
    finger_length_m: float

    @staticmethod
    def build(params: FgeParams, cell_m: float) -> _HandCells:
        def cells(mm: float) -> float:
            return mm * 1e-3 / cell_m

        return _HandCells(
            gap_half=max(1, int(round(cells(params.opening_mm) / 2 - 0.5))),
            finger_cols=max(1, int(round(cells(params.finger_thickness_mm)))),
            rows_half=max(0, int(round(cells(params.finger_width_mm) / 2 - 0.5))),
            finger_length_m=params.finger_length_mm * 1e-3,
        )

    @property
    def rows(self) -> int:
        return 2 * self.rows_half + 1

    @property
    def contact_cols(self) -> int:
        return 2 * self.gap_half + 1


# ---------------------------------------------------------------------------- per rotation


def _graspability_at_angle(
    grid: _WorkingGrid, hand: _HandCells, slices: _Slices, angle: float, params: FgeParams
) -> tuple[np.ndarray, np.ndarray]:
    """(contact fraction, fingertip level) per cell for fingers closing along `angle`; 0 where not graspable."""
    rotation = _Rotation(grid.shape, angle)
    obstacle = rotation.forward(grid.obstacle, _OUTSIDE_M)
    measured = rotation.forward(grid.measured, _NO_CONTACT_M)
    core = rotation.forward(grid.core, _NO_CONTACT_M)

    # lowest fingertip level free of collisions: the fingers go down to the top of what is
    # under them, and the palm (finger_length above the tips) must clear the region between
    finger_top = _finger_footprint_max(obstacle, hand)
    between_top = cv2.dilate(
        obstacle,
        np.ones((hand.rows, hand.contact_cols), np.uint8),
        borderType=cv2.BORDER_CONSTANT,
        borderValue=float(_OUTSIDE_M),
    )
    lowest_tip = np.maximum(finger_top, between_top - np.float32(hand.finger_length_m))

    # deepest slice at or above that level (most contact for the same collision margin), but
    # no deeper than max_insertion below the top of what is between the fingers
    step = params.slice_step_mm * 1e-3
    shallowest_allowed_tip = np.maximum(lowest_tip, between_top - np.float32(params.max_insertion_mm * 1e-3))
    slice_index = np.floor((slices.tip_m[0] - shallowest_allowed_tip) / step).astype(np.int32)
    np.minimum(slice_index, slices.size - 1, out=slice_index)

    # the grasp centre itself must be well inside measured object at that slice's contact level
    deepest = np.maximum(slice_index, 0)
    feasible = (slice_index >= 0) & (core >= slices.contact_m[deepest])
    contact = _contact_fractions(measured, np.flatnonzero(feasible), slice_index.ravel(), slices, hand)
    tip_level = np.where(feasible, slices.tip_m[deepest], np.float32(0.0))
    return rotation.back(contact), rotation.back(tip_level)


def _contact_fractions(
    measured: np.ndarray, cells: np.ndarray, slice_of: np.ndarray, slices: _Slices, hand: _HandCells
) -> np.ndarray:
    """Fraction of the contact region at or above each cell's slice contact level (0 elsewhere).

    Each cell needs one slice only, so per slice: one integral image of the contact map, read
    at that slice's cells (four lookups each) instead of box-filtering the whole canvas.
    """
    h, w = measured.shape
    out = np.zeros(h * w, np.float32)
    if cells.size == 0:
        return out.reshape(h, w)
    cells = cells[np.argsort(slice_of[cells], kind="stable")]
    cell_slice = slice_of[cells]
    rows, cols = np.divmod(cells, w)
    top = np.clip(rows - hand.rows_half, 0, h)
    bottom = np.clip(rows + hand.rows_half + 1, 0, h)
    left = np.clip(cols - hand.gap_half, 0, w)
    right = np.clip(cols + hand.gap_half + 1, 0, w)
    area = np.float32(hand.rows * hand.contact_cols)  # outside the canvas counts as no contact
    starts = np.searchsorted(cell_slice, np.arange(slices.size + 1))
    for s in range(slices.size):
        a, b = starts[s], starts[s + 1]
        if a == b:
            continue
        table = cv2.integral((measured >= slices.contact_m[s]).view(np.uint8))
        t, d, lft, r = top[a:b], bottom[a:b], left[a:b], right[a:b]
        counts = table[d, r] - table[t, r] - table[d, lft] + table[t, lft]
        out[cells[a:b]] = counts / area
    return out.reshape(h, w)


def _finger_footprint_max(obstacle: np.ndarray, hand: _HandCells) -> np.ndarray:
    """Max height under either finger, for a hand centred at each cell."""
    cols = hand.finger_cols
    finger = cv2.dilate(
        obstacle, np.ones((hand.rows, cols), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=float(_OUTSIDE_M)
    )
    # `finger` at x covers columns x - cols//2 ... x - cols//2 + cols - 1; the right finger
    # spans gap_half+1 ... gap_half+cols from the centre, the left one the mirror image
    anchor = cols // 2
    right = _shift_columns(finger, hand.gap_half + 1 + anchor)
    left = _shift_columns(finger, -(hand.gap_half + cols) + anchor)
    return np.maximum(left, right)


def _shift_columns(image: np.ndarray, dx: int) -> np.ndarray:
    """out[:, x] = image[:, x + dx], outside the image = an obstacle."""
    out = np.full_like(image, _OUTSIDE_M)
    w = image.shape[1]
    if abs(dx) >= w:
        return out
    if dx >= 0:
        out[:, : w - dx] = image[:, dx:]
    else:
        out[:, -dx:] = image[:, : w + dx]
    return out


class _Rotation:
    """Maps the working grid to a canvas where the closing direction `angle` (image frame) is +x."""

    def __init__(self, shape: tuple[int, int], angle: float):
        h, w = shape
        c, s = math.cos(angle), math.sin(angle)
        rot = np.array([[c, s], [-s, c]])  # takes (cos a, sin a) to (1, 0)
        corners = rot @ np.array([[0, w - 1, 0, w - 1], [0, 0, h - 1, h - 1]], float)
        lo = np.floor(corners.min(axis=1))
        self.canvas = (
            int(np.ceil(corners.max(axis=1)[1] - lo[1])) + 1,
            int(np.ceil(corners.max(axis=1)[0] - lo[0])) + 1,
        )
        self.shape = shape
        self.matrix = np.hstack([rot, -lo[:, None]])

    def forward(self, image: np.ndarray, outside: np.float32) -> np.ndarray:
        return cv2.warpAffine(
            image,
            self.matrix,
            (self.canvas[1], self.canvas[0]),
            flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=float(outside),
        )

    def back(self, canvas_image: np.ndarray) -> np.ndarray:
        return cv2.warpAffine(
            canvas_image,
            self.matrix,
            (self.shape[1], self.shape[0]),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )


# ---------------------------------------------------------------------------- scoring


@dataclass(frozen=True)
class _GradientAlignment:
    """Weight (1 - c sin^2(angle - gradient direction))^2 per cell.

    c is the coherence of the local height-gradient structure tensor (1 on a straight
    cable's flanks, 0 on flat or isotropic ground), so the weight favours closing across a
    cable, onto its flanks, and leaves blobs and crossings unweighted. Written with
    cos/sin of 2*angle so that each rotation costs two multiply-adds.
    """

    half_a: np.ndarray  # c cos(2 theta_g) / 2
    half_b: np.ndarray  # c sin(2 theta_g) / 2
    base: np.ndarray  # 1 - c / 2

    @staticmethod
    def build(grid: _WorkingGrid, hand: _HandCells, strength: float) -> _GradientAlignment:
        heights = np.maximum(grid.obstacle, np.float32(0.0))
        gx = cv2.Sobel(heights, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(heights, cv2.CV_32F, 0, 1, ksize=3)
        # window ~ the finger face: the flanks the fingers will meet
        sigma = max(1.0, hand.rows_half)
        jxx = cv2.GaussianBlur(gx * gx, (0, 0), sigma)
        jyy = cv2.GaussianBlur(gy * gy, (0, 0), sigma)
        jxy = cv2.GaussianBlur(gx * gy, (0, 0), sigma)
        trace = jxx + jyy
        scale = np.where(trace > 1e-12, np.float32(strength) / np.maximum(trace, 1e-12), 0.0).astype(np.float32)
        a = (jxx - jyy) * scale  # c cos(2 theta_g)
        b = 2.0 * jxy * scale  # c sin(2 theta_g)
        coherence = np.sqrt(a * a + b * b)
        return _GradientAlignment(a / 2, b / 2, 1.0 - coherence / 2)

    def weight(self, angle: float) -> np.ndarray:
        w = self.base + self.half_a * np.float32(math.cos(2 * angle)) + self.half_b * np.float32(math.sin(2 * angle))
        return w * w


def _smooth(image: np.ndarray, sigma_cells: float) -> np.ndarray:
    if sigma_cells <= 0:
        return image
    return cv2.GaussianBlur(image, (0, 0), sigma_cells, borderType=cv2.BORDER_CONSTANT)


# ---------------------------------------------------------------------------- candidates


@dataclass(frozen=True)
class _Candidate:
    u_px: int
    v_px: int
    row: int  # working-grid cell
    col: int
    rotation: int
    score: float


def _pick_candidates(
    scores: np.ndarray, grid: _WorkingGrid, params: FgeParams, allowed_px: np.ndarray | None = None
) -> list[_Candidate]:
    best = scores.max(axis=0)
    best_rotation = scores.argmax(axis=0)  # first maximum: deterministic
    peaks = (best >= cv2.dilate(best, np.ones((3, 3), np.uint8))) & (best >= params.min_score) & (best > 0)
    rows, cols = np.nonzero(peaks)
    if rows.size == 0:
        return []
    u, v = _refine_to_pixels(grid, rows, cols)
    h, w = grid.core_px.shape
    m = params.border_margin_px
    inside = (u >= m) & (u < w - m) & (v >= m) & (v < h - m)
    if allowed_px is not None:
        inside &= allowed_px[v, u]
    rows, cols, u, v = rows[inside], cols[inside], u[inside], v[inside]
    score = best[rows, cols]
    order = np.lexsort((u, v, -score))  # best first, ties by position: deterministic
    m_per_px = grid.cell_m / grid.pool
    min_distance_px = params.min_distance_mm * 1e-3 / m_per_px
    kept: list[_Candidate] = []
    alive = np.ones(order.size, bool)
    us, vs = u[order].astype(float), v[order].astype(float)
    for i in range(order.size):
        if not alive[i]:
            continue
        j = order[i]
        kept.append(
            _Candidate(
                int(u[j]), int(v[j]), int(rows[j]), int(cols[j]), int(best_rotation[rows[j], cols[j]]), float(score[j])
            )
        )
        if len(kept) == params.top_k:
            break
        alive &= (us - us[i]) ** 2 + (vs - vs[i]) ** 2 >= min_distance_px**2
    return kept


def _refine_to_pixels(grid: _WorkingGrid, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The frame pixel of each cell deepest inside the object (highest eroded height): never a no-data pixel."""
    k = grid.pool
    h, w = grid.core_px.shape
    offsets = np.arange(k)
    v = np.minimum(rows[:, None, None] * k + offsets[None, :, None], h - 1)
    u = np.minimum(cols[:, None, None] * k + offsets[None, None, :], w - 1)
    v, u = np.broadcast_arrays(v, u)
    block = grid.core_px[v, u].reshape(rows.size, k * k)
    pick = block.argmax(axis=1)
    return u.reshape(rows.size, -1)[np.arange(rows.size), pick], v.reshape(rows.size, -1)[np.arange(rows.size), pick]


def _to_grasp(
    frame: DepthFrame, grid: _WorkingGrid, c: _Candidate, angles: np.ndarray, z_maps: np.ndarray
) -> GraspCandidate:
    cam = frame.camera
    angle = float(angles[c.rotation])
    z_m = float(z_maps[c.rotation, c.row, c.col])
    # grasp centre where the ray through the pixel meets the fingertip level
    ray_cell = cam.T_cell_camera[:3, :3] @ np.array(
        [(c.u_px - cam.cx_px) / cam.fx_px, (c.v_px - cam.cy_px) / cam.fy_px, 1.0]
    )
    depth = (z_m - cam.T_cell_camera[2, 3]) / ray_cell[2]
    x_m, y_m, _ = cam.pixel_to_cell(c.u_px, c.v_px, depth)
    return GraspCandidate(
        u_px=c.u_px,
        v_px=c.v_px,
        angle_image_rad=angle,
        score=c.score,
        x_m=float(x_m),
        y_m=float(y_m),
        z_m=z_m,
        yaw_rad=cam.image_angle_to_cell_yaw(angle),
    )
