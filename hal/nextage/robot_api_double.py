"""A test double of the NEXTAGE Open's robot-side Python API (hrpsys' HrpsysConfigurator, HIRONX,
nextage_ros_bridge's NextageClient) and of hrpsys' `rtm` module, for bridge_server.HrpsysController.

Python 2.7 and 3, standard library only: it runs beside bridge_server.py under either. The class,
method names and signatures are the public API's; what each does is what the robot does, as far
as a bridge can tell:

- `rtm.nshost` / `rtm.nsport` are read when the client's constructor runs `rtm.initCORBA()`; the
  fake naming service answers only at `reachable` host:port pairs (default nextage:15005) and
  raises `CorbaError` ("naming service unreachable") elsewhere. `rtm.seen` records each
  (nshost, nsport) the constructor saw, so a test can check they were set first.
- `init(robotname, url)` knows only `robot_names` (default "RobotHardware0").
- `playPatternOfGroup(gname, jointangles, tm)`: radians, `tm` one duration per point (from the
  previous point); patterns queue behind a running one per group and play in real time,
  linearly interpolated. An unknown group is silently ignored (as the real sequencer does);
  a point with the wrong number of angles, or a non-number, raises `BadParam` (CORBA's
  BAD_PARAM); points and durations of different lengths return False. While the servos are
  off a pattern is dropped (nothing moves).
- `seq_svc.isEmpty()` is True only when every group's queue is empty;
  `seq_svc.clearOfGroup(gname, tm)` drops the group's queue and holds where it is.
  `clearOfGroup(limb)` takes one argument, as HIRONX's.
- `servoOn(jname='all', destroy=1, tm=3)` returns 1 even when the power did not come on;
  `isServoOn(jname='any')` says whether it did; `servoOff(jname='all', wait=True)`.
- `getActualState()` -> `.angle` (rad, actual), `.command` (rad), `.servoState` (per joint
  [bits]: 0 calibrated, 1 servo on, 2 power, 3-18 alarm); `getJointAngles()` -> degrees of
  the commanded angles, flat, in Groups order (here the actual angles track the commanded ones
  exactly while the servos are on).
- `getCurrentPose(lname=None, frame_name=None)` -> 16 floats, row-major 4x4 of the link's pose
  in the WAIST frame, by forward kinematics of the project URDF's joint origins (or by
  `pose_function(lname, angles_by_joint_name)` when a test sets one).
- `goInitial(tm=7, wait=True, init_pose_type=0)`: HIRONX's initial pose (1: its off pose).
- The hands: `_hands.gripper_l_open()` / `gripper_l_close()` / `gripper_r_open()` /
  `gripper_r_close()`; NextageClient's own `gripper_l_open()` etc. are deprecated no-ops
  (recorded in `deprecated_calls`).

Fault knobs, on an instance or (for a double in another process) as JSON in the environment
variable ROBOT_API_DOUBLE_KNOBS, read by the constructor: `start_pose_rad` ({group: [rad, ...]}, the
pose the arm stands in at init(); else the off pose), `estop_file` (the emergency stop is pressed
once that file exists), `reachable` (["host:port", ...]),
`robot_names`, `servo_power_fails` (servoOn leaves the power off), `estop_after_s` (the
emergency stop is pressed that long after init()), and the methods `press_estop()`,
`release_estop()`, `set_servo_alarm(joint, code)`, `fail_servo_power(fails)`.
"""

from __future__ import division, print_function

import json
import math
import os
import sys
import threading
import time
import types

_now = getattr(time, "monotonic", time.time)

GROUPS = [
    ["torso", ["CHEST_JOINT0"]],
    ["head", ["HEAD_JOINT0", "HEAD_JOINT1"]],
    ["rarm", ["RARM_JOINT%d" % i for i in range(6)]],
    ["larm", ["LARM_JOINT%d" % i for i in range(6)]],
]
JOINT_NAMES = [name for _, names in GROUPS for name in names]

# HIRONX's poses (hironx_client.py), degrees, in Groups order
INITIAL_POSE_DEG = [[0], [0, 0], [-0.6, 0, -100, 15.2, 9.4, 3.2], [0.6, 0, -100, -15.2, 9.4, -3.2]]
OFF_POSE_DEG = [[0], [0, 0], [25, -139, -157, 45, 0, 0], [-25, -139, -157, -45, 0, 0]]

