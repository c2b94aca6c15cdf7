"""The real cell's devices, built from `[backend.real]`: the bridge arm, the gripper, the wrist and the camera.

`RealBackend.connect()` connects every device, then runs the start-up checks (`cell.real_cell.checks`):
a cell that fails one raises before the tree can send a motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from cell.config import CellConfig, ConfigError, RealCellConfig
from cell.real_cell.checks import run_startup_checks
from hal.interfaces import Backend, Clock, WallClock
from hal.nextage.arm import NextageArm
from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.planner import NextagePlanner
from hal.nextage.rft import RftConfig, RftDivisors, RftForceTorqueSensor


@dataclass
class RealBackend(Backend):
    """A Backend whose connect() ends with the start-up checks; `check_report` holds their verdicts."""

    bridge: BridgeClient | None = None
    planner: NextagePlanner | None = None
    cell_config: CellConfig | None = None
    check_report: list = field(default_factory=list)

    def connect(self) -> None:
        self.check_report = run_startup_checks(self, self.cell_config)


def wrist_config(real: RealCellConfig) -> RftConfig:
    interface = real.wrist_interface or None  # None: python-can's own config file names the bus
    return RftConfig(
        interface=interface,
        channel=real.wrist_channel if interface else None,
        bitrate=real.wrist_bitrate if interface else None,
        divisors=RftDivisors(real.wrist_force_divisor, real.wrist_torque_divisor),
        output_rate_hz=real.wrist_rate_hz,
    )


def build_real_backend(config: CellConfig, clock: Clock | None = None, **devices) -> RealBackend:
    """The real cell from config; `devices` may replace any of camera, gripper, wrist, bridge (a rehearsal)."""
    real = config.backend.real
    clock = clock or WallClock()
    try:
        planner = NextagePlanner(config.backend.nextage)
        bridge = devices.get("bridge") or BridgeClient(
            BridgeConfig(host=real.bridge_host, port=real.bridge_port, key_file=real.bridge_key_file)
        )
    except ValueError as bad:
        raise ConfigError(f"[backend.real] / [backend.nextage]: {bad}") from None
    arm = devices.get("arm") or NextageArm(planner, bridge, WallClock(), time_scale=devices.get("time_scale", 1.0))
    wrist = devices.get("wrist") or RftForceTorqueSensor(wrist_config(real))
    gripper = devices.get("gripper") or _gripper(real, bridge, clock, wrist)
    camera = devices.get("camera") or _camera(real, clock)
    return RealBackend(
        "nextage", camera, arm, gripper, wrist, clock, bridge=bridge, planner=planner, cell_config=config
    )


def _gripper(real: RealCellConfig, bridge: BridgeClient, clock: Clock, wrist):
    if real.gripper == "robotiq":
        from hal.robotiq.driver import RobotiqConfig, RobotiqGripper

        return RobotiqGripper(RobotiqConfig(port=real.robotiq_port, model=real.robotiq_model), clock)
    from hal.nextage.hand import NextageHand, NextageHandConfig

    return NextageHand(
        bridge, clock, wrist, real.hand_holding_load_n, NextageHandConfig(stroke_time_s=real.hand_stroke_time_s)
    )


def _camera(real: RealCellConfig, clock: Clock):
    if real.camera == "replay":
        from hal.replay_camera import ReplayCamera

        return ReplayCamera(real.replay_folder, clock)
    from hal.phoxi_camera import PhoxiCamera

    if real.phoxi_route == "gigev" and not real.phoxi_serial_number:
        raise ConfigError(
            "backend.real.phoxi_serial_number is empty: set the scanner's serial number (on its label), "
            "or phoxi_route = 'gentl' with phoxi_device_id (the id PhoXi Control shows)"
        )
    if real.phoxi_route == "gentl" and not real.phoxi_device_id:
        raise ConfigError("backend.real.phoxi_device_id is empty: set the id PhoXi Control shows for the scanner")
    key = (
        {"device_id": real.phoxi_device_id}
        if real.phoxi_route == "gentl"
        else {"serial_number": real.phoxi_serial_number}
    )
    return PhoxiCamera(real.phoxi_cti_file, real.calibration_file, route=real.phoxi_route, clock=clock, **key)
