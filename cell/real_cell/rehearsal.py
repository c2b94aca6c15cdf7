"""`cell run --backend nextage --rehearse`: the real cell's code path against doubles, the fake bin deciding.

Only the robot's own software and the devices' firmware are doubles; every line of the project that runs
on the real cell runs here:

- the robot PC: `bridge_server.py` in its own Python 2.7 process (Python 3 where none is installed), its
  `HrpsysController` unchanged over `robot_api_double` (hrpsys' Python API: sequencer, servos, hands);
- the arm: `NextageArm` (IK, toppra, the authenticated bridge client) plays every motion on it, while the
  fake arm follows the same waypoints in the fake bin, which decides what the gripper holds;
- the gripper: the Robotiq driver over Modbus RTU to a simulated 2F-85 whose fingers stop where the fake
  bin's harness is, or the NEXTAGE hand's commands through the bridge to the double;
- the wrist: the RFT driver on python-can's virtual bus, its simulated sensor streaming the fake bin's load
  at 1 kHz;
- the camera: the PhoXi driver through a harvesters double serving the fake camera's frames, with a
  calibration file written from the fake camera's pose.

The cell and the fake bin share a clock that advances with the wall clock (sped up by `speed`), so the
devices' real-time behaviour and the bin's simulated time agree. `faults` injects the failures the start-up
checks must catch (FAULTS).
"""

from __future__ import annotations

import dataclasses
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from cell.config import CellConfig, ConfigError
from cell.real_cell.devices import RealBackend, build_real_backend, wrist_config
from cell.real_cell.twins import PacedClock, RehearsalArm, RehearsalGripper, RehearsalRobotiq
from hal.calibration import CameraCalibration, Intrinsics, save_calibration
from hal.fake import build_fake_backend
from hal.interfaces import WallClock
from hal.nextage import bridge_server
from hal.nextage.arm import NextageArm
from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.fake_rft import FakeRftSensor
from hal.nextage.hand import NextageHand, NextageHandConfig
from hal.nextage.planner import NextagePlanner
from hal.nextage.rft import RftForceTorqueSensor
from hal.phoxi_camera import PhoxiCamera
from hal.phoxi_double import SimulatedScanner, from_depth_camera, harvester_factory
from hal.robotiq.driver import RobotiqConfig, RobotiqGripper
from hal.robotiq.simulated import SimulatedRobotiq

SERVER_FILE = Path(bridge_server.__file__)
FAULTS = (
    "naming-host",  # the bridge is told the wrong naming-service host: it cannot start
    "robot-pc-down",  # nothing listens where the cell looks for the bridge
    "servos-off",  # servo power fails to come on
    "wrist-silent",  # the F/T sensor sends nothing
    "no-calibration",
    "calibration-residual",  # a calibration whose RMS residual is over the limit
    "camera-timeout",  # the scanner drops its scans
    "gripper-fault",  # the gripper reports an overcurrent fault
    "bridge-version",  # the robot PC runs a bridge of another protocol version
    "bridge-key",  # the cell's key is not the robot PC's
)
# during the task, IN_TASK_AFTER_S (simulated) after the start-up checks passed
IN_TASK_FAULTS = (
    "estop-in-task",  # the emergency stop is pressed at the robot
    "gripper-fault-in-task",  # the gripper reports an overcurrent fault
    "bridge-lost-in-task",  # the robot PC's bridge process dies
)
IN_TASK_AFTER_S = 12.0
SCANNER_SERIAL = "PHX-REHEARSAL"


def robot_pc_python() -> str | None:
    """A Python 2 interpreter that really runs (pyenv shims exist without one), or None."""
    candidates = [shutil.which("python2"), shutil.which("python2.7")]
    candidates += sorted(glob.glob(os.path.expanduser("~/.pyenv/versions/2.7*/bin/python2.7")))
    for exe in filter(None, candidates):
        try:
            probe = [exe, "-c", "import sys; sys.exit(sys.version_info[0] != 2)"]
            if subprocess.run(probe, capture_output=True, timeout=10).returncode == 0:
                return exe
        except (OSError, subprocess.TimeoutExpired):
            pass
    return None