# The joint table of hal/nextage/nextage_open.urdf: joint -> (parent joint, xyz m, rpy rad, axis)
_JOINTS = {
    "CHEST_JOINT0": (None, (0, 0, 0), (0, 0, 0), (0, 0, 1)),
    "HEAD_JOINT0": ("CHEST_JOINT0", (0, 0, 0.5695), (0, 0, 0), (0, 0, 1)),
    "HEAD_JOINT1": ("HEAD_JOINT0", (0, 0, 0), (0, 0, 0), (0, 1, 0)),
}
for _side, _sign in (("LARM", 1.0), ("RARM", -1.0)):  # the right arm mirrors the left: y and roll negated
    _JOINTS[_side + "_JOINT0"] = ("CHEST_JOINT0", (0, _sign * 0.145, 0.370296), (_sign * -0.261799, 0, 0), (0, 0, 1))
    _JOINTS[_side + "_JOINT1"] = (_side + "_JOINT0", (0, 0, 0), (0, 0, 0), (0, 1, 0))
    _JOINTS[_side + "_JOINT2"] = (_side + "_JOINT1", (0, _sign * 0.095, -0.25), (0, 0, 0), (0, 1, 0))
    _JOINTS[_side + "_JOINT3"] = (_side + "_JOINT2", (-0.03, 0, 0), (0, 0, 0), (0, 0, 1))
    _JOINTS[_side + "_JOINT4"] = (_side + "_JOINT3", (0, 0, -0.235), (0, 0, 0), (0, 1, 0))
    _JOINTS[_side + "_JOINT5"] = (_side + "_JOINT4", (-0.047, 0, -0.09), (0, 0, 0), (1, 0, 0))

BIT_CALIBRATED, BIT_SERVO, BIT_POWER = 1, 2, 4
ALARM_SHIFT = 3


class CorbaError(Exception):
    """What omniORB raises when the naming service or an RTC cannot be reached."""


class BadParam(CorbaError):
    """CORBA.BAD_PARAM: an argument the IDL types cannot carry (a wrong-length or non-number sequence)."""


# ---- the fake rtm module -----------------------------------------------------------------------

rtm = types.ModuleType("rtm", "hrpsys' rtm module, faked: nshost/nsport are read by initCORBA()")
rtm.nshost = None
rtm.nsport = None
rtm.seen = []  # (nshost, nsport) as each initCORBA() found them
rtm.reachable = ["nextage:15005"]


def _init_corba():
    rtm.seen.append((rtm.nshost, rtm.nsport))
    if "%s:%s" % (rtm.nshost, rtm.nsport) not in rtm.reachable:
        raise CorbaError("naming service unreachable at %s:%s (TRANSIENT_ConnectFailed)" % (rtm.nshost, rtm.nsport))


rtm.initCORBA = _init_corba
if "rtm" not in sys.modules:  # `import rtm` finds this one where hrpsys is not installed
    sys.modules["rtm"] = rtm
sys.modules[__name__ + ".rtm"] = rtm


# ---- kinematics ---------------------------------------------------------------------------------


def _matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def _rotation(axis, angle):
    x, y, z = axis
    c, s, v = math.cos(angle), math.sin(angle), 1 - math.cos(angle)
    return [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s, 0.0],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s, 0.0],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]


def _origin(xyz, rpy):
    # URDF: R = Rz(yaw) Ry(pitch) Rx(roll), then the translation
    t = _matmul(_rotation((0, 0, 1), rpy[2]), _matmul(_rotation((0, 1, 0), rpy[1]), _rotation((1, 0, 0), rpy[0])))
    for i in range(3):
        t[i][3] = float(xyz[i])
    return t


def link_pose(joint, angles):
    """4x4 pose (nested lists) of `joint`'s child link in the WAIST frame; `angles`: joint name -> rad."""
    if joint not in _JOINTS:
        raise KeyError(joint)
    parent, xyz, rpy, axis = _JOINTS[joint]
    base = link_pose(parent, angles) if parent else _rotation((0, 0, 1), 0.0)
    return _matmul(_matmul(base, _origin(xyz, rpy)), _rotation(axis, angles.get(joint, 0.0)))


# ---- motion -------------------------------------------------------------------------------------


class _Group(object):
    """One group's sequencer queue: segments (target, duration) played from `base` at `base_t`."""

    def __init__(self, angles):
        self.base = list(angles)
        self.base_t = _now()
        self.segments = []

    def advance(self, now):
        while self.segments and now >= self.base_t + self.segments[0][1]:
            target, duration = self.segments.pop(0)
            self.base, self.base_t = list(target), self.base_t + duration
        if not self.segments:
            self.base_t = now

    def at(self, now):
        self.advance(now)
        if not self.segments:
            return list(self.base)
        target, duration = self.segments[0]
        share = (now - self.base_t) / duration
        return [b + share * (t - b) for b, t in zip(self.base, target)]

    def queue(self, points, durations, now):
        self.advance(now)
        self.segments.extend(zip([list(p) for p in points], durations))

    def clear(self, now):
        self.base, self.base_t, self.segments = self.at(now), now, []

    def empty(self, now):
        self.advance(now)
        return not self.segments


