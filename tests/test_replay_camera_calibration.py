"""Camera-to-cell calibration (rigid fit, residual, file) and the replay camera (npy, PNG, sidecar)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from core.depth_images import load_height_png
from core.observation import CameraModel
from hal.calibration import (
    CalibrationFileError,
    CameraCalibration,
    DegenerateCalibration,
    Intrinsics,
    camera_model,
    camera_points,
    fit_rigid_transform,
    load_calibration,
    save_calibration,
)
from hal.errors import DeviceFault, DeviceTimeout
from hal.fake.clock import SimClock
from hal.replay_camera import ReplayCamera, ReplayExhausted

REAL_DEPTH = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-depth"
INTRINSICS = Intrinsics(width_px=64, height_px=48, fx_px=60.0, fy_px=62.0, cx_px=31.0, cy_px=24.5)


def random_pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, rng.uniform(-1, 1, 3)
    return T


def to_camera(T_cell_camera, p_cell):
    R, t = T_cell_camera[:3, :3], T_cell_camera[:3, 3]
    return (np.asarray(p_cell) - t) @ R  # R.T @ (p - t), row-wise


def rotation_error_rad(R_a, R_b) -> float:
    return float(np.arccos(np.clip((np.trace(R_a.T @ R_b) - 1) / 2, -1, 1)))


# ---- calibration: the fit ---------------------------------------------------------------------


def test_exact_recovery_without_noise():
    rng = np.random.default_rng(1)
    T = random_pose(rng)
    p_cell = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.3, 0.2], (10, 3))
    calibration = fit_rigid_transform(to_camera(T, p_cell), p_cell)
    np.testing.assert_allclose(calibration.T_cell_camera, T, atol=1e-12)
    assert calibration.rms_residual_m < 1e-12 and calibration.n_points == 10


def test_recovery_with_noise_and_its_residual():
    rng = np.random.default_rng(2)
    T = random_pose(rng)
    sigma_m = 0.0005
    p_cell = rng.uniform([0.3, -0.2, 0.0], [0.7, 0.3, 0.2], (40, 3))
    p_camera = to_camera(T, p_cell) + rng.normal(0, sigma_m, (40, 3))
    calibration = fit_rigid_transform(p_camera, p_cell)
    assert rotation_error_rad(calibration.T_cell_camera[:3, :3], T[:3, :3]) < np.radians(0.3)
    assert np.linalg.norm(calibration.T_cell_camera[:3, 3] - T[:3, 3]) < 0.002
    # the residual of 3-D Gaussian noise: about sigma * sqrt(3), less the few degrees of freedom fitted
    assert 0.7 * sigma_m * np.sqrt(3) < calibration.rms_residual_m < 1.1 * sigma_m * np.sqrt(3)
    residuals = calibration.residuals_m(p_camera, p_cell)
    assert calibration.max_residual_m == pytest.approx(residuals.max())
    assert calibration.rms_residual_m == pytest.approx(np.sqrt(np.mean(residuals**2)))


def test_residual_values_of_a_non_rigid_pair():
    """A square seen 1 % too large: by symmetry the best rigid fit is the identity, each corner off by
    1 % of its 0.1 * sqrt(2) m radius."""
    square = np.array([[0.1, 0.1, 0.5], [-0.1, 0.1, 0.5], [-0.1, -0.1, 0.5], [0.1, -0.1, 0.5]])
    centre = square.mean(axis=0)
    scaled = centre + (square - centre) * 1.01
    calibration = fit_rigid_transform(square, scaled)
    np.testing.assert_allclose(calibration.T_cell_camera, np.eye(4), atol=1e-12)
    assert calibration.rms_residual_m == pytest.approx(0.001 * np.sqrt(2), rel=1e-9)
    assert calibration.max_residual_m == pytest.approx(0.001 * np.sqrt(2), rel=1e-9)


def test_planar_and_mirrored_points_give_a_proper_rotation():
    rng = np.random.default_rng(3)
    T = random_pose(rng)
    p_cell = np.column_stack([rng.uniform(0.3, 0.7, 8), rng.uniform(-0.2, 0.3, 8), np.zeros(8)])  # bin floor
    p_camera = to_camera(T, p_cell) + rng.normal(0, 1e-4, (8, 3))
    calibration = fit_rigid_transform(p_camera, p_cell)
    assert np.linalg.det(calibration.T_cell_camera[:3, :3]) == pytest.approx(1.0)
    assert rotation_error_rad(calibration.T_cell_camera[:3, :3], T[:3, :3]) < np.radians(0.2)
    mirrored = fit_rigid_transform(p_camera * [1, 1, -1], p_cell + rng.normal(0, 0.01, (8, 3)))
    assert np.linalg.det(mirrored.T_cell_camera[:3, :3]) == pytest.approx(1.0)  # never a reflection


@pytest.mark.parametrize(
    "p_camera, p_cell, words",
    [
        (np.zeros((2, 3)), np.zeros((2, 3)), "at least 3"),
        (np.zeros((4, 3)), np.zeros((5, 3)), "same N"),
        (np.zeros((4, 2)), np.zeros((4, 2)), r"\(N, 3\)"),
        (
            np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 1e-5]]) * 0.1,
            np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 1e-5]]) * 0.1,
            "collinear",
        ),
        (np.array([[0, 0, 0], [1, 0, 0], [0, 1, np.nan]]), np.eye(3), "finite"),
    ],
)
def test_degenerate_input_is_a_clear_error(p_camera, p_cell, words):
    with pytest.raises(DegenerateCalibration, match=words):
        fit_rigid_transform(p_camera, p_cell)


def test_collinear_cell_points_are_refused_too():
    line = np.column_stack([np.linspace(0, 0.3, 5), np.zeros(5), np.zeros(5)])
    spread = line + [[0, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0, 0.1, 0.1], [0, -0.1, 0]]
    with pytest.raises(DegenerateCalibration, match="cell points"):
        fit_rigid_transform(spread, line)


def test_markers_seen_in_depth_map_through_the_camera_model():
    """Markers at known cell points, seen as pixels + depth: the fitted model maps pixels back onto them."""
    rng = np.random.default_rng(4)
    truth = CameraModel.looking_down(64, 48, 60.0, (0.5, 0.05, 1.0), yaw_rad=0.3)
    p_cell = rng.uniform([0.35, -0.1, 0.0], [0.65, 0.2, 0.1], (12, 3))
    uvd = np.array([truth.cell_to_pixel(p) for p in p_cell])
    intrinsics = Intrinsics(64, 48, truth.fx_px, truth.fy_px, truth.cx_px, truth.cy_px)
    calibration = fit_rigid_transform(camera_points(intrinsics, *uvd.T), p_cell, intrinsics=intrinsics)
    model = camera_model(calibration)
    np.testing.assert_allclose(model.T_cell_camera, truth.T_cell_camera, atol=1e-9)
    for (u, v, d), p in zip(uvd, p_cell):
        np.testing.assert_allclose(model.pixel_to_cell(u, v, d), p, atol=1e-9)
    with pytest.raises(ValueError, match="intrinsics"):
        camera_model(CameraCalibration(np.eye(4), 0.0, 0.0, 3))


# ---- calibration: the file --------------------------------------------------------------------


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    T = random_pose(rng)
    p_cell = rng.uniform(0, 0.5, (6, 3))
    calibration = fit_rigid_transform(to_camera(T, p_cell) + rng.normal(0, 1e-4, (6, 3)), p_cell, intrinsics=INTRINSICS)
    path = save_calibration(calibration, tmp_path / "calibration.toml")
    loaded = load_calibration(path)
    assert np.array_equal(loaded.T_cell_camera, calibration.T_cell_camera)  # exact: floats written by repr
    assert (loaded.rms_residual_m, loaded.max_residual_m, loaded.n_points) == (
        calibration.rms_residual_m,
        calibration.max_residual_m,
        6,
    )
    assert loaded.intrinsics == INTRINSICS
    without = save_calibration(CameraCalibration(T, 0.001, 0.002, 3), tmp_path / "bare.toml")
    assert load_calibration(without).intrinsics is None


def test_missing_calibration_file_names_it(tmp_path):
    with pytest.raises(CalibrationFileError, match="nowhere.toml.*does not exist") as raised:
        load_calibration(tmp_path / "nowhere.toml")
    assert isinstance(raised.value, DeviceFault)


@pytest.mark.parametrize(
    "text, words",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00garbage", "corrupt"),
        ("T_cell_camera = [[1, 0", "corrupt"),
        ('format = "something else"\nversion = 1\n', "not a"),
        (
            'format = "harness-cell camera calibration"\nversion = 1\nn_points = 3\n'
            "rms_residual_m = 0.0\nmax_residual_m = 0.0\nT_cell_camera = [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n",
            "not a rigid transform",
        ),
        (
            'format = "harness-cell camera calibration"\nversion = 1\nn_points = 3\n'
            "rms_residual_m = 0.0\nmax_residual_m = 0.0\nT_cell_camera = [[1,0,0],[0,1,0],[0,0,1]]\n",
            "4x4",
        ),
        (
            'format = "harness-cell camera calibration"\nversion = 1\nn_points = 3\nrms_residual_m = 0.0\n'
            "max_residual_m = 0.0\n",
            "missing key T_cell_camera",
        ),
        ('format = "harness-cell camera calibration"\nversion = 1\nscale = 2\n', "unknown key"),
    ],
)
def test_corrupt_calibration_file_is_a_clear_error(tmp_path, text, words):
    path = tmp_path / "calibration.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(CalibrationFileError, match=words) as raised:
        load_calibration(path)
    assert str(path) in str(raised.value)


# ---- the replay camera ------------------------------------------------------------------------


def write_sidecar(folder: Path, text: str) -> None:
    (folder / "camera.toml").write_text(text)


PINHOLE = """
[depth]
kind = "depth"
[camera]
focal_px = 60.0
position_m = [0.5, 0.0, 1.0]
"""


def test_replays_npy_in_natural_order_with_stamps_from_the_clock(tmp_path):
    for name, value in (("frame10.npy", 0.9), ("frame2.npy", 0.8), ("frame1.npy", 0.7)):
        depth = np.full((48, 64), value, dtype=np.float32)
        depth[0, 0] = np.nan
        np.save(tmp_path / name, depth)
    write_sidecar(tmp_path, "loop = false\ncapture_time_s = 0.25\n" + PINHOLE)
    clock = SimClock()
    camera = ReplayCamera(tmp_path, clock)
    camera.connect()
    frames = [camera.capture(1.0) for _ in range(3)]
    assert [f.depth_m[5, 5] for f in frames] == pytest.approx([0.7, 0.8, 0.9])
    assert [f.stamp_s for f in frames] == pytest.approx([0.25, 0.5, 0.75])
    assert [f.sequence for f in frames] == [1, 2, 3]
    assert np.isnan(frames[0].depth_m[0, 0])
    for frame in frames:
        frame.validate()
        assert frame.camera.T_cell_camera[2, 3] == 1.0 and frame.camera.fx_px == 60.0
    np.testing.assert_allclose(frames[0].heights_cell()[5, 5], 0.3, atol=1e-6)
    with pytest.raises(ReplayExhausted, match="ended after 3 frames"):
        camera.capture(1.0)


def test_loops_when_asked(tmp_path):
    for i in range(2):
        np.save(tmp_path / f"d{i}.npy", np.full((48, 64), 0.5 + i / 10, dtype=np.float32))
    write_sidecar(tmp_path, "loop = true\n" + PINHOLE)
    camera = ReplayCamera(tmp_path, SimClock())
    camera.connect()
    assert [camera.capture(1.0).depth_m[0, 0] for _ in range(5)] == pytest.approx([0.5, 0.6, 0.5, 0.6, 0.5])


def test_16_bit_depth_png_in_millimetres(tmp_path):
    depth_mm = np.full((48, 64), 950, dtype=np.uint16)
    depth_mm[10:20, 10:20] = 900
    depth_mm[0, :] = 0  # no data
    assert cv2.imwrite(str(tmp_path / "scan.png"), depth_mm)
    write_sidecar(
        tmp_path,
        """
