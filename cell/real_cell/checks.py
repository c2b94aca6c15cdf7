"""The start-up checks of the real cell, run by `RealBackend.connect()` before the tree can move anything.

In order: the bridge answers and speaks our protocol version; the servos are confirmed on; the controller's
own wrist pose agrees with our kinematics of the joints it reports; the arm stands at home; the camera
calibration is there and fits; the wrist sensor streams and is still (the run then takes its bias); the
gripper answers with no fault; the camera delivers a frame in which the bin is seen. The first failure
stops the checks (later ones need the earlier devices) and raises `StartupCheckFailed`, whose message says
what to fix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hal.calibration import CalibrationFileError, load_calibration
from hal.errors import HalError

BIAS_SAMPLES = 50
HOME_TOLERANCE_RAD = 0.05
BIAS_READ_TIMEOUT_S = 0.2
BIN_SEEN_SHARE = 0.5  # at least this share of the bin floor's pixels must hold depth
BIN_FLOOR_TOLERANCE_M = 0.03  # the lowest points seen in the bin lie this close to its floor


class StartupCheckFailed(HalError):
    """A start-up check failed: nothing has moved. `report` holds every check's verdict up to the failure."""

    def __init__(self, check: str, message: str, report: list[CheckResult]):
        super().__init__("startup check", f"{check}: {message}")
        self.check = check
        self.report = report


@dataclass(frozen=True)
class CheckResult:
    name: str
    passed: bool
    detail: str

    def line(self) -> str:
        return f"{'ok  ' if self.passed else 'FAIL'} {self.name}: {self.detail}"


def run_startup_checks(backend, config) -> list[CheckResult]:
    """Connect the real cell's devices and check each; returns the verdicts, raises on the first failure."""
    report: list[CheckResult] = []
    for name, run, fix in CHECKS:
        try:
            detail = run(backend, config)
        except HalError as error:
            report.append(CheckResult(name, False, f"{error} ({fix})"))
            raise StartupCheckFailed(name, f"{error}; {fix}", report) from error
        report.append(CheckResult(name, True, detail))
    return report


def _bridge(backend, config) -> str:
    info = backend.bridge.connect()
    return f"{backend.bridge.where}, protocol version {info.get('version')}"


def _servos(backend, config) -> str:
    backend.arm.connect()  # servo_on: the robot PC asks its operator to confirm
    status = backend.bridge.status(check=True)
    if not status.servo_on:
        raise HalError("arm", "the controller reports the servos off after servo_on")
    return "on"


def _kinematics(backend, config) -> str:
    tolerance_m = config.backend.real.fk_tolerance_m
    """The controller's pose of the wrist link against our forward kinematics of its actual joints."""
    q = backend.arm.joint_angles()
    T_waist_wrist = backend.bridge.tcp_pose("larm")
    ik = backend.planner.ik
    model, data = ik.model, ik.model.createData()
    pin.framesForwardKinematics(model, data, ik.full_configuration(q))
    ours = data.oMf[model.getFrameId("LARM_JOINT5_Link")].translation
    gap_m = float(np.linalg.norm(ours - T_waist_wrist[:3, 3]))
    if not gap_m <= tolerance_m:
        raise HalError(
            "arm",
            f"the controller's wrist pose is {gap_m * 1000:.1f} mm from our kinematics of its joints "
            f"(limit {tolerance_m * 1000:.1f} mm)",
        )
    return f"wrist pose agrees within {gap_m * 1000:.2f} mm"


def _at_home(backend, config) -> str:
    gap = float(np.abs(backend.arm.joint_angles() - backend.planner.home_q).max())
    if gap > HOME_TOLERANCE_RAD:
        raise HalError("arm", f"a joint stands {gap:.2f} rad from the home pose (at most {HOME_TOLERANCE_RAD} rad)")
    return f"within {gap:.3f} rad of home"