class _RobotState(object):
    """What getActualState() returns (hrpsys' RobotState, the fields a bridge reads)."""

    def __init__(self, angle, command, servo_state):
        self.angle = angle
        self.command = command
        self.servoState = servo_state


class _SequencePlayerService(object):
    def __init__(self, robot):
        self._robot = robot

    def isEmpty(self):
        with self._robot._lock:
            now = _now()
            return all(g.empty(now) for g in self._robot._groups.values())

    def clearOfGroup(self, gname, tm):
        # tm bounds hrpsys' clearing loop; 0 drops the queue at once. The double always does that.
        with self._robot._lock:
            group = self._robot._groups.get(gname)
            if group is None:
                return False
            group.clear(_now())
            return True

    def playPatternOfGroup(self, gname, pos, tm):
        return self._robot._play(gname, pos, tm)


class _Hands(object):
    """nextage_ros_bridge's hands object: DIO valves, no width feedback."""

    def __init__(self):
        self.state = {"left": "unknown", "right": "unknown"}
        self.calls = []

    def _set(self, name, side, state):
        self.calls.append(name)
        self.state[side] = state

    def gripper_l_open(self):
        self._set("gripper_l_open", "left", "open")

    def gripper_l_close(self):
        self._set("gripper_l_close", "left", "closed")

    def gripper_r_open(self):
        self._set("gripper_r_open", "right", "open")

    def gripper_r_close(self):
        self._set("gripper_r_close", "right", "closed")


def _knobs_from_environment():
    text = os.environ.get("ROBOT_API_DOUBLE_KNOBS", "")
    return json.loads(text) if text else {}


class HrpsysConfigurator(object):
    """hrpsys' python/hrpsys_config.py, as far as a bridge calls it."""

    Groups = GROUPS
    pose_function = None  # a test may set f(lname, {joint: rad}) -> 16 floats

    def __init__(self, cname="[hrpsys.py] "):
        knobs = _knobs_from_environment()
        if "reachable" in knobs:
            rtm.reachable = list(knobs["reachable"])
        self.robot_names = list(knobs.get("robot_names", ["RobotHardware0"]))
        self.servo_power_fails = bool(knobs.get("servo_power_fails", False))
        self._estop_after_s = knobs.get("estop_after_s")
        self._start_pose_rad = knobs.get("start_pose_rad", {})  # {group: [rad, ...]}: where the arm stands
        self._estop_file = knobs.get("estop_file")  # the emergency stop is pressed once this file exists
        self._estop_at = None
        self.configurator_name = cname
        self._lock = threading.RLock()
        self._groups = {}
        self._servo = [BIT_CALIBRATED] * len(JOINT_NAMES)
        self._estop = False
        self.init_args = None
        self.seq_svc = _SequencePlayerService(self)
        rtm.initCORBA()  # reads rtm.nshost / rtm.nsport now: they must be set before the constructor

    def init(self, robotname="Robot", url=""):
        if robotname not in self.robot_names:
            raise CorbaError("could not find the RTC %r on the naming service" % robotname)
        with self._lock:
            self.init_args = (robotname, url)
            flat = [math.radians(a) for pose in OFF_POSE_DEG for a in pose]
            start = 0
            for name, joints in GROUPS:
                self._groups[name] = _Group(self._start_pose_rad.get(name, flat[start : start + len(joints)]))
                start += len(joints)
            if self._estop_after_s is not None:
                self._estop_at = _now() + float(self._estop_after_s)

    # ---- servo -------------------------------------------------------------------------------

    def servoOn(self, jname="all", destroy=1, tm=3):
        with self._lock:
            self._tick()
            if not (self._estop or self.servo_power_fails or any(s >> ALARM_SHIFT for s in self._servo)):
                self._servo = [s | BIT_SERVO | BIT_POWER for s in self._servo]
        return 1  # as the real one: 1 whether or not the power came on

    def servoOff(self, jname="all", wait=True):
        with self._lock:
            self._drop_servos()
        return 1

    def isServoOn(self, jname="any"):
        with self._lock:
            self._tick()
            if jname.lower() in ("any", "all"):
                return all(s & BIT_SERVO for s in self._servo)
            return bool(self._servo[JOINT_NAMES.index(jname)] & BIT_SERVO)

    # ---- motion ------------------------------------------------------------------------------

    def playPatternOfGroup(self, gname, jointangles, tm):
        return self.seq_svc.playPatternOfGroup(gname, jointangles, tm)

    def clearOfGroup(self, gname, tm=0.0):
        return self.seq_svc.clearOfGroup(gname, tm)

    def _play(self, gname, pos, tm):
        sizes = dict((name, len(joints)) for name, joints in GROUPS)
        try:
            points = [[float(a) for a in point] for point in pos]
            durations = [float(t) for t in tm]
        except (TypeError, ValueError):
            raise BadParam("playPatternOfGroup: angles and durations must be sequences of numbers")
        if gname in sizes and any(len(p) != sizes[gname] for p in points):
            raise BadParam("playPatternOfGroup: %s takes %d angles per point" % (gname, sizes[gname]))
        if len(points) != len(durations):
            print("playPatternOfGroup: length of pos and tm must be same")
            return False
        with self._lock:
            self._tick()
            group = self._groups.get(gname)
            if group is None or not self._servos_on():
                return True  # an unknown group, or servos off: silently nothing
            group.queue(points, durations, _now())
        return True

    # ---- state -------------------------------------------------------------------------------

    def getActualState(self):
        with self._lock:
            self._tick()
            angles = self._flat()
            return _RobotState(list(angles), list(angles), [[s] for s in self._servo])

    def getJointAngles(self):
        with self._lock:
            self._tick()
            return [math.degrees(a) for a in self._flat()]

    def getCurrentPose(self, lname=None, frame_name=None):
        if not lname:
            raise RuntimeError("need to specify joint name")
        if frame_name:
            raise RuntimeError("the double knows no frame %r" % frame_name)
        with self._lock:
            self._tick()
            angles = dict(zip(JOINT_NAMES, self._flat()))
        if self.pose_function is not None:
            return list(self.pose_function(lname, angles))
        try:
            pose = link_pose(lname, angles)
        except KeyError:
            raise RuntimeError("Could not find reference : " + lname)
        return [v for row in pose for v in row]

    # ---- fault knobs -------------------------------------------------------------------------

    def press_estop(self):
        """The emergency stop: the servos and their power drop, every queue is dropped; it latches."""
        with self._lock:
            self._estop = True
            self._drop_servos()

    def release_estop(self):
        with self._lock:
            self._estop = False

    def set_servo_alarm(self, joint, code):
        """A servo alarm on joint index `joint` (code: bits 3-18 of servoState, 0 clears); the servos drop."""
        with self._lock:
            self._servo[joint] = (self._servo[joint] & 0x7) | ((int(code) & 0xFFFF) << ALARM_SHIFT)
            if code:
                self._drop_servos()

    def fail_servo_power(self, fails=True):
        self.servo_power_fails = bool(fails)

    # ---- internals (with the lock held) ------------------------------------------------------

    def _tick(self):
        if self._estop_file and not self._estop and os.path.exists(self._estop_file):
            self._estop_at = _now()
        if self._estop_at is not None and _now() >= self._estop_at:
            self._estop_at = None
            self._estop = True
            self._drop_servos()

    def _servos_on(self):
        return all(s & BIT_SERVO for s in self._servo)

    def _drop_servos(self):
        now = _now()
        for group in self._groups.values():
            group.clear(now)  # the brakes hold the arm where it is
        self._servo = [s & ~(BIT_SERVO | BIT_POWER) for s in self._servo]

    def _flat(self):
        now = _now()
        return [a for name, _ in GROUPS for a in self._groups[name].at(now)]