[depth]
kind = "depth"
scale_m = 0.001
no_data_level = 0
[camera]
fx_px = 60.0
fy_px = 61.0
cx_px = 30.0
cy_px = 20.0
position_m = [0.5, 0.0, 1.0]
width_px = 64
height_px = 48
""",
    )
    camera = ReplayCamera(tmp_path, SimClock())
    camera.connect()
    frame = camera.capture(1.0)
    assert np.isnan(frame.depth_m[0]).all()
    assert frame.depth_m[15, 15] == pytest.approx(0.9) and frame.depth_m[30, 30] == pytest.approx(0.95)
    assert (frame.camera.fy_px, frame.camera.cx_px) == (61.0, 30.0)
    np.testing.assert_allclose(frame.heights_cell()[15, 15], 0.1, atol=1e-6)


def test_height_png_seen_by_a_tilted_calibrated_camera(tmp_path):
    """Kind "height" under a camera that does not look straight down: every pixel lands at its height."""
    tilt = np.radians(10)
    R_down = np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
    R_tilt = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_down @ R_tilt, [0.5, 0.0, 1.2]
    save_calibration(CameraCalibration(T, 0.0004, 0.0009, 8, INTRINSICS), tmp_path / "calibration.toml")
    levels = np.full((48, 64), 52, dtype=np.uint8)  # 50 levels above the floor level 2
    levels[:5] = 1  # below the floor level: height 0
    assert cv2.imwrite(str(tmp_path / "h.png"), levels)
    write_sidecar(
        tmp_path,
        """
