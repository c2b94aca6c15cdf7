"""Camera-to-cell calibration from an ArUco marker on the gripper, on rendered views with a known camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.observation import CameraModel
from core.poses import TcpPose
from hal.calibration import DegenerateCalibration, Intrinsics, camera_model, load_calibration
from hal.marker_calibration import (
    MarkerNotFound,
    MarkerSpec,
    MarkerView,
    MarkerViewError,
    PointPairsFileError,
    ResidualLimits,
    ResidualOverLimit,
    calibrate_from_point_pairs,
    calibrate_from_views,
    marker_centre_cell,
    read_point_pairs,
    tool_pose_matrix,
    write_checked,
)
from hal.marker_rendering import (
    plate_in_tool,
    render_marker_depth,
    render_marker_view,
    rendered_views,
    spread_tool_poses,
)

# a PhoXi-M-like camera 1 m above the cell, looking down, turned a little and tilted 1.5 degrees
TRUTH = CameraModel.looking_down(1032, 772, 1100.0, (0.45, 0.01, 1.0), yaw_rad=0.05)
INTRINSICS = Intrinsics(1032, 772, TRUTH.fx_px, TRUTH.fy_px, TRUTH.cx_px, TRUTH.cy_px)
OFFSET_TOOL_M = (0.03, -0.02, -0.10)  # a plate 10 cm up the wrist from the TCP, off-centre
MARKER = MarkerSpec(side_m=0.05, offset_tool_m=OFFSET_TOOL_M)


def rotation(axis, angle_rad) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1 - math.cos(angle_rad)) * K @ K


def tilted(T, angle_rad, axis):
    out = np.array(T)
    out[:3, :3] = rotation(axis, angle_rad) @ out[:3, :3]
    return out


TRUE_T_CELL_CAMERA = tilted(TRUTH.T_cell_camera, math.radians(1.5), (1.0, 0.3, 0.0))


def rotation_error_deg(R_a, R_b) -> float:
    return math.degrees(math.acos(np.clip((np.trace(R_a.T @ R_b) - 1) / 2, -1, 1)))


@pytest.fixture(scope="module")
def views() -> list[MarkerView]:
    """10 rendered views with sensor noise (2 grey levels), depth maps with 0.3 mm noise."""
    return rendered_views(TRUE_T_CELL_CAMERA, INTRINSICS, MARKER, spread_tool_poses(10, seed=7))


def assert_recovered(result, translation_m, rotation_deg):
    T = result.T_cell_camera
    assert np.linalg.norm(T[:3, 3] - TRUE_T_CELL_CAMERA[:3, 3]) < translation_m
    assert rotation_error_deg(T[:3, :3], TRUE_T_CELL_CAMERA[:3, :3]) < rotation_deg


# ---- views -> fit ---------------------------------------------------------------------------------


def test_recovers_the_camera_from_marker_images_by_pnp(views):
    result = calibrate_from_views(views, INTRINSICS, MARKER, centre_from="pnp")
    # measured: 1.9 mm, 0.15 deg (PnP's distance is its weak axis); 0.9 mm where it counts, on the bin floor
    assert_recovered(result, translation_m=0.003, rotation_deg=0.25)
    floor_cell = np.array([0.45, 0.0, 0.0])
    floor_camera = np.linalg.solve(TRUE_T_CELL_CAMERA, [*floor_cell, 1.0])
    assert np.linalg.norm((result.T_cell_camera @ floor_camera)[:3] - floor_cell) < 0.0015
    assert result.within_limits and result.calibration.n_points == 10
    assert [p.source for p in result.points] == ["pnp"] * 10
    assert len(result.residuals_m) == 10 and max(result.residuals_m) < 0.003
    assert result.calibration.max_residual_m == pytest.approx(max(result.residuals_m))
    report = result.report()
    for p in result.points:
        assert f"{p.name} " in report and f"{p.residual_m * 1e3:.2f} mm" in report
    assert camera_model(result.calibration).fx_px == INTRINSICS.fx_px  # intrinsics travel with the fit


def test_depth_at_the_marker_centre_is_tighter(views):
    result = calibrate_from_views(views, TRUTH, MARKER)  # "auto": the views carry depth; a CameraModel works too
    assert_recovered(result, translation_m=0.0005, rotation_deg=0.05)  # measured: 0.05 mm, 0.005 deg
    assert [p.source for p in result.points] == ["depth"] * 10
    assert result.calibration.rms_residual_m < 0.0003
    assert all(p.pnp_depth_gap_m is not None and p.pnp_depth_gap_m < 0.003 for p in result.points)
    assert "PnP vs depth" in result.report()


def test_marker_centres_on_both_sides_match_the_truth(views):
    """Each pair is the marker centre: cell side from TCP + offset, camera side from the image."""
    result = calibrate_from_views(views[:3], INTRINSICS, MARKER, centre_from="pnp")
    for view, point in zip(views, result.points):
        true_cell = (view.tool_pose @ plate_in_tool(MARKER))[:3, 3]
        np.testing.assert_allclose(point.cell_m, true_cell, atol=1e-12)
        true_camera = (np.linalg.inv(TRUE_T_CELL_CAMERA) @ view.tool_pose @ plate_in_tool(MARKER))[:3, 3]
        assert np.linalg.norm(point.camera_m - true_camera) < 0.002


def test_tcp_pose_straight_down_composes_with_the_offset():
    pose = TcpPose(0.5, 0.1, 0.2, math.pi / 2)  # x_tool along cell +y, y_tool along cell +x, z_tool down
    np.testing.assert_allclose(marker_centre_cell(pose, MARKER), [0.5 - 0.02, 0.1 + 0.03, 0.2 + 0.10], atol=1e-12)


def test_a_view_without_the_marker_is_named(views):
    empty = MarkerView("view 11", np.full((772, 1032), 70, np.uint8), views[0].tool_pose)
    with pytest.raises(MarkerNotFound, match=r"view 'view 11'.*no DICT_4X4_50 marker id 0.*re-take") as raised:
        calibrate_from_views([*views[:4], empty], INTRINSICS, MARKER)
    assert raised.value.view == "view 11"
    other = MarkerSpec(side_m=0.05, offset_tool_m=OFFSET_TOOL_M, marker_id=3)
    with pytest.raises(MarkerNotFound, match=r"view 1'.*marker id 3.*saw id\(s\) 0"):
        calibrate_from_views(views[:3], INTRINSICS, other)


def test_depth_without_data_on_the_marker_is_named(views):
    blind = MarkerView("view x", views[0].image, views[0].tool_pose, np.full((772, 1032), np.nan, np.float32))
    with pytest.raises(MarkerViewError, match="view 'view x'.*depth map has valid data"):
        calibrate_from_views([blind, *views[1:3]], INTRINSICS, MARKER)


# ---- the checked write ----------------------------------------------------------------------------


def test_good_fit_is_written_and_reads_back(views, tmp_path):
    result = calibrate_from_views(views, INTRINSICS, MARKER)
    path = write_checked(result, tmp_path / "calibration.toml")
    loaded = load_calibration(path)
    np.testing.assert_array_equal(loaded.T_cell_camera, result.T_cell_camera)
    assert loaded.n_points == 10 and loaded.intrinsics == INTRINSICS
    assert "# per-point residuals" in path.read_text() and "view 10:" in path.read_text()
    assert [p.name for p in tmp_path.iterdir()] == ["calibration.toml"]  # no temporary left


def test_wrong_marker_offset_is_refused_and_nothing_written(views, tmp_path):
    wrong = MarkerSpec(side_m=0.05, offset_tool_m=(0.03 + 0.008, -0.02, -0.10))  # 8 mm off along tool x
    result = calibrate_from_views(views, INTRINSICS, wrong)
    assert not result.within_limits
    assert "over the limit" in result.report()
    path = tmp_path / "calibration.toml"
    with pytest.raises(ResidualOverLimit, match="Worst points: view .*marker offset") as raised:
        write_checked(result, path)
    worst = result.worst(3)
    assert worst[0].residual_m == max(result.residuals_m)
    assert all(p.name in str(raised.value) for p in worst)
    assert raised.value.result is result
    assert not path.exists() and list(tmp_path.iterdir()) == []
    path.write_text("previous\n")
    with pytest.raises(ResidualOverLimit):
        write_checked(result, path)
    assert path.read_text() == "previous\n"  # an existing calibration is left alone


def test_limits_are_configurable(views):
    result = calibrate_from_views(views, INTRINSICS, MARKER, ResidualLimits(rms_m=1e-5, max_m=1.0))
    assert result.problems() == [
        f"RMS residual {result.calibration.rms_residual_m * 1e3:.2f} mm is over the limit 0.01 mm"
    ]
    with pytest.raises(ValueError, match="ResidualLimits"):
        ResidualLimits(rms_m=0.0)


def test_too_few_or_collinear_views_are_degenerate(views):
    with pytest.raises(DegenerateCalibration, match="at least 3"):
        calibrate_from_views(views[:2], INTRINSICS, MARKER)
    # three poses along a line in the cell, the marker (no offset) on that line too
    line = [tool_pose_matrix(TcpPose(0.35 + 0.1 * i, 0.0, 0.2, 0.0)) for i in range(3)]
    on_tcp = MarkerSpec(side_m=0.05, offset_tool_m=(0.0, 0.0, 0.0))
    T_tool_marker = np.diag([1.0, -1.0, -1.0, 1.0])
    in_line = [
        MarkerView(
            f"line {i}",
            render_marker_view(INTRINSICS, np.linalg.inv(TRUE_T_CELL_CAMERA) @ T @ T_tool_marker, on_tcp),
            T,
        )
        for i, T in enumerate(line)
    ]
    with pytest.raises(DegenerateCalibration, match="collinear"):
        calibrate_from_views(in_line, INTRINSICS, on_tcp)


# ---- point-pairs files ----------------------------------------------------------------------------


def pairs(n=8, seed=3, noise_m=0.0002):
    rng = np.random.default_rng(seed)
    p_cell = rng.uniform([0.3, -0.2, 0.1], [0.6, 0.2, 0.35], (n, 3))
    R, t = TRUE_T_CELL_CAMERA[:3, :3], TRUE_T_CELL_CAMERA[:3, 3]
    return (p_cell - t) @ R + rng.normal(0, noise_m, (n, 3)), p_cell


def test_csv_point_pairs(tmp_path):
    p_camera, p_cell = pairs()
    lines = ["# measured with the probe", "camera_x,camera_y,camera_z,cell_x,cell_y,cell_z", ""]
    lines += [", ".join(repr(float(x)) for x in (*a, *b)) for a, b in zip(p_camera, p_cell)]
    path = tmp_path / "pairs.csv"
    path.write_text("\n".join(lines) + "\n")
    result = calibrate_from_point_pairs(path)
    assert_recovered(result, translation_m=0.003, rotation_deg=0.2)  # 0.2 mm noise, 1 m lever
    assert [p.name for p in result.points] == [f"line {i}" for i in range(4, 12)]  # errors point at file lines
    assert {p.source for p in result.points} == {"file"} and result.within_limits
    spaces = tmp_path / "pairs.txt"
    spaces.write_text("\n".join(" ".join(repr(float(x)) for x in (*a, *b)) for a, b in zip(p_camera, p_cell)))
    np.testing.assert_array_equal(read_point_pairs(spaces)[1], p_camera)


def test_toml_point_pairs(tmp_path):
    p_camera, p_cell = pairs()
    text = "".join(
        f'[[pair]]\nname = "p{i}"\ncamera_m = {list(map(float, a))}\ncell_m = {list(map(float, b))}\n'
        for i, (a, b) in enumerate(zip(p_camera, p_cell))
    )
    path = tmp_path / "pairs.toml"
    path.write_text(text)
    result = calibrate_from_point_pairs(path, intrinsics=INTRINSICS)
    assert_recovered(result, translation_m=0.003, rotation_deg=0.2)  # 0.2 mm noise, 1 m lever
    assert result.points[0].name == "p0" and result.calibration.intrinsics == INTRINSICS


@pytest.mark.parametrize(
    "text, line, words",
    [
        ("0.1,0.2,0.9,0.5,0.0,0.1\n0.1,0.2,0.9,0.5,0.0\n", 2, "expected 6 finite numbers"),
        ("0.1,0.2,0.9,0.5,0.0,0.1\n\n# note\n0.1,abc,0.9,0.5,0.0,0.1\n", 4, "'0.1,abc"),
        ("x,y,z,X,Y,Z\n0.1,0.2,nan,0.5,0.0,0.1\n", 2, "finite"),
        ("0.1,0.2,0.9,0.5,0.0,0.1\nx,y,z,X,Y,Z\n", 2, "expected 6"),  # a header only on the first line
        ("0.1 0.2 0.9 0.5 0.0 0.1 7\n", 1, "expected 6"),
    ],
)
def test_malformed_csv_rows_name_the_line(text, line, words, rejects_file):
    error = rejects_file(calibrate_from_point_pairs, "pairs.csv", text, PointPairsFileError, words)
    assert error.line == line and f"pairs.csv, line {line}:" in str(error)


@pytest.mark.parametrize(
    "text, words",
    [
        ("[[pair]]\ncamera_m = [0.1, 0.2]\ncell_m = [0.1, 0.2, 0.3]\n", r"pair\]\] 1.*camera_m must be 3"),
        ("[[pair]]\ncamera_m = [0.1, 0.2, 0.3]\ncell_m = [0.1, 0.2, 'a']\n", "cell_m must be 3"),
        ("[[pair]]\ncamera_m = [0, 0, 1]\ncell_m = [0, 0, 1]\nweight = 2\n", "unknown key"),
        ("pairs = 3\n", r"needs \[\[pair\]\]"),
        ("[[pair]\n", "not valid TOML"),
    ],
)
def test_malformed_toml_pairs_are_named(text, words, rejects_file):
    rejects_file(read_point_pairs, "pairs.toml", text, PointPairsFileError, words)


def test_missing_empty_and_degenerate_pairs_files(tmp_path):
    with pytest.raises(PointPairsFileError, match="nowhere.csv.*does not exist"):
        calibrate_from_point_pairs(tmp_path / "nowhere.csv")
    (tmp_path / "empty.csv").write_text("# nothing yet\n")
    with pytest.raises(PointPairsFileError, match="no point pairs"):
        calibrate_from_point_pairs(tmp_path / "empty.csv")
    (tmp_path / "two.csv").write_text("0,0,1,0.5,0,0\n0.1,0,1,0.6,0,0\n")
    with pytest.raises(DegenerateCalibration, match="at least 3"):
        calibrate_from_point_pairs(tmp_path / "two.csv")
    (tmp_path / "line.csv").write_text("".join(f"{0.1 * i},0,1,{0.5 + 0.1 * i},0,0\n" for i in range(5)))
    with pytest.raises(DegenerateCalibration, match="collinear"):
        calibrate_from_point_pairs(tmp_path / "line.csv")


# ---- the renderer ---------------------------------------------------------------------------------


def test_render_marker_view():
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.8)  # centred, facing the camera
    image = render_marker_view(INTRINSICS, T, MARKER)
    assert image.shape == (772, 1032) and image.dtype == np.uint8
    assert image[0, 0] == 70 and image.min() <= 30 and image.max() >= 220
    noisy = render_marker_view(INTRINSICS, T, MARKER, noise_sigma_grey=3.0, rng=1)
    assert 2.0 < np.std(noisy.astype(float) - image) < 4.0
    depth = render_marker_depth(INTRINSICS, T, MARKER)
    assert np.isnan(depth[0, 0]) and depth[386, 516] == pytest.approx(0.8)
    behind = np.array(T)
    behind[2, 3] = -0.5
    with pytest.raises(ValueError, match="behind the camera"):
        render_marker_view(INTRINSICS, behind, MARKER)