class HIRONX(HrpsysConfigurator):
    """rtmros_hironx's hironx_client.HIRONX: its init() defaults, one-argument clearOfGroup, goInitial."""

    InitialPose = INITIAL_POSE_DEG
    OffPose = OFF_POSE_DEG

    def init(self, robotname="HiroNX(Robot)0", url=""):
        HrpsysConfigurator.init(self, robotname=robotname, url=url)

    def clearOfGroup(self, limb):
        self.seq_svc.clearOfGroup(limb, 0.0)

    def goInitial(self, tm=7, wait=True, init_pose_type=0):
        pose = self.OffPose if init_pose_type == 1 else self.InitialPose
        for (name, _), angles in zip(GROUPS, pose):
            self.seq_svc.playPatternOfGroup(name, [[math.radians(a) for a in angles]], [tm])
        if wait:
            deadline = _now() + tm + 1.0
            while not self.seq_svc.isEmpty() and _now() < deadline:
                time.sleep(0.01)
        return True


class NextageClient(HIRONX):
    """rtmros_nextage's nextage_client.NextageClient: the hands object and the deprecated hand calls."""

    def __init__(self):
        HIRONX.__init__(self)
        self._hands = _Hands()
        self.deprecated_calls = []

    def _deprecated(self, name):
        self.deprecated_calls.append(name)  # does nothing with the default hands version

    def gripper_l_open(self):
        self._deprecated("gripper_l_open")

    def gripper_l_close(self):
        self._deprecated("gripper_l_close")

    def gripper_r_open(self):
        self._deprecated("gripper_r_open")

    def gripper_r_close(self):
        self._deprecated("gripper_r_close")
