"""The cell's configuration: a TOML file the user edits, loaded into typed, validated objects.

The dataclass defaults below are the only place defaults live; `cell init-config PATH`
writes them out as a commented TOML file to start from. Any key the file names that
does not exist, or a value of the wrong type or range, is a `ConfigError` naming it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from behaviors.force_check import ForceCheckParams
from cell.safety import SafetyConfig
from core.observation import CameraModel
from hal.fake.config import FakeConfig
from hal.geometry import BinGeometry, GripperGeometry
from hal.nextage.model import NextageConfig, chest_assisted_config
from hal.primitives import HelixParams, PickGeometry
from hal.sim.config import SimConfig
from policy.asp_policy import P_THLD_FROM_MODEL, TIE_BREAKS
from policy.fge import FgeParams


class ConfigError(ValueError):
    """A bad config key or value; the message names it and says what is expected."""


TASK_KINDS = ("consecutive", "randomized")
POLICIES = ("dl", "rand", "tfs", "asp")
DEVICES = ("auto", "cpu", "cuda")
ASP_BACKBONES = ("auto", "compact", "compact-local", "resnet50")  # auto: whatever the checkpoint holds
BACKENDS = ("fake", "sim", "nextage")
LABEL_MODES = ("operator", "auto")  # who labels attempts on a cell without a referee (cell/labels.py)


@dataclass(frozen=True)
class TaskConfig:
    kind: str = "consecutive"  # consecutive: empty the bin; randomized: reload and shuffle after every pick
    objects: int = 10
    max_attempts: int = 0  # 0: 3 x objects + 5 for consecutive, 20 for randomized
    recovery: bool = False  # put a still-entangled harness back (the paper's FM-R)
    max_consecutive_empty_grasps: int = 3  # then stop: the gripper or calibration needs a look
    attempt_timeout_s: float = 120.0  # an attempt that runs longer than this is a fault

    def attempt_limit(self) -> int:
        if self.max_attempts > 0:
            return self.max_attempts
        return 3 * self.objects + 5 if self.kind == "consecutive" else 20


@dataclass(frozen=True)
class PolicyConfig:
    name: str = "asp"
    # the learned policy ("asp"): its checkpoint (IM or FM, from `cell train`; empty: the model shipped
    # with the project, policy/models/sim_fm.pt, trained on the simulated cell), Module III's
    # threshold, where it runs, and the backbone the checkpoint must hold
    model_path: str = ""
    # a number in [0, 1], or "model": the threshold `cell train` chose for the checkpoint on its fully
    # labelled validation scenes (policy/threshold.py), the paper's 0.5 where it records none
    p_thld: float | str = P_THLD_FROM_MODEL
    # which grasp Module III takes among those that qualify for its action: "asp", the one where the model
    # predicts that action's success highest, or "fge", the paper's, the highest FGE score. "asp" by default:
    # it ranks the grasps by the outcome the model predicts for the action, FGE only by the grasp's geometry
    tie_break: str = "asp"
    device: str = "auto"
    backbone: str = "auto"


@dataclass(frozen=True)
class HandConfig:
    """The two-finger gripper, in mm as its datasheet gives it."""

    opening_mm: float = 40.0
    finger_width_mm: float = 12.0
    finger_thickness_mm: float = 8.0
    finger_length_mm: float = 30.0

    def geometry(self) -> GripperGeometry:
        return GripperGeometry(
            self.opening_mm / 1000,
            self.finger_width_mm / 1000,
            self.finger_thickness_mm / 1000,
            self.finger_length_mm / 1000,
        )


@dataclass(frozen=True)
class FgeConfig:
    """FGE settings other than the hand (which comes from [hand])."""

    n_rotations: int = 8
    top_k: int = 10


@dataclass(frozen=True)
class CameraConfig:
    """A top-down pinhole camera over the bin."""

    width_px: int = 400
    height_px: int = 440
    focal_px: float = 909.0  # about 1.1 mm per pixel at the bin floor from 1 m
    x_m: float = 0.525
    y_m: float = 0.065
    z_m: float = 1.0
    yaw_rad: float = 0.0
    capture_timeout_s: float = 3.0
    max_frame_age_s: float = 5.0  # plan only on a frame this fresh

    def model(self) -> CameraModel:
        return CameraModel.looking_down(
            self.width_px, self.height_px, self.focal_px, (self.x_m, self.y_m, self.z_m), self.yaw_rad
        )


# ---- [backend.real]: how the cell reaches the real robot's devices

GRIPPERS = ("robotiq", "nextage-hand")
CAMERAS = ("phoxi", "replay")
PHOXI_ROUTES = ("gigev", "gentl")


@dataclass(frozen=True)
class RealCellConfig:
    # the bridge on the robot PC (hal/nextage/bridge_server.py) and the key file both sides share
    bridge_host: str = "nextage"
    bridge_port: int = 8765
    bridge_key_file: str = "bridge.key"
    gripper: str = "robotiq"
    robotiq_port: str = "/dev/ttyUSB0"
    robotiq_model: str = "2F-85"
    hand_stroke_time_s: float = 0.5  # the NEXTAGE hand has no feedback: a close takes this long
    hand_holding_load_n: float = 0.4  # and holding is judged from at least this wrist load after the lift
    # python-can interface and channel of the wrist sensor; an empty interface reads python-can's own
    # config file (~/.canrc or can.ini). socketcan ignores the bitrate: set it on the link
    # (`ip link set can0 type can bitrate 1000000`)
    wrist_interface: str = "socketcan"
    wrist_channel: str = "can0"
    wrist_bitrate: int = 1_000_000
    # raw counts per N and per N m: they differ between RFT models (the sensor's manual gives them)
    wrist_force_divisor: float = 50.0
    wrist_torque_divisor: float = 2000.0
    wrist_rate_hz: int = 1000
    camera: str = "phoxi"
    phoxi_cti_file: str = "/opt/Photoneo/PhoXiControl/API/lib/photoneo.cti"
    phoxi_route: str = "gigev"  # gigev: GigE Vision firmware, by serial number; gentl: Photoneo's producer, by id
    phoxi_device_id: str = ""
    phoxi_serial_number: str = ""
    replay_folder: str = ""  # camera = "replay": the depth images to play back
    calibration_file: str = "calibration.toml"  # from `cell calibrate`
    calibration_max_rms_m: float = 0.002
    fk_tolerance_m: float = 0.005  # the controller's own wrist pose and our kinematics of its joints agree this well
    bias_max_spread_n: float = 0.5  # the wrist is still before its bias is taken: its load spreads less than this

    def problems(self) -> list[str]:
        """What is wrong with these settings, each naming its key (empty when they are usable)."""
        out = []
        for key, value, choices in (
            ("gripper", self.gripper, GRIPPERS),
            ("camera", self.camera, CAMERAS),
            ("phoxi_route", self.phoxi_route, PHOXI_ROUTES),
        ):
            if value not in choices:
                out.append(f"backend.real.{key} = {value!r} is not one of {', '.join(map(repr, choices))}")
        for key in (
            "hand_stroke_time_s",
            "hand_holding_load_n",
            "wrist_force_divisor",
            "wrist_torque_divisor",
            "wrist_rate_hz",
            "calibration_max_rms_m",
            "fk_tolerance_m",
            "bias_max_spread_n",
        ):
            if not getattr(self, key) > 0:
                out.append(f"backend.real.{key} must be > 0, got {getattr(self, key)!r}")
        if not 0 < self.bridge_port < 65536:
            out.append(f"backend.real.bridge_port must be 1..65535, got {self.bridge_port}")
        if self.camera == "replay" and not self.replay_folder:
            out.append("backend.real.camera = 'replay' needs backend.real.replay_folder")
        return out


@dataclass(frozen=True)
class BackendConfig:
    name: str = "sim"  # the built-in default: the physics-simulated cell
    seed: int = 0
    # nextage: plan every motion (IK, toppra) and play it on a simulated controller over the
    # real bridge, on the fake cell; the only way to run the nextage backend here (no hardware)
    dry_run: bool = False
    dry_run_time_scale: float = 20.0  # the simulated controller plays trajectories this much faster
    # nextage: the real cell's code path against doubles of the robot's software and the devices' firmware,
    # with the fake cell's bin deciding outcomes
    rehearse: bool = False
    rehearse_speed: float = 1.0  # a rehearsal plays motions this much faster than the robot would
    fake: FakeConfig = field(default_factory=FakeConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    # the chest as a seventh joint: the arm alone cannot plan many of the (grasp, action) pairs over the bin
    # (hal/nextage/model.py explains the placement search)
    nextage: NextageConfig = field(default_factory=chest_assisted_config)
    real: RealCellConfig = field(default_factory=RealCellConfig)


@dataclass(frozen=True)
class RunConfig:
    tick_period_s: float = 0.05  # the tree is ticked at 20 Hz
    runs_dir: str = "runs"
    display: bool = True  # live tree view when stdout is a terminal
    sim_speed: float = 10.0  # simulated seconds per wall second in the live view; 0 = as fast as possible
    save_plan_images: bool = True
    # on a cell without a referee (a real one): "operator" confirms or corrects each attempt's outcome with one
    # key (where stdin is not a terminal: one answer per line; none left: as "auto"), "auto" leaves the force
    # check's verdict unconfirmed. Fake and sim cells have a referee: there it does not apply
    labels: str = "operator"


@dataclass(frozen=True)
class CellConfig:
    task: TaskConfig = field(default_factory=TaskConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    fge: FgeConfig = field(default_factory=FgeConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    bin: BinGeometry = field(default_factory=lambda: BinGeometry(center_x_m=0.525, center_y_m=0.065))
    helix: HelixParams = field(default_factory=HelixParams)
    pick: PickGeometry = field(default_factory=PickGeometry)
    force_check: ForceCheckParams = field(default_factory=ForceCheckParams)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    backend: BackendConfig = field(default_factory=BackendConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def fge_params(self) -> FgeParams:
        return FgeParams(
            opening_mm=self.hand.opening_mm,
            finger_width_mm=self.hand.finger_width_mm,
            finger_thickness_mm=self.hand.finger_thickness_mm,
            finger_length_mm=self.hand.finger_length_mm,
            n_rotations=self.fge.n_rotations,
            top_k=self.fge.top_k,
        )

    def validate(self) -> CellConfig:
        _choice("task.kind", self.task.kind, TASK_KINDS)
        _choice("policy.name", self.policy.name, POLICIES)
        _choice("policy.tie_break", self.policy.tie_break, TIE_BREAKS)
        _choice("policy.device", self.policy.device, DEVICES)
        _choice("policy.backbone", self.policy.backbone, ASP_BACKBONES)
        p_thld = self.policy.p_thld
        if p_thld != P_THLD_FROM_MODEL and (isinstance(p_thld, str) or not 0.0 <= p_thld <= 1.0):
            raise ConfigError(
                f"policy.p_thld must be a number in [0, 1] or {P_THLD_FROM_MODEL!r} (the checkpoint's "
                f"own), got {p_thld!r}"
            )
        _choice("backend.name", self.backend.name, BACKENDS)
        _choice("run.labels", self.run.labels, LABEL_MODES)
        _positive("task.objects", self.task.objects)
        _positive("backend.dry_run_time_scale", self.backend.dry_run_time_scale)
        _positive("backend.rehearse_speed", self.backend.rehearse_speed)
        if self.backend.dry_run and self.backend.rehearse:
            raise ConfigError("backend.dry_run and backend.rehearse exclude each other: choose one")
        for problem in self.backend.real.problems():
            raise ConfigError(problem)
        _positive("run.tick_period_s", self.run.tick_period_s)
        _positive("camera.capture_timeout_s", self.camera.capture_timeout_s)
        _positive("camera.width_px", self.camera.width_px)
        _positive("camera.height_px", self.camera.height_px)
        _positive("camera.focal_px", self.camera.focal_px)
        if self.task.max_attempts < 0:
            raise ConfigError(f"task.max_attempts must be >= 0 (0 = automatic), got {self.task.max_attempts}")
        if self.run.sim_speed < 0:
            raise ConfigError(f"run.sim_speed must be >= 0, got {self.run.sim_speed}")
        try:
            self.fge_params()
        except ValueError as bad:
            raise ConfigError(f"[hand]/[fge]: {bad}") from None
        return self


def _choice(key: str, value, choices) -> None:
    if value not in choices:
        raise ConfigError(f"{key} = {value!r} is not one of {', '.join(map(repr, choices))}")


def _positive(key: str, value) -> None:
    if not value > 0:
        raise ConfigError(f"{key} must be > 0, got {value!r}")


# ---- TOML <-> dataclasses ---------------------------------------------------------------


def load_config(path: str | Path | None = None) -> CellConfig:
    """The defaults, overlaid with the TOML file at `path` if given; validated."""
    if path is None:
        return CellConfig().validate()
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as missing:
        raise ConfigError(f"cannot read config file {path}: {missing.strerror}") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as bad:
        raise ConfigError(f"{path} is not valid TOML: {bad}") from None
    return overlay(CellConfig(), table, source=str(path)).validate()


def overlay(base, table: dict, source: str = "config", prefix: str = ""):
    """A copy of dataclass `base` with the values of `table`; unknown keys and wrong types are errors."""
    hints = typing.get_type_hints(type(base))
    names = [f.name for f in dataclasses.fields(base)]
    changes = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if key not in hints:
            raise ConfigError(f"{source}: unknown key '{dotted}'; valid keys here: {', '.join(names)}")
        current = getattr(base, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{dotted}' must be a table ([{dotted}]), got {value!r}")
            changes[key] = overlay(current, value, source, prefix=f"{dotted}.")
        else:
            changes[key] = _coerce(value, hints[key], dotted, source)
    try:
        return dataclasses.replace(base, **changes)
    except ValueError as bad:  # a dataclass's own __post_init__ check
        raise ConfigError(f"{source}: [{prefix.rstrip('.') or 'top'}] {bad}") from None


def _coerce(value, hint, key: str, source: str):
    origin = typing.get_origin(hint)
    if origin is types.UnionType:  # the first member type the value fits
        for member in typing.get_args(hint):
            try:
                return _coerce(value, member, key, source)
            except ConfigError:
                pass
    elif hint is bool:
        if isinstance(value, bool):
            return value
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            return float(value)
    elif hint is str:
        if isinstance(value, str):
            return value
    elif origin is tuple and isinstance(value, list):
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            per_item = [args[0]] * len(value)
        elif len(args) == len(value):
            per_item = list(args)
        else:
            raise ConfigError(f"{source}: '{key}' must have {len(args)} items, got {len(value)}")
        return tuple(_coerce(v, h, f"{key}[{i}]", source) for i, (v, h) in enumerate(zip(value, per_item)))
    raise ConfigError(f"{source}: '{key}' must be {_type_name(hint)}, got {value!r}")


def _type_name(hint) -> str:
    if typing.get_origin(hint) is tuple:
        return "a list of " + ", ".join(_type_name(h) for h in typing.get_args(hint) if h is not Ellipsis)
    if typing.get_origin(hint) is types.UnionType:
        return " or ".join(_type_name(h) for h in typing.get_args(hint))
    return {bool: "true or false", int: "an integer", float: "a finite number", str: "a string"}.get(hint, str(hint))


def to_toml(config, prefix: str = "") -> str:
    """The config as TOML text (every key, so a user sees what can be set)."""
    scalars, tables = [], []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            tables.append(f"\n[{prefix}{f.name}]\n" + to_toml(value, prefix=f"{prefix}{f.name}."))
        else:
            scalars.append(f"{f.name} = {_toml_value(value)}")
    body = "\n".join(scalars)
    return body + ("\n" if scalars else "") + "".join(tables)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)
