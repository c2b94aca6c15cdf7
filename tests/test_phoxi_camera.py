"""PhoxiCamera on the harvesters double (hal/phoxi_double.py): both routes, device selection, XYZ output, late
scans, texture, and the errors that say what to fix. The real producer and scanner are not here."""

import sys
import types

import numpy as np
import pytest

from core.observation import BadObservation
from hal.calibration import CameraCalibration, Intrinsics, save_calibration
from hal.errors import DeviceFault, DeviceTimeout
from hal.fake.clock import SimClock
from hal.phoxi_camera import PhoxiCamera
from hal.phoxi_double import Harvester, Scan, SimulatedScanner, harvester_factory

W, H = 64, 48
INTRINSICS = Intrinsics(width_px=W, height_px=H, fx_px=70.0, fy_px=72.0, cx_px=31.5, cy_px=23.5)
T_CELL_CAMERA = np.array([[1.0, 0, 0, 0.4], [0, -1.0, 0, 0.1], [0, 0, -1.0, 1.2], [0, 0, 0, 1]])


def scene(seed, shape=(H, W)):
    """Depth in metres, ~1 m away, a few NaN holes (no data)."""
    rng = np.random.default_rng(seed)
    depth = (1.0 + 0.1 * rng.random(shape)).astype(np.float32)
    depth[rng.random(shape) < 0.05] = np.nan
    return depth


class Scenes:
    """The frame source: the scene now, switchable between captures."""

    def __init__(self, depth):
        self.depth = depth

    def __call__(self):
        return self.depth


@pytest.fixture
def calibration_file(tmp_path):
    return save_calibration(CameraCalibration(T_CELL_CAMERA, 0.0004, 0.0009, 12, INTRINSICS), tmp_path / "cal.toml")


def over(scanner, calibration_file, route="gigev", **camera_kwargs) -> PhoxiCamera:
    """The driver over the double `scanner`, on its clock."""
    return PhoxiCamera(
        "photoneo.cti",
        calibration_file,
        route=route,
        clock=scanner.clock,
        harvester_factory=harvester_factory(scanner),
        **camera_kwargs,
    )


def make(calibration_file, route="gigev", intrinsics=INTRINSICS, source=None, clock=None, **scanner_kwargs):
    clock = clock or SimClock()
    scenes = source or Scenes(scene(0))
    scanner = SimulatedScanner(
        route, intrinsics, scenes, clock=clock, device_id="2019-05-018-LC3", serial_number="PHX-0042", **scanner_kwargs
    )
    key = {"device_id": "2019-05-018-LC3"} if route == "gentl" else {"serial_number": "PHX-0042"}
    return over(scanner, calibration_file, route, **key), scanner, scenes


def assert_depth_equal(frame, expected_m):
    assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == expected_m.shape
    np.testing.assert_array_equal(np.isnan(frame.depth_m), np.isnan(expected_m))
    np.testing.assert_allclose(frame.depth_m, expected_m, rtol=1e-6, equal_nan=True)


@pytest.mark.parametrize("route", ["gigev", "gentl"])
def test_capture_returns_the_served_depth_in_metres_with_the_calibrations_camera(calibration_file, route):
    camera, scanner, scenes = make(calibration_file, route)
    camera.connect()
    frame = camera.capture(2.0)
    frame.validate()
    assert_depth_equal(frame, scenes.depth)
    model = frame.camera
    assert (model.width_px, model.height_px, model.fx_px, model.fy_px, model.cx_px, model.cy_px) == (
        W,
        H,
        70.0,
        72.0,
        31.5,
        23.5,
    )
    np.testing.assert_array_equal(model.T_cell_camera, T_CELL_CAMERA)
    assert frame.sequence == 1 and frame.stamp_s == pytest.approx(scanner.scan_time_s, abs=0.05)
    scenes.depth = scene(1)
    assert_depth_equal(camera.capture(2.0), scenes.depth)
    assert scanner.triggers == 2
    camera.disconnect()
    camera.disconnect()  # twice is safe