[depth]
kind = "height"
scale_m = 0.0002
floor_level = 2
no_data_level = 255
[camera]
calibration = "calibration.toml"
""",
    )
    camera = ReplayCamera(tmp_path, SimClock())
    camera.connect()
    frame = camera.capture(1.0)
    np.testing.assert_array_equal(frame.camera.T_cell_camera, T)
    heights = frame.heights_cell()
    np.testing.assert_allclose(heights[10:], 0.01, atol=1e-6)
    np.testing.assert_allclose(heights[:5], 0.0, atol=1e-6)


def test_missing_calibration_in_the_sidecar_names_the_file(tmp_path):
    np.save(tmp_path / "a.npy", np.ones((48, 64), dtype=np.float32))
    write_sidecar(tmp_path, '[depth]\nkind = "depth"\n[camera]\ncalibration = "cal.toml"\n')
    with pytest.raises(CalibrationFileError, match="cal.toml"):
        ReplayCamera(tmp_path).connect()


@pytest.mark.skipif(not REAL_DEPTH.is_dir(), reason="shared/data/real-depth not available")
def test_replays_the_real_depth_images_like_the_policy_loader(tmp_path):
    folder = tmp_path / "real"
    folder.mkdir()
    images = sorted(REAL_DEPTH.glob("*.png"))
    assert images
    for image in images:
        (folder / image.name).symlink_to(image)  # links in tmp: the images stay out of the repository
    write_sidecar(
        folder,
        """
