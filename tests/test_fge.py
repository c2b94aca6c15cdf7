"""Fast Graspability Evaluation: synthetic scenes with known answers, the six real images, the loader."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.depth_images import FLOOR_LEVEL, height_image_to_frame, load_height_png
from core.observation import BadObservation, CameraModel, DepthFrame
from policy.fge import FgeParams, _heights_cell, detect_grasps
from policy.plan import NoGraspFound

MM_PER_PX = 0.65  # synthetic scenes use the real images' scale
CABLE_MM = 9.0
REAL_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real-depth"
REAL_IMAGES = [REAL_DIR / f"depth{i}.png" for i in range(6)]
needs_real = pytest.mark.skipif(
    not all(p.is_file() for p in REAL_IMAGES),
    reason=f"real depth images not found in {REAL_DIR} (public data kept outside the repo)",
)


# ---------------------------------------------------------------------------- synthetic scenes


def frame_from_heights(height_m: np.ndarray, camera_height_m: float = 1.0, yaw_rad: float = 0.0) -> DepthFrame:
    h, w = height_m.shape
    camera = CameraModel.looking_down(
        w,
        h,
        focal_px=camera_height_m / (MM_PER_PX * 1e-3),
        position_cell_m=(0.3, -0.1, camera_height_m),
        yaw_rad=yaw_rad,
    )
    return DepthFrame((camera_height_m - height_m).astype(np.float32), camera, stamp_s=0.0)


def pixel_grid(shape):
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    return u, v


def distance_to_line_px(u, v, point, angle):
    """Distance (px) from (u, v) to the line through `point` along `angle` (image frame)."""
    return np.abs(-(u - point[0]) * math.sin(angle) + (v - point[1]) * math.cos(angle))


def add_cable(height_m, point, angle, diameter_mm=CABLE_MM, base_m=0.0):
    """A round cable lying along a straight line, on a support at `base_m`."""
    u, v = pixel_grid(height_m.shape)
    r = diameter_mm / 2
    d = distance_to_line_px(u, v, point, angle) * MM_PER_PX
    profile = np.where(d < r, base_m + (r + np.sqrt(np.maximum(r * r - d * d, 0.0))) * 1e-3, 0.0)
    np.maximum(height_m, profile.astype(np.float32), out=height_m)
    return height_m


def angle_difference(a, b):
    """Smallest difference between two undirected directions (mod pi)."""
    d = (a - b) % math.pi
    return min(d, math.pi - d)


def several_cables(seed=3, shape=(420, 480), n=7):
    rng = np.random.default_rng(seed)
    heights = np.zeros(shape, np.float32)
    for k in range(n):
        point = (rng.uniform(60, shape[1] - 60), rng.uniform(60, shape[0] - 60))
        add_cable(heights, point, rng.uniform(0, math.pi), base_m=0.0 if k < 3 else 0.008 * (k - 2))
    return heights


# ---------------------------------------------------------------------------- one straight cable


@pytest.mark.parametrize("cable_angle_deg", [0.0, 30.0, 75.0, 90.0, 140.0])
def test_single_cable_is_grasped_across_it_below_its_top(cable_angle_deg):
    params = FgeParams()
    cable_angle = math.radians(cable_angle_deg)
    centre = (240.0, 210.0)
    frame = frame_from_heights(add_cable(np.zeros((420, 480), np.float32), centre, cable_angle))
    grasps = detect_grasps(frame, params)

    assert grasps
    step = math.pi / params.n_rotations
    top_m = CABLE_MM * 1e-3
    for g in grasps:
        assert distance_to_line_px(g.u_px, g.v_px, centre, cable_angle) <= CABLE_MM / 2 / MM_PER_PX, g
        assert angle_difference(g.angle_image_rad, cable_angle + math.pi / 2) <= step + 1e-9, g
        assert 0.0 <= g.angle_image_rad < math.pi
        assert 0.0 <= g.z_m <= top_m - params.min_insertion_mm * 1e-3 + 1e-6, g
        assert g.yaw_rad == pytest.approx(frame.camera.image_angle_to_cell_yaw(g.angle_image_rad))
        # (x, y) is the grasp centre at the fingertip level, from the camera model
        u, v, depth = frame.camera.cell_to_pixel(np.array([g.x_m, g.y_m, g.z_m]))
        assert (u, v) == pytest.approx((g.u_px, g.v_px), abs=1e-6)
        assert depth == pytest.approx(1.0 - g.z_m, abs=1e-6)


def test_yawed_camera_maps_the_closing_direction_into_the_cell():
    frame = frame_from_heights(add_cable(np.zeros((420, 480), np.float32), (240, 210), 0.0), yaw_rad=0.7)
    grasps = detect_grasps(frame)
    # a cable along image u is along cell direction yaw 0.7; closing across it: 0.7 +- pi/2
    for g in grasps:
        assert angle_difference(g.yaw_rad, 0.7 + math.pi / 2) <= math.pi / 8 + 1e-9


def test_heights_helper_matches_the_frame_model():
    heights = several_cables()
    frame = frame_from_heights(heights, yaw_rad=0.3)
    tilted = dataclasses.replace(frame.camera, T_cell_camera=frame.camera.T_cell_camera @ _tilt(0.05))
    for f in (frame, dataclasses.replace(frame, camera=tilted)):
        np.testing.assert_allclose(_heights_cell(f), f.heights_cell(), atol=1e-6)


def _tilt(rad):
    c, s = math.cos(rad), math.sin(rad)
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
    return T


def test_fingers_that_would_hit_a_tall_block_give_no_grasp_there():
    params = FgeParams()
    heights = np.zeros((420, 480), np.float32)
    heights[:, :140] = 0.060  # a 60 mm block (a bin wall), wider than the opening
    near = (140 + 12 / MM_PER_PX, 0.0)  # cable axis 12 mm from the block face: a finger must land on the block
    far = (400.0, 0.0)  # same cable far from the block: free
    add_cable(heights, near, math.pi / 2)
    add_cable(heights, far, math.pi / 2)
    grasps = detect_grasps(frame_from_heights(heights), params)

    assert grasps, "the far cable is graspable"
    assert all(abs(g.u_px - far[0]) <= CABLE_MM / 2 / MM_PER_PX for g in grasps), [(g.u_px, g.v_px) for g in grasps]
    # without the block, the near cable is graspable too (so the block is what forbids it)
    heights[:, :140] = 0.0
    add_cable(heights, near, math.pi / 2)
    free = detect_grasps(frame_from_heights(heights), dataclasses.replace(params, top_k=40))
    assert any(abs(g.u_px - near[0]) <= CABLE_MM / 2 / MM_PER_PX for g in free)


def test_palm_limits_how_deep_the_fingers_go_beside_a_tall_narrow_post():
    params = FgeParams()
    heights = np.zeros((420, 480), np.float32)
    post = slice(240 - int(10 / MM_PER_PX), 240 + int(10 / MM_PER_PX))  # 20 mm wide: fits between the fingers
    heights[:, post] = 0.060
    grasps = detect_grasps(frame_from_heights(heights), params)
    assert grasps
    for g in grasps:
        assert 240 - 10 / MM_PER_PX <= g.u_px < 240 + 10 / MM_PER_PX
        # the palm sits finger_length above the tips and must clear the post's top
        assert 0.060 - params.finger_length_mm * 1e-3 - 1e-6 <= g.z_m <= 0.060 - params.min_insertion_mm * 1e-3


def test_a_ribbon_lower_than_the_insertion_depth_is_not_graspable():
    heights = np.zeros((300, 320), np.float32)
    heights[:, 160 - 7 : 160 + 7] = 0.003  # 9 mm wide, 3 mm high: the fingertips cannot get 4 mm below its top
    frame = frame_from_heights(heights)
    with pytest.raises(NoGraspFound):
        detect_grasps(frame, FgeParams(min_insertion_mm=4.0))
    grasps = detect_grasps(frame, FgeParams(min_insertion_mm=2.0))
    assert grasps and all(abs(g.u_px - 160) <= 7 and g.z_m <= 0.001 + 1e-6 for g in grasps)


def test_a_sensor_speck_above_everything_does_not_hide_the_scene():
    heights = add_cable(np.zeros((420, 480), np.float32), (240, 210), 0.0)
    heights[50:52, 60:62] = 0.5  # a 2x2 px outlier half a metre up
    grasps = detect_grasps(frame_from_heights(heights))
    assert grasps and all(abs(g.v_px - 210) <= CABLE_MM / 2 / MM_PER_PX for g in grasps)


def test_a_cable_further_below_the_top_than_the_slices_reach_is_found_by_a_deeper_sweep():
    params = FgeParams()
    heights = add_cable(np.zeros((420, 480), np.float32), (330, 210), math.pi / 2)  # flat on the floor
    reach_m = params.n_slices * params.slice_step_mm * 1e-3
    heights[:, :140] = reach_m + 0.05  # a tall block wider than the opening (a harness stood up against a wall)
    grasps = detect_grasps(frame_from_heights(heights), params)
    assert grasps and all(abs(g.u_px - 330) <= CABLE_MM / 2 / MM_PER_PX for g in grasps)
    assert all(g.z_m < 0.01 for g in grasps)


def test_empty_floor_raises_no_grasp_found():
    with pytest.raises(NoGraspFound):
        detect_grasps(frame_from_heights(np.zeros((300, 320), np.float32)))
    noisy = np.random.default_rng(0).normal(0.0, 0.0005, (300, 320)).astype(np.float32)
    with pytest.raises(NoGraspFound):
        detect_grasps(frame_from_heights(noisy))


def test_candidates_are_ranked_spread_apart_and_off_the_border():
    params = FgeParams(border_margin_px=40, top_k=12)
    heights = several_cables()
    add_cable(heights, (240, 0), math.pi / 2)  # runs off the top and bottom borders
    frame = frame_from_heights(heights)
    grasps = detect_grasps(frame, params)

    assert 1 < len(grasps) <= params.top_k
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    assert all(params.min_score <= s <= 1.0 for s in scores)
    min_px = params.min_distance_mm / MM_PER_PX
    for i, a in enumerate(grasps):
        for b in grasps[i + 1 :]:
            assert math.hypot(a.u_px - b.u_px, a.v_px - b.v_px) >= min_px - 1e-9
    h, w = heights.shape
    m = params.border_margin_px
    assert all(m <= g.u_px < w - m and m <= g.v_px < h - m for g in grasps)
    # the margin is what keeps them off: without it some candidate comes closer to the border
    loose = detect_grasps(frame, dataclasses.replace(params, border_margin_px=0, top_k=60))
    assert any(min(g.u_px, g.v_px, w - 1 - g.u_px, h - 1 - g.v_px) < m for g in loose)


def test_two_runs_give_identical_candidates():
    frame = frame_from_heights(several_cables(seed=5))
    assert detect_grasps(frame) == detect_grasps(frame)


def test_top_k_and_min_score_are_obeyed():
    frame = frame_from_heights(several_cables())
    assert len(detect_grasps(frame, FgeParams(top_k=2))) == 2
    with pytest.raises(NoGraspFound):
        detect_grasps(frame, FgeParams(min_score=1.0))


# ---------------------------------------------------------------------------- unknown (NaN) pixels


def test_occlusion_shadow_beside_a_cable_does_not_block_the_fingers():
    heights = add_cable(np.zeros((420, 480), np.float32), (240, 210), math.pi / 2)
    frame = frame_from_heights(heights)
    shadow = np.zeros(heights.shape, bool)
    shadow[:, 240 + int(CABLE_MM / 2 / MM_PER_PX) : 240 + int(30 / MM_PER_PX)] = True  # 25 mm strip
    frame.depth_m[shadow] = np.nan
    grasps = detect_grasps(frame)
    assert grasps
    for g in grasps:
        assert abs(g.u_px - 240) <= CABLE_MM / 2 / MM_PER_PX
        assert np.isfinite(frame.depth_m[g.v_px, g.u_px])


def test_unknown_pixels_next_to_a_tall_block_count_as_obstacle():
    params = FgeParams()
    heights = np.zeros((420, 480), np.float32)
    face = 140
    heights[:, :face] = 0.060
    cable_u = face + 30 / MM_PER_PX  # the near finger lands 2-10 mm from the block face
    add_cable(heights, (cable_u, 0.0), math.pi / 2)
    seen = detect_grasps(frame_from_heights(heights), params)
    assert any(abs(g.u_px - cable_u) <= CABLE_MM / 2 / MM_PER_PX for g in seen), "graspable when the gap is seen"

    frame = frame_from_heights(heights)
    frame.depth_m[:, face : int(cable_u - CABLE_MM / 2 / MM_PER_PX)] = np.nan  # the block's shadow hides the gap
    try:
        hidden = detect_grasps(frame, params)
    except NoGraspFound:
        hidden = []
    assert not any(abs(g.u_px - cable_u) <= CABLE_MM / 2 / MM_PER_PX for g in hidden)


def test_unknown_pixels_are_never_grasped():
    heights = np.zeros((300, 320), np.float32)
    frame = frame_from_heights(heights)
    frame.depth_m[100:160, 100:200] = np.nan  # a hole in the floor, could hide anything
    with pytest.raises(NoGraspFound):
        detect_grasps(frame)
    cable = frame_from_heights(add_cable(np.zeros((300, 320), np.float32), (160, 150), 0.0))
    cable.depth_m[:, 140:180] = np.nan  # a stretch of the cable is not seen
    for g in detect_grasps(cable):
        assert np.isfinite(cable.depth_m[max(g.v_px - 2, 0) : g.v_px + 3, max(g.u_px - 2, 0) : g.u_px + 3]).all()


def test_an_invalid_frame_is_rejected():
    frame = frame_from_heights(np.zeros((100, 120), np.float32))
    with pytest.raises(BadObservation):
        detect_grasps(dataclasses.replace(frame, depth_m=np.full((100, 120), np.nan, np.float32)))
    with pytest.raises(BadObservation):
        detect_grasps(dataclasses.replace(frame, depth_m=frame.depth_m.astype(np.float64)))


# ---------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    "field, value",
    [
        ("opening_mm", 0.0),
        ("finger_width_mm", -1.0),
        ("finger_thickness_mm", float("nan")),
        ("finger_length_mm", 3.0),
        ("n_rotations", 0),
        ("n_rotations", 2.5),
        ("slice_step_mm", 0.0),
        ("n_slices", 0),
        ("min_insertion_mm", -1.0),
        ("smoothing_sigma_mm", -0.5),
        ("min_distance_mm", -1.0),
        ("border_margin_px", -1),
        ("min_score", 1.5),
        ("top_k", 0),
        ("top_k", True),
        ("grid_mm", 5.0),
        ("occlusion_slope", 0.0),
        ("alignment_weight", 2.0),
        ("opening_mm", "40"),
    ],
)
def test_bad_params_raise_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        FgeParams(**{field: value})


# ---------------------------------------------------------------------------- the loader


def test_loader_builds_the_assumed_scale(tmp_path):
    levels = np.full((60, 80), FLOOR_LEVEL, np.uint8)
    levels[10:20, 10:30] = 52
    levels[30:40, 40:50] = 0
    path = tmp_path / "d.png"
    cv2.imwrite(str(path), cv2.merge([levels] * 3))
    frame = load_height_png(path, mm_per_px=0.5, mm_per_level=0.2, camera_height_m=1.2)
    frame.validate()
    assert frame.camera.metres_per_pixel(1.2) == pytest.approx(0.5e-3)
    heights = frame.heights_cell()
    assert heights[15, 15] == pytest.approx(50 * 0.2e-3, abs=1e-6)
    assert heights[50, 70] == pytest.approx(0.0, abs=1e-6)  # the floor is the cell's z = 0
    assert np.isnan(frame.depth_m[35, 45])  # level 0: no data
    assert not np.isnan(load_height_png(path, zero_is_no_data=False).depth_m[35, 45])


def test_loader_rejects_missing_corrupt_and_colour_files(tmp_path, rejects_missing_and_garbage):
    png_of_nothing = b"\x89PNG\r\n\x1a\nnot really a png"
    rejects_missing_and_garbage(load_height_png, BadObservation, ".png", png_of_nothing, "corrupt")
    colour = np.zeros((20, 20, 3), np.uint8)
    colour[..., 2] = 200
    cv2.imwrite(str(tmp_path / "colour.png"), colour)
    with pytest.raises(BadObservation, match="colour"):
        load_height_png(tmp_path / "colour.png")
    cv2.imwrite(str(tmp_path / "deep.png"), np.zeros((20, 20), np.uint16))
    with pytest.raises(BadObservation, match="8-bit"):
        load_height_png(tmp_path / "deep.png")
    with pytest.raises(BadObservation):
        height_image_to_frame(np.zeros((0, 5), np.uint8))


# ---------------------------------------------------------------------------- the six real images


@pytest.fixture(scope="module")
def real_frames():
    return [load_height_png(p) for p in REAL_IMAGES]


@needs_real
def test_real_images_are_deterministic(real_frames):
    for frame in real_frames:
        assert detect_grasps(frame) == detect_grasps(frame)


@needs_real
def test_real_image_candidates_lie_on_harnesses(real_frames):
    params = FgeParams()
    clearly_above_floor = FLOOR_LEVEL + 10  # 2 mm at the assumed 0.2 mm per level
    for path, frame in zip(REAL_IMAGES, real_frames):
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        grasps = detect_grasps(frame, params)
        # depth1 holds one lone harness: with candidates 20 mm apart and the fingers kept within
        # max_insertion of the top, a few spots beside its connectors drop out
        assert len(grasps) >= params.top_k - 2, path.name
        for g in grasps:
            around = grey[g.v_px - 2 : g.v_px + 3, g.u_px - 2 : g.u_px + 3]
            assert around.min() >= clearly_above_floor, (path.name, g.as_dict(), around)
            # the fingertips go below the harness top seen at the centre
            top_m = (int(grey[g.v_px, g.u_px]) - FLOOR_LEVEL) * 0.2e-3
            assert g.z_m <= top_m - params.min_insertion_mm * 1e-3 + 1e-6, (path.name, g.as_dict())


def test_fingers_close_on_the_top_cable_of_a_crossing_not_the_one_under_it():
    params = FgeParams()
    heights = add_cable(np.zeros((420, 480), np.float32), (240.0, 210.0), 0.0)  # lower cable, top at 9 mm
    add_cable(heights, (240.0, 210.0), math.pi / 2, base_m=CABLE_MM * 1e-3)  # upper cable lies across it
    grasps = detect_grasps(frame_from_heights(heights), params)
    lower_centre_m = CABLE_MM / 2 * 1e-3
    for g in grasps:
        # fingertips never sink past max_insertion below the top between the fingers, so at the
        # crossing they stay well above the lower cable's centre line and cannot pinch it too
        u0, u1 = g.u_px - 40, g.u_px + 40
        top_m = float(heights[max(g.v_px - 40, 0) : g.v_px + 40, max(u0, 0) : u1].max())
        assert g.z_m >= top_m - params.max_insertion_mm * 1e-3 - 1e-6, g.as_dict()
        if top_m > 1.5 * CABLE_MM * 1e-3:  # near the crossing
            assert g.z_m > lower_centre_m + 3e-3, g.as_dict()


def test_max_insertion_below_min_insertion_is_rejected():
    with pytest.raises(ValueError, match="max_insertion_mm"):
        FgeParams(min_insertion_mm=5.0, max_insertion_mm=4.0)