@dataclasses.dataclass
class Rehearsal:
    """The doubles of one rehearsal and the real backend built over them; `close()` ends them all."""

    backend: RealBackend
    folder: Path
    closers: list
    wrist_sensor: FakeRftSensor | None = None
    world: object = None  # the fake bin

    def report(self) -> str:
        """What the rehearsal's doubles saw: the wrist stream's losses, the fake bin's count."""
        if self.wrist_sensor is None:
            return "rehearsal: not started"
        stats = self.backend.wrist.stats()
        return (
            f"rehearsal: wrist sensor sent {self.wrist_sensor.samples_sent} samples at "
            f"{self.wrist_sensor.rate_hz:.0f} Hz, the driver paired {stats.samples}, dropped "
            f"{stats.dropped_halves} half frames, {stats.malformed_frames} malformed; the fake bin holds "
            f"{self.world.objects_in_bin()} harnesses"
        )

    def close(self) -> None:
        for close in reversed(self.closers):
            try:
                close()
            except Exception:  # every double must get its chance to end
                pass


def start_rehearsal(config: CellConfig, seed: int, faults: tuple[str, ...] = ()) -> Rehearsal:
    """Start the doubles, write the rehearsal's key and calibration, and build the real backend over them."""
    unknown = sorted(set(faults) - set(FAULTS) - set(IN_TASK_FAULTS))
    if unknown:
        raise ConfigError(
            f"unknown rehearsal fault {', '.join(unknown)}; choose from {', '.join(FAULTS + IN_TASK_FAULTS)}"
        )
    folder = Path(tempfile.mkdtemp(prefix="cell-rehearsal-"))
    closers: list = [lambda: shutil.rmtree(folder, ignore_errors=True)]
    try:
        return _start(config, seed, set(faults), folder, closers)
    except BaseException:
        Rehearsal(None, folder, closers).close()  # what did start ends
        raise


def _start(config: CellConfig, seed: int, faults: set, folder: Path, closers: list) -> Rehearsal:
    speed = config.backend.rehearse_speed
    camera = config.camera.model()
    fake = build_fake_backend(
        config.backend.fake, camera, config.bin, config.hand.geometry(), config.task.objects, seed
    )
    key_file = folder / "bridge.key"
    key_file.write_bytes(os.urandom(32))
    key_file.chmod(0o600)
    calibration_file = folder / "calibration.toml"
    if "no-calibration" not in faults:
        rms_m = 0.005 if "calibration-residual" in faults else 0.0
        calibration = CameraCalibration(camera.T_cell_camera, rms_m, rms_m, 12, Intrinsics.of(camera))
        save_calibration(calibration, calibration_file)

    port, robot_pc = _start_robot_pc(config, key_file, faults, folder, closers)
    cell_key = folder / "cell.key"
    if "bridge-key" in faults:
        cell_key.write_bytes(os.urandom(32))
        cell_key.chmod(0o600)
    else:
        cell_key = key_file
    real = dataclasses.replace(
        config.backend.real,
        bridge_host="127.0.0.1",
        bridge_port=port,
        bridge_key_file=str(cell_key),
        calibration_file=str(calibration_file),
    )
    config = dataclasses.replace(config, backend=dataclasses.replace(config.backend, real=real))

    device = SimulatedRobotiq().start()
    closers.append(device.stop)
    if "gripper-fault" in faults:
        device.fault = 0x0E
    channel = f"rehearsal-{os.getpid()}-{id(folder)}"
    sensor = FakeRftSensor(channel, rate_hz=real.wrist_rate_hz)
    closers.append(sensor.close)
    if "wrist-silent" in faults:
        sensor.go_silent()
    load = {"force": (0.0, 0.0, 0.0), "torque": (0.0, 0.0, 0.0)}
    sensor.wrench_fn = lambda t_s: (load["force"], load["torque"])

    def follow_wrist():
        raw = fake.wrist.raw_wrench()
        load["force"], load["torque"] = tuple(raw[:3]), tuple(raw[3:])

    clock = PacedClock(fake.clock, speed, on_step=follow_wrist)
    follow_wrist()
    scanner = SimulatedScanner(
        "gigev", camera, from_depth_camera(fake.camera), serial_number=SCANNER_SERIAL, scan_time_s=0.0, clock=clock
    )
    if "camera-timeout" in faults:
        for _ in range(8):
            scanner.drop_next_scan()

    wrist = RftForceTorqueSensor(
        dataclasses.replace(wrist_config(real), interface="virtual", channel=channel, bitrate=None)
    )
    planner = NextagePlanner(config.backend.nextage)
    bridge = BridgeClient(BridgeConfig(host="127.0.0.1", port=port, key_file=str(cell_key), reconnect_attempts=1))
    if real.gripper == "robotiq":
        driver = RobotiqGripper(RobotiqConfig(port=device.url, model=real.robotiq_model), clock)
        gripper = RehearsalRobotiq(driver, fake.gripper, device, fake.world)
    else:  # the robot's own hand, through the bridge: holding judged from the wrist after the lift
        hand = NextageHand(
            bridge, clock, wrist, real.hand_holding_load_n, NextageHandConfig(stroke_time_s=real.hand_stroke_time_s)
        )
        gripper = RehearsalGripper(hand, fake.gripper)
    backend = build_real_backend(
        config,
        clock=clock,
        bridge=bridge,
        arm=RehearsalArm(NextageArm(planner, bridge, WallClock(), time_scale=speed), fake.arm),
        gripper=gripper,
        wrist=wrist,
        camera=PhoxiCamera(
            real.phoxi_cti_file,
            calibration_file,
            route="gigev",
            serial_number=SCANNER_SERIAL,
            clock=clock,
            harvester_factory=harvester_factory(scanner),
        ),
    )
    backend.name = "nextage-rehearsal"
    rehearsal = Rehearsal(backend, folder, closers, sensor, fake.world)
    in_task = [f for f in IN_TASK_FAULTS if f in faults]
    if in_task:
        strike = {
            "estop-in-task": lambda: (folder / "estop").touch(),
            "gripper-fault-in-task": lambda: setattr(device, "fault", 0x0E),
            "bridge-lost-in-task": lambda: robot_pc.kill(),
        }
        _strike_after_checks(backend, clock, [strike[f] for f in in_task])
    return rehearsal