loop = false
[depth]
kind = "height"
scale_m = 0.0002    # 0.2 mm per grey level (core/depth_images.py)
floor_level = 2
no_data_level = 0
[camera]
mm_per_px = 0.6
height_m = 1.0
""",
    )
    clock = SimClock(start_s=10.0)
    camera = ReplayCamera(folder, clock)
    camera.connect()
    for image in images:
        frame = camera.capture(1.0)
        expected = load_height_png(image)
        np.testing.assert_array_equal(frame.depth_m, expected.depth_m)
        np.testing.assert_array_equal(frame.camera.T_cell_camera, expected.camera.T_cell_camera)
        assert (frame.camera.fx_px, frame.camera.width_px) == (expected.camera.fx_px, expected.camera.width_px)
        assert frame.stamp_s == 10.0
        frame.validate()
    with pytest.raises(ReplayExhausted):
        camera.capture(1.0)


def test_corrupt_frames_are_device_faults_naming_the_file(tmp_path):
    np.save(tmp_path / "a.npy", np.ones((48, 64), dtype=np.float32))
    (tmp_path / "b.png").write_bytes(b"\x89PNG\r\n\x1a\nthis is not an image")
    (tmp_path / "c.npy").write_bytes(b"not numpy at all")
    np.save(tmp_path / "d.npy", np.ones((48, 64, 3), dtype=np.float32))
    colour = np.zeros((48, 64, 3), dtype=np.uint8)
    colour[..., 2] = 255
    assert cv2.imwrite(str(tmp_path / "e.png"), colour)
    np.save(tmp_path / "f.npy", np.ones((40, 64), dtype=np.float32))
    write_sidecar(tmp_path, PINHOLE.replace("[camera]", "[camera]\nwidth_px = 64\nheight_px = 48"))
    camera = ReplayCamera(tmp_path, SimClock())
    camera.connect()
    camera.capture(1.0)
    for name, words in (
        ("b.png", "cannot be decoded"),
        ("c.npy", "cannot be read"),
        ("d.npy", "2-D"),
        ("e.png", "colour"),
        ("f.npy", "64x40 px"),
    ):
        with pytest.raises(DeviceFault, match=words) as raised:
            camera.capture(1.0)
        assert name in str(raised.value)


@pytest.mark.parametrize(
    "sidecar, words",
    [
        (None, "no camera.toml"),
        (
            "[depth]\nkind = 'depth'\nscale = 2\n[camera]\nfocal_px = 1.0\nposition_m = [0, 0, 1]\n",
            "unknown key.*scale",
        ),
        ("[depth]\nkind = 'colour'\n[camera]\nfocal_px = 1.0\nposition_m = [0, 0, 1]\n", "kind"),
        ("[depth]\nkind = 'height'\n[camera]\nmm_per_px = 0.6\nheight_m = 1.0\nfocal_px = 100.0\n", "exactly one"),
        ("[depth]\nkind = 'height'\n[camera]\nfocal_px = 100.0\n", "position_m"),
        ("[depth]\nkind = 'height'\n[camera]\nmm_per_px = 0.6\nheight_m = 1.0\nyaw_rad = 0.1\n", "yaw_rad not used"),
        ("[depth]\nkind = 'height'\n[camera]\nmm_per_px = 0.6\n", "height_m"),
        ("[camera\nmm_per_px = 0.6\n", "cannot read"),
        ("[camera]\nmm_per_px = 0.6\nheight_m = 1.0\n", "kind is required"),
    ],
)
def test_bad_sidecar_is_a_clear_error(tmp_path, sidecar, words):
    np.save(tmp_path / "a.npy", np.ones((48, 64), dtype=np.float32))
    if sidecar is not None:
        write_sidecar(tmp_path, sidecar)
    with pytest.raises(DeviceFault, match=words) as raised:
        ReplayCamera(tmp_path).connect()
    assert "camera.toml" in str(raised.value)


def test_empty_folder_and_slow_capture(tmp_path):
    write_sidecar(tmp_path, PINHOLE)
    with pytest.raises(DeviceFault, match="no frames"):
        ReplayCamera(tmp_path).connect()
    np.save(tmp_path / "a.npy", np.ones((48, 64), dtype=np.float32))
    write_sidecar(tmp_path, "capture_time_s = 2.0\n" + PINHOLE)
    clock = SimClock()
    camera = ReplayCamera(tmp_path, clock)
    camera.connect()
    with pytest.raises(DeviceTimeout):
        camera.capture(0.5)
    assert clock.now() == pytest.approx(0.5)
    with pytest.raises(DeviceFault, match="not connected"):
        ReplayCamera(tmp_path).capture(1.0)