def test_gigev_sets_the_real_features(calibration_file):
    camera, scanner, _ = make(calibration_file, "gigev")
    camera.connect()
    nodes = scanner.node_map
    assert (nodes.TriggerSelector.value, nodes.TriggerMode.value, nodes.TriggerSource.value) == (
        "FrameStart",
        "On",
        "Software",
    )
    assert camera.output_mode == nodes.Scan3dOutputMode.value == "ProjectedC"
    assert nodes.CoordinateSpace.value == "CameraSpace"
    assert {c for c, on in scanner._enabled.items() if on} == {"Range", "Intensity"}  # Confidence was on


def test_gentl_sets_the_real_features_and_takes_the_id_with_or_without_its_prefix(calibration_file):
    camera, scanner, scenes = make(calibration_file, "gentl")
    camera.connect()
    nodes = scanner.node_map
    assert nodes.PhotoneoTriggerMode.value == "Software"
    assert (nodes.SendDepthMap.value, nodes.SendTexture.value, nodes.SendPointCloud.value) == (True, True, False)
    assert not nodes.SendNormalMap.value and not nodes.SendConfidenceMap.value
    assert camera.device_id == "PhotoneoTL_DEV_2019-05-018-LC3"
    full = over(scanner, calibration_file, "gentl", device_id="PhotoneoTL_DEV_2019-05-018-LC3")
    camera.disconnect()
    full.connect()
    assert_depth_equal(full.capture(2.0), scenes.depth)


@pytest.mark.parametrize(
    "route, key, says",
    [
        ("gigev", {"serial_number": "PHX-9999"}, "no PhoXi with serial_number PHX-9999 among the 1 device"),
        ("gentl", {"device_id": "other"}, "no PhoXi with id_ PhotoneoTL_DEV_other among the 1 device"),
    ],
)
def test_a_device_not_found_is_named_with_what_was_found(calibration_file, route, key, says):
    _, scanner, _ = make(calibration_file, route)
    camera = PhoxiCamera(
        "photoneo.cti", calibration_file, route=route, harvester_factory=harvester_factory(scanner), **key
    )
    with pytest.raises(DeviceFault, match=says) as error:
        camera.connect()
    assert "PHX-0042" in str(error.value) and "PhoXi3DScanner-M" in str(error.value)
    if route == "gentl":
        assert "PhotoneoTL_DEV_2019-05-018-LC3" in str(error.value) and "PhoXi Control" in str(error.value)


def test_a_device_not_present_says_none_was_found(calibration_file):
    camera, scanner, _ = make(calibration_file, "gigev")
    scanner.present = False
    with pytest.raises(DeviceFault, match="among the 0 device"):
        camera.connect()
    scanner.present = True
    camera.connect()  # a failed connect leaves nothing half open
    camera.capture(2.0)


@pytest.mark.parametrize(
    "route, key, says",
    [
        ("gentl", {"serial_number": "PHX-0042"}, "picks the scanner by device_id"),
        ("gigev", {"device_id": "x"}, "picks the scanner by serial_number"),
        ("gigev", {}, "picks the scanner by serial_number"),
        ("usb", {"serial_number": "PHX-0042"}, "route must be one of gentl, gigev"),
    ],
)
def test_a_route_without_its_key_is_refused(calibration_file, route, key, says):
    with pytest.raises(DeviceFault, match=says):
        PhoxiCamera("photoneo.cti", calibration_file, route=route, **key)


def test_xyz_output_gives_z_as_depth(calibration_file):
    camera, scanner, scenes = make(calibration_file, "gigev", projected_c=False)  # firmware without ProjectedC
    camera.connect()
    assert camera.output_mode == "CalibratedABC_Grid"
    assert_depth_equal(camera.capture(2.0), scenes.depth)
    gentl, _, scenes = make(calibration_file, "gentl", has_depth_map=False)  # no SendDepthMap: the point cloud
    gentl.connect()
    assert_depth_equal(gentl.capture(2.0), scenes.depth)


