"""A PNG per plan: the depth image, the top grasp candidates and the chosen action-grasp pair."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from cell.config import HandConfig
from core.actions import ACTION_NAMES
from core.observation import DepthFrame
from policy.plan import GraspCandidate, Plan

CANDIDATE_BGR = (255, 200, 0)
CHOSEN_BGR = (0, 0, 255)


def height_image(frame: DepthFrame) -> np.ndarray:
    """Heights as a colour image, brighter/warmer = higher; no-data pixels black."""
    heights = frame.heights_cell()
    valid = np.isfinite(heights)
    out = np.zeros(heights.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(heights[valid], [1, 99.5])
        scaled = np.clip((heights - lo) / max(hi - lo, 1e-6), 0, 1)
        grey = np.where(valid, scaled * 255, 0).astype(np.uint8)
        out = cv2.applyColorMap(grey, cv2.COLORMAP_VIRIDIS)
        out[~valid] = 0
    return out


def _finger_boxes(grasp: GraspCandidate, hand: HandConfig, px_per_mm: float):
    """The two finger footprints as rotated rectangles (centre, size, angle in degrees)."""
    c, s = np.cos(grasp.angle_image_rad), np.sin(grasp.angle_image_rad)
    offset_px = (hand.opening_mm + hand.finger_thickness_mm) / 2 * px_per_mm
    size = (hand.finger_thickness_mm * px_per_mm, hand.finger_width_mm * px_per_mm)
    angle_deg = np.degrees(grasp.angle_image_rad)
    return [
        ((grasp.u_px + sign * offset_px * c, grasp.v_px + sign * offset_px * s), size, angle_deg) for sign in (-1, 1)
    ]


def _draw_grasp(image, grasp, hand, px_per_mm, colour, thickness):
    for box in _finger_boxes(grasp, hand, px_per_mm):
        cv2.drawContours(image, [np.intp(cv2.boxPoints(box))], 0, colour, thickness)
    cv2.circle(image, (grasp.u_px, grasp.v_px), 2, colour, -1)


def render_plan(frame: DepthFrame, plan: Plan, hand: HandConfig, max_candidates: int = 10) -> np.ndarray:
    image = height_image(frame)
    depth = float(np.nanmedian(frame.depth_m))
    px_per_mm = 1.0 / (frame.camera.metres_per_pixel(depth) * 1000)
    for rank, grasp in enumerate(plan.grasps[:max_candidates], start=1):
        _draw_grasp(image, grasp, hand, px_per_mm, CANDIDATE_BGR, 1)
        cv2.putText(
            image,
            str(rank),
            (grasp.u_px + 6, grasp.v_px - 6),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            CANDIDATE_BGR,
            1,
            cv2.LINE_AA,
        )
    _draw_grasp(image, plan.grasp, hand, px_per_mm, CHOSEN_BGR, 2)
    lines = [
        f"{plan.policy}: {plan.action.name} (A={plan.action.complexity}) at "
        f"({plan.grasp.u_px},{plan.grasp.v_px}) FGE {plan.grasp.score:.2f}"
    ]
    if plan.pair_scores is not None:
        index = plan.grasps.index(plan.grasp)
        lines.append(" ".join(f"{n}:{p:.2f}" for n, p in zip(ACTION_NAMES, plan.pair_scores[index])))
    banner = np.zeros((18 * len(lines) + 6, image.shape[1], 3), np.uint8)
    for i, text in enumerate(lines):
        cv2.putText(banner, text, (4, 16 + 18 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([banner, image])


def save_plan_image(path: Path, frame: DepthFrame, plan: Plan, hand: HandConfig) -> None:
    if not cv2.imwrite(str(path), render_plan(frame, plan, hand)):
        raise OSError(f"could not write plan image {path}")