def _strike_after_checks(backend: RealBackend, clock: PacedClock, strikes: list) -> None:
    """Once the start-up checks pass, run `strikes` IN_TASK_AFTER_S of cell time later (from the clock's steps)."""
    connect, on_step = backend.connect, clock.on_step

    def connect_then_arm():
        connect()
        due_s = clock.now() + IN_TASK_AFTER_S

        def step():
            on_step()
            if strikes and clock.now() >= due_s:
                for strike in strikes:
                    strike()
                strikes.clear()

        clock.on_step = step

    backend.connect = connect_then_arm


def _start_robot_pc(config: CellConfig, key_file: Path, faults: set, folder: Path, closers: list) -> int:
    """The robot PC's bridge over the hrpsys double, in its own process; returns its port."""
    if "robot-pc-down" in faults:
        return _free_port(), None  # nothing will listen there
    python = robot_pc_python() or sys.executable
    home = NextagePlanner(config.backend.nextage).home_q  # the arm stands at the cell's home, as an operator leaves it
    start_pose = (
        {"torso": [float(home[0])], "larm": [float(a) for a in home[1:]]}
        if len(home) == 7
        else {"larm": [float(a) for a in home]}
    )
    knobs = {"servo_power_fails": "servos-off" in faults, "start_pose_rad": start_pose}
    if "estop-in-task" in faults:
        knobs["estop_file"] = str(folder / "estop")
    env = dict(os.environ, ROBOT_API_DOUBLE_KNOBS=json.dumps(knobs))
    env.pop("PYTHONPATH", None)  # the robot PC's Python: bridge_server.py and the double beside it
    command = [
        python,
        str(SERVER_FILE),
        "--port",
        "0",
        "--key-file",
        str(key_file),
        "--robot-module",
        "robot_api_double",
    ]
    command += ["--lease", "30", "--watchdog", "2"]
    if "naming-host" in faults:
        command += ["--nameserver-host", "nextage-wrong"]
    if "bridge-version" in faults:
        patched = folder / "old_bridge"
        patched.mkdir()
        text = SERVER_FILE.read_text().replace(
            f"PROTOCOL_VERSION = {bridge_server.PROTOCOL_VERSION}",
            f"PROTOCOL_VERSION = {bridge_server.PROTOCOL_VERSION - 1}",
        )
        (patched / "bridge_server.py").write_text(text)
        shutil.copy(SERVER_FILE.parent / "robot_api_double.py", patched / "robot_api_double.py")
        command[1] = str(patched / "bridge_server.py")
    log = open(folder / "bridge.log", "w")
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=log, text=True, env=env)
    closers.append(lambda: (process.terminate(), process.wait(5), log.close()))
    line = _first_line(process, timeout_s=20.0)
    if line.startswith("bridge listening on"):
        return int(line.rsplit(":", 1)[1]), process
    return _free_port(), process  # it did not start (bridge.log says why): the cell finds no bridge, as on a real cell


def _first_line(process, timeout_s: float) -> str:
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.append(process.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    return lines[0].strip() if lines else ""


def _free_port() -> int:
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]