def test_xyz_output_not_in_the_camera_frame_is_refused(calibration_file):
    tilted = np.eye(4)
    tilted[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # e.g. a marker space left on
    tilted[:3, 3] = [200.0, -50.0, 30.0]
    camera, _, _ = make(calibration_file, "gigev", projected_c=False, abc_transform=tilted)
    camera.connect()
    with pytest.raises(DeviceFault, match="not in the camera's frame.*CoordinateSpace to CameraSpace"):
        camera.capture(2.0)


def test_a_timeout_is_device_timeout_and_the_late_scan_is_not_the_next_capture(calibration_file):
    camera, scanner, scenes = make(calibration_file, "gigev")
    camera.connect()
    first = scenes.depth
    scanner.delay_next_scan(0.8)  # arrives 1.3 s after its trigger
    with pytest.raises(DeviceTimeout, match="no PhoXi scan within 1 s"):
        camera.capture(1.0)
    scenes.depth = scene(7)  # the bin changed since
    frame = camera.capture(3.0)
    assert_depth_equal(frame, scenes.depth)
    assert not np.allclose(np.nan_to_num(frame.depth_m), np.nan_to_num(first))
    assert camera.stale_scans_dropped == 1
    assert_depth_equal(camera.capture(3.0), scenes.depth)


def test_a_lost_scan_times_out_the_next_capture_too_and_then_capture_recovers(calibration_file):
    camera, scanner, scenes = make(calibration_file, "gentl")
    camera.connect()
    scanner.drop_next_scan()
    with pytest.raises(DeviceTimeout):
        camera.capture(1.0)
    with pytest.raises(DeviceTimeout, match="has not come either"):
        camera.capture(1.0)
    scenes.depth = scene(3)
    assert_depth_equal(camera.capture(1.0), scenes.depth)


def test_stale_buffers_in_the_queue_are_drained_before_a_trigger(calibration_file):
    camera, scanner, scenes = make(calibration_file, "gigev")
    camera.connect()
    for _ in range(2):  # scans nobody asked for (another client's trigger), already in the queue
        scanner.node_map.TriggerSoftware.execute()
    scanner.clock.sleep(2.0)
    scenes.depth = scene(5)
    assert_depth_equal(camera.capture(2.0), scenes.depth)
    assert camera.stale_scans_dropped == 2


def test_texture_comes_with_the_depth(calibration_file):
    intensity = (np.arange(W * H).reshape(H, W) * 7 % 4096).astype(np.uint16)
    depth = scene(2)
    camera, scanner, _ = make(calibration_file, "gigev", source=lambda: Scan(depth, intensity))
    camera.connect()
    shot = camera.capture_with_texture(2.0)
    assert_depth_equal(shot.frame, depth)
    assert shot.texture.dtype == np.uint16 and shot.texture.shape == (H, W)
    np.testing.assert_array_equal(shot.texture, intensity)
    gentl, _, _ = make(calibration_file, "gentl", source=lambda: Scan(depth, intensity))
    gentl.connect()
    np.testing.assert_array_equal(gentl.capture_with_texture(2.0).texture, intensity.astype(np.float32))


def test_no_texture_asked_for_none_sent(calibration_file):
    _, scanner, _ = make(calibration_file, "gigev")
    camera = over(scanner, calibration_file, serial_number="PHX-0042", texture=False)
    camera.connect()
    assert {c for c, on in scanner._enabled.items() if on} == {"Range"}
    assert camera.capture_with_texture(2.0).texture is None


def test_depth_in_millimetres_from_the_source(calibration_file):
    depth_m = scene(4)
    camera, _, _ = make(calibration_file, "gentl", source=lambda: depth_m * 1e3, depth_unit="mm")
    camera.connect()
    assert_depth_equal(camera.capture(2.0), depth_m)


def test_zeros_and_nan_are_no_data_and_an_empty_scan_is_a_bad_observation(calibration_file):
    depth = scene(6)
    depth[:5] = 0.0
    depth[5:8] = np.nan
    camera, _, scenes = make(calibration_file, "gigev", source=Scenes(depth))
    camera.connect()
    frame = camera.capture(2.0)
    assert np.isnan(frame.depth_m[:8]).all() and np.isfinite(frame.depth_m[8:]).any()
    scenes.depth = np.zeros((H, W), np.float32)
    with pytest.raises(BadObservation, match="no valid pixel"):
        camera.capture(2.0)


@pytest.mark.parametrize("route", ["gigev", "gentl"])
def test_a_scan_of_another_size_than_the_calibrations_intrinsics_is_refused(calibration_file, route):
    other = Intrinsics(width_px=80, height_px=60, fx_px=70.0, fy_px=72.0, cx_px=39.5, cy_px=29.5)
    camera, _, _ = make(calibration_file, route, intrinsics=other, source=lambda: np.ones((60, 80)))
    camera.connect()
    with pytest.raises(DeviceFault, match=r"80x60 px .* intrinsics for 64x48: set the scanner's resolution"):
        camera.capture(2.0)


def test_a_calibration_without_intrinsics_is_refused(tmp_path):
    path = save_calibration(CameraCalibration(T_CELL_CAMERA, 0.0, 0.0, 3), tmp_path / "bare.toml")
    camera, _, _ = make(path, "gigev")
    with pytest.raises(DeviceFault, match=r"no \[intrinsics\]"):
        camera.connect()


def test_missing_harvesters_is_a_clear_device_fault(calibration_file, monkeypatch):
    monkeypatch.setitem(sys.modules, "harvesters", None)  # import harvesters.core now raises ImportError
    monkeypatch.setitem(sys.modules, "harvesters.core", None)
    camera = PhoxiCamera("photoneo.cti", calibration_file, route="gigev", serial_number="PHX-0042")
    with pytest.raises(DeviceFault, match="optional 'harvesters' package"):
        camera.connect()


def test_the_default_factory_imports_harvesters_lazily_and_checks_the_producer_file(calibration_file, monkeypatch):
    core = types.ModuleType("harvesters.core")
    core.Harvester = Harvester  # the double's, with no scanner behind it
    monkeypatch.setitem(sys.modules, "harvesters", types.ModuleType("harvesters"))
    monkeypatch.setitem(sys.modules, "harvesters.core", core)
    camera = PhoxiCamera("/nonexistent/photoneo.cti", calibration_file, route="gigev", serial_number="PHX-0042")
    with pytest.raises(DeviceFault, match="photoneo.cti does not exist"):
        camera.connect()


def test_capture_before_connect_is_a_device_fault(calibration_file):
    camera, _, _ = make(calibration_file)
    with pytest.raises(DeviceFault, match="not connected"):
        camera.capture(1.0)


def test_the_fake_bin_served_through_the_double_as_a_rehearsal_does(tmp_path):
    from hal.fake import FakeConfig, build_fake_backend
    from hal.fake.calibrate import default_camera
    from hal.geometry import BinGeometry, GripperGeometry

    model = default_camera()
    backend = build_fake_backend(FakeConfig(), model, BinGeometry(), GripperGeometry(), 6, 0)
    intrinsics = Intrinsics(model.width_px, model.height_px, model.fx_px, model.fy_px, model.cx_px, model.cy_px)
    path = save_calibration(CameraCalibration(model.T_cell_camera, 0.0, 0.0, 12, intrinsics), tmp_path / "cal.toml")
    scanner = SimulatedScanner(
        "gigev", model, lambda: backend.camera.render_clean()[0], serial_number="PHX-1", clock=backend.clock
    )
    camera = over(scanner, path, serial_number="PHX-1")
    camera.connect()
    frame = camera.capture(3.0)
    frame.validate()
    clean = backend.camera.render_clean()[0]
    np.testing.assert_allclose(frame.depth_m, clean, rtol=1e-6, equal_nan=True)
    noisy = backend.camera.capture(3.0).heights_cell()  # the fake camera's own frame: noise and dropouts
    both = np.isfinite(noisy) & np.isfinite(frame.heights_cell())
    assert both.mean() > 0.9
    np.testing.assert_allclose(frame.heights_cell()[both], noisy[both], atol=0.01)