def _calibration(backend, config) -> str:
    path, max_rms_m = config.backend.real.calibration_file, config.backend.real.calibration_max_rms_m
    calibration = load_calibration(path)  # CalibrationFileError names the file and what is wrong
    if calibration.rms_residual_m > max_rms_m:
        raise CalibrationFileError(
            path,
            f"its RMS residual {calibration.rms_residual_m * 1000:.2f} mm is over the limit {max_rms_m * 1000:.2f} mm",
        )
    return f"{path}: {calibration.n_points} points, RMS {calibration.rms_residual_m * 1000:.2f} mm"


def _wrist(backend, config) -> str:
    max_spread_n = config.backend.real.bias_max_spread_n
    backend.wrist.connect()
    loads = np.array([backend.wrist.read(BIAS_READ_TIMEOUT_S).force_n for _ in range(BIAS_SAMPLES)])
    spread = float(np.ptp(np.linalg.norm(loads - loads.mean(axis=0), axis=1)))
    if spread > max_spread_n:
        raise HalError("wrist_ft", f"the load varies by {spread:.2f} N at rest: the hand is not still")
    # the bias itself is taken once, by the run, after the gripper check has found the hand empty
    return f"streaming and still (spread {spread:.3f} N)"


def _gripper(backend, config) -> str:
    backend.gripper.connect()
    if backend.gripper.is_holding():
        raise HalError("gripper", "the gripper holds something at start-up: empty the hand")
    return f"answers, open width {backend.gripper.width_m() * 1000:.0f} mm"


def _camera(backend, config) -> str:
    backend.camera.connect()
    frame = backend.camera.capture(config.camera.capture_timeout_s)
    points = frame.camera.points_cell(frame.depth_m)
    x0, x1, y0, y1 = config.bin.interior_xy(config.pick.wall_margin_m)
    floor = config.bin.floor_z_m
    # pixels whose ray meets the bin floor inside its walls: where the bin should be seen
    rays = frame.camera.points_cell(np.ones_like(frame.depth_m))
    origin = frame.camera.T_cell_camera[:3, 3]
    scale = (floor - origin[2]) / (rays[..., 2] - origin[2])
    hits = origin + (rays - origin) * scale[..., None]
    inside = (hits[..., 0] > x0) & (hits[..., 0] < x1) & (hits[..., 1] > y0) & (hits[..., 1] < y1)
    if not inside.any():
        raise HalError("camera", "the calibrated camera does not look at the bin: its floor is outside the image")
    seen = np.isfinite(frame.depth_m) & inside
    share = float(seen.sum() / inside.sum())
    if share < BIN_SEEN_SHARE:
        raise HalError("camera", f"only {share:.0%} of the bin floor's pixels hold depth (need {BIN_SEEN_SHARE:.0%})")
    lowest = float(np.nanpercentile(points[..., 2][seen], 2))
    if abs(lowest - floor) > BIN_FLOOR_TOLERANCE_M:
        raise HalError(
            "camera",
            f"the lowest points in the bin lie {(lowest - floor) * 1000:+.0f} mm from its floor: "
            "the bin is not where the config says, or the calibration is off",
        )
    return f"bin seen ({share:.0%} of its floor's pixels, floor within {abs(lowest - floor) * 1000:.0f} mm)"


# (name, check, what to fix when it fails), in the order they run
CHECKS = (
    (
        "bridge",
        _bridge,
        "start bridge_server.py on the robot PC with the cell's key file; "
        "if it exits at once, its message says why (the naming service host, the key file's mode)",
    ),
    ("servos", _servos, "switch the servos on at the robot PC and release the emergency stop"),
    (
        "kinematics",
        _kinematics,
        "check backend.nextage (the URDF, the tool offset) against the robot, and the joint calibration",
    ),
    (
        "home",
        _at_home,
        "bring the arm to the cell's home pose (backend.nextage.home_larm_rad and chest_rad) with the robot's own "
        "tools: the cell plans its first motion from there",
    ),
    ("calibration", _calibration, "run `cell calibrate` and point backend.real.calibration_file at its file"),
    (
        "wrist",
        _wrist,
        "check the CAN wiring, the sensor's power, the interface and bitrate, and that nothing touches the hand",
    ),
    ("gripper", _gripper, "clear the gripper's fault (power-cycle or reset it), empty the hand"),
    ("camera", _camera, "check the scanner's power and network, the bin's place under it, and the calibration"),
)
