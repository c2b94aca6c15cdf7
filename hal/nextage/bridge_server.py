"""Controller bridge: a small XML-RPC server that runs beside hrpsys on the NEXTAGE Open's PC.

The robot PC's hrpsys Python API usually lives in a Python 2.7 environment, so this file runs on
Python 2.7 and 3 with the standard library only (no f-strings, type hints or dataclasses here).

Start it on the robot PC, in a shell where hrpsys' Python API imports (the one where
`nextage_ros_bridge` / `hironx_ros_bridge` scripts work, e.g. after sourcing the ROS setup):

    python bridge_server.py --host 0.0.0.0 --port 8765 --robot "HiroNX(Robot)0" --watchdog 1.0

`--dry-run` serves a stand-in controller that moves nothing and answers every call: use it to check
the network and the cell's client before the robot is involved. The server prints
`bridge listening on HOST:PORT` once it accepts calls (`--port 0` picks a free port).

Protocol (XML-RPC over HTTP; angles in rad, times in s; every method returns a value, never None):

    ping()                               -> {"server": "harness-bridge", "version": 1, "uptime_s": s}
    servo_on() / servo_off()             -> True
    go_initial(duration_s)               -> True
    play(group, angles_rad, durations_s) -> True   angles_rad: points, each the group's joint angles;
                                                   durations_s[i]: time to reach point i from the last
    stop()                               -> True   every group holds where it is
    joint_angles(group)                  -> [rad, ...]
    status()                             -> {"moving": bool, "servo_on": bool,
                                             "fault": str, "safety_stop": str}  ("" = none)
    groups()                             -> {"larm": 6, ...}

Errors cross the wire as xmlrpc Faults whose faultCode is one of the FAULT_* codes below.
The watchdog (`--watchdog S`) stops every motion when no call has arrived for S seconds while
something moves: a cell that hangs or loses the link must not leave the arm running.
"""

from __future__ import print_function

import argparse
import logging
import math
import sys
import threading
import time

try:  # Python 3
    from socketserver import ThreadingMixIn
    from xmlrpc.client import Fault
    from xmlrpc.server import SimpleXMLRPCRequestHandler, SimpleXMLRPCServer
except ImportError:  # Python 2.7
    from SimpleXMLRPCServer import SimpleXMLRPCRequestHandler, SimpleXMLRPCServer
    from SocketServer import ThreadingMixIn
    from xmlrpclib import Fault

PROTOCOL_VERSION = 1
SERVER_NAME = "harness-bridge"

FAULT_BAD_REQUEST = 1  # malformed arguments (unknown group, wrong lengths, not finite): nothing moved
FAULT_SERVO_OFF = 2  # motion refused: the servos are off
FAULT_SAFETY_STOP = 3  # a protective or emergency stop is active: an operator must reset it
FAULT_BUSY = 4  # a motion still plays on that group: stop it first
FAULT_CONTROLLER = 5  # the controller refused or failed the call
FAULT_INTERNAL = 6  # a bug in the bridge or the controller adapter

# monotonic only exists on Python 3; the watchdog tolerates the wall clock on 2.7
_now = getattr(time, "monotonic", time.time)
_log = logging.getLogger("bridge_server")


class ControllerError(Exception):
    """Raised by a controller to refuse or fail a call; crosses the wire as Fault(code, message)."""

    def __init__(self, code, message):
        Exception.__init__(self, message)
        self.code = code
        self.message = message


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and not (
        math.isnan(value) or math.isinf(value))


def _check_play(group_sizes, group, angles_rad, durations_s):
    """Raise ControllerError(FAULT_BAD_REQUEST) naming what is wrong with a play request."""
    if group not in group_sizes:
        raise ControllerError(FAULT_BAD_REQUEST, "unknown group %r; groups are %s" % (group, sorted(group_sizes)))
    if not isinstance(angles_rad, list) or not isinstance(durations_s, list) or not angles_rad:
        raise ControllerError(FAULT_BAD_REQUEST, "angles_rad and durations_s must be non-empty lists")
    if len(angles_rad) != len(durations_s):
        raise ControllerError(FAULT_BAD_REQUEST, "%d points but %d durations" % (len(angles_rad), len(durations_s)))
    size = group_sizes[group]
    for i, point in enumerate(angles_rad):
        if not isinstance(point, list) or len(point) != size:
            raise ControllerError(FAULT_BAD_REQUEST, "point %d of %s must hold %d joint angles" % (i, group, size))
        if not all(_is_number(a) for a in point):
            raise ControllerError(FAULT_BAD_REQUEST, "point %d of %s has a non-finite angle" % (i, group))
    for i, duration in enumerate(durations_s):
        if not _is_number(duration) or duration <= 0:
            raise ControllerError(FAULT_BAD_REQUEST, "duration %d must be a finite number > 0 s" % i)


class _Server(ThreadingMixIn, SimpleXMLRPCServer):
    # One thread per request: a call that blocks in the controller (servo on waits for the
    # operator's confirmation) must not hold back stop() or status().
    daemon_threads = True
    allow_reuse_address = True


class _Handler(SimpleXMLRPCRequestHandler):
    rpc_paths = ("/", "/RPC2")


class BridgeServer(object):
    """Serves one controller object over XML-RPC.

    The controller provides servo_on(), servo_off(), go_initial(duration_s),
    play(group, angles_rad, durations_s), stop(), joint_angles(group) -> list,
    status() -> dict(moving, servo_on, fault, safety_stop) and group_sizes() -> dict;
    it is thread-safe and its calls return promptly (motions run in the background).
    """

    def __init__(self, controller, host="127.0.0.1", port=0, watchdog_s=None):
        self.controller = controller
        self.watchdog_s = watchdog_s
        self._group_sizes = dict(controller.group_sizes())
        self._server = _Server((host, port), requestHandler=_Handler, logRequests=False, allow_none=False)
        self._started_at = _now()
        self._last_call = _now()
        self._watchdog_note = ""
        self._lock = threading.Lock()
        self._closing = threading.Event()
        self._serving = threading.Event()
        self._threads = []
        for name in ("ping", "servo_on", "servo_off", "go_initial", "play", "stop", "joint_angles", "status",
                     "groups"):
            self._server.register_function(self._wrap(getattr(self, "_rpc_" + name)), name)

    @property
    def address(self):
        return self._server.server_address[:2]

    # ---- lifecycle -------------------------------------------------------------------------

    def serve_forever(self):
        """Serve until shutdown(); runs the watchdog beside it when one is set."""
        if self.watchdog_s:
            watchdog = threading.Thread(target=self._watch, name="bridge-watchdog")
            watchdog.daemon = True
            watchdog.start()
            self._threads.append(watchdog)
        self._serving.set()
        self._server.serve_forever(poll_interval=0.05)

    def start(self):
        """Serve in a daemon thread (tests, embedding); returns at once."""
        thread = threading.Thread(target=self.serve_forever, name="bridge-server")
        thread.daemon = True
        thread.start()
        self._threads.append(thread)
        return self

    def shutdown(self, timeout_s=2.0):
        """Stop serving, close the socket and join the threads started here."""
        self._closing.set()
        if self._serving.is_set():  # shutdown() waits for a serve_forever() that must have begun
            self._server.shutdown()
        self._server.server_close()
        for thread in self._threads:
            thread.join(timeout_s)

    # ---- calls -----------------------------------------------------------------------------

    def _wrap(self, method):
        def call(*args):
            with self._lock:
                self._last_call = _now()
            try:
                return method(*args)
            except Fault:
                raise
            except ControllerError as error:
                raise Fault(error.code, error.message)
            except TypeError as error:
                if sys.exc_info()[2].tb_next is None:  # raised binding the arguments: the client's mistake
                    raise Fault(FAULT_BAD_REQUEST, "%s: %s" % (method.__name__[5:], error))
                _log.exception("controller call %s failed", method.__name__)
                raise Fault(FAULT_INTERNAL, "TypeError: %s" % error)
            except Exception as error:
                _log.exception("controller call %s failed", method.__name__)
                raise Fault(FAULT_INTERNAL, "%s: %s" % (type(error).__name__, error))
        call.__name__ = method.__name__
        return call

    def _clear_watchdog_note(self):
        with self._lock:
            self._watchdog_note = ""

    def _rpc_ping(self):
        return {"server": SERVER_NAME, "version": PROTOCOL_VERSION, "uptime_s": _now() - self._started_at}

    def _rpc_groups(self):
        return dict(self._group_sizes)

    def _rpc_servo_on(self):
        self.controller.servo_on()
        self._clear_watchdog_note()
        return True

    def _rpc_servo_off(self):
        self.controller.servo_off()
        return True

    def _rpc_go_initial(self, duration_s):
        if not _is_number(duration_s) or duration_s <= 0:
            raise ControllerError(FAULT_BAD_REQUEST, "go_initial duration must be a finite number > 0 s")
        self.controller.go_initial(float(duration_s))
        self._clear_watchdog_note()
        return True

    def _rpc_play(self, group, angles_rad, durations_s):
        _check_play(self._group_sizes, group, angles_rad, durations_s)
        self.controller.play(group, [[float(a) for a in point] for point in angles_rad],
                             [float(d) for d in durations_s])
        self._clear_watchdog_note()
        return True

    def _rpc_stop(self):
        self.controller.stop()
        return True

    def _rpc_joint_angles(self, group):
        if group not in self._group_sizes:
            raise ControllerError(FAULT_BAD_REQUEST, "unknown group %r; groups are %s"
                                  % (group, sorted(self._group_sizes)))
        return [float(a) for a in self.controller.joint_angles(group)]

    def _rpc_status(self):
        status = self.controller.status()
        with self._lock:
            note = self._watchdog_note
        fault = status.get("fault") or ""
        if note:
            fault = (fault + "; " + note) if fault else note
        return {"moving": bool(status.get("moving")), "servo_on": bool(status.get("servo_on")),
                "fault": fault, "safety_stop": status.get("safety_stop") or ""}

    # ---- watchdog --------------------------------------------------------------------------

    def _watch(self):
        period = min(0.05, self.watchdog_s / 4.0)
        while not self._closing.wait(period):
            with self._lock:
                silent_s = _now() - self._last_call
            if silent_s < self.watchdog_s:
                continue
            try:
                moving = self.controller.status().get("moving")
                if moving:
                    self.controller.stop()
                    note = "watchdog: no call from the cell for %.2f s; every motion was stopped" % silent_s
                    with self._lock:
                        self._watchdog_note = note
                    _log.warning(note)
            except Exception:
                _log.exception("watchdog could not check or stop the controller")


class DryRunController(object):
    """Moves nothing: a motion completes at once. For checking the link without the robot."""

    GROUP_SIZES = {"torso": 1, "head": 2, "rarm": 6, "larm": 6}

    def __init__(self):
        self._lock = threading.Lock()
        self._angles = dict((g, [0.0] * n) for g, n in self.GROUP_SIZES.items())
        self._servo_on = False

    def group_sizes(self):
        return dict(self.GROUP_SIZES)

    def servo_on(self):
        with self._lock:
            self._servo_on = True

    def servo_off(self):
        with self._lock:
            self._servo_on = False

    def go_initial(self, duration_s):
        pass

    def play(self, group, angles_rad, durations_s):
        with self._lock:
            if not self._servo_on:
                raise ControllerError(FAULT_SERVO_OFF, "servos are off: call servo_on first")
            self._angles[group] = list(angles_rad[-1])

    def stop(self):
        pass

    def joint_angles(self, group):
        with self._lock:
            return list(self._angles[group])

    def status(self):
        with self._lock:
            return {"moving": False, "servo_on": self._servo_on, "fault": "", "safety_stop": ""}


class HrpsysController(object):
    """Adapter onto hrpsys' Python API on the robot PC (HIRONX / NextageClient). Untested here.

    hrpsys conventions it bridges: setJointAnglesOfGroup takes degrees, playPatternOfGroup
    radians with one duration per point; clearOfGroup(group, 0) drops a playing pattern and
    holds; servoOn() asks the operator to confirm on the robot PC (on purpose: the cell cannot
    power the arm by itself), so the client gives servo_on a long timeout. Joint angles are the
    commanded ones (getJointAngles, degrees, groups in HIRONX.Groups order). A protective stop is
    reported when the servos drop out without a servo_off from here (emergency button or relay),
    or a joint reports a servo alarm (servoState bits 3..18).
    """

    GROUPS = (("torso", 1), ("head", 2), ("rarm", 6), ("larm", 6))  # HIRONX.Groups order

    def __init__(self, robot_name="HiroNX(Robot)0", url="", module="nextage_ros_bridge.nextage_client",
                 class_name="NextageClient"):
        import importlib  # lazily: hrpsys only exists on the robot PC
        robot_class = getattr(importlib.import_module(module), class_name)
        self.robot = robot_class()
        self.robot.init(robotname=robot_name, url=url)
        self._servo_expected = False
        self._lock = threading.Lock()

    def group_sizes(self):
        return dict(self.GROUPS)

    def servo_on(self):
        if self.robot.servoOn() != 1:
            raise ControllerError(FAULT_CONTROLLER, "servoOn failed (not calibrated or not confirmed)")
        with self._lock:
            self._servo_expected = True

    def servo_off(self):
        with self._lock:
            self._servo_expected = False
        self.robot.servoOff(wait=False)

    def go_initial(self, duration_s):
        self._check_can_move()
        self.robot.goInitial(tm=duration_s, wait=False)

    def play(self, group, angles_rad, durations_s):
        self._check_can_move()
        if not self.robot.seq_svc.isEmpty():
            raise ControllerError(FAULT_BUSY, "a motion is still playing: stop it first")
        if not self.robot.playPatternOfGroup(group, angles_rad, durations_s):
            raise ControllerError(FAULT_CONTROLLER, "playPatternOfGroup(%s) refused the pattern" % group)

    def stop(self):
        for group, _ in self.GROUPS:
            self.robot.clearOfGroup(group, 0.0)

    def joint_angles(self, group):
        flat = self.robot.getJointAngles()
        start = 0
        for name, size in self.GROUPS:
            if name == group:
                return [math.radians(a) for a in flat[start:start + size]]
            start += size
        raise ControllerError(FAULT_BAD_REQUEST, "unknown group %r" % group)

    def status(self):
        servo_on = bool(self.robot.isServoOn())
        return {"moving": not self.robot.seq_svc.isEmpty(), "servo_on": servo_on, "fault": "",
                "safety_stop": self._safety_stop(servo_on)}

    def _safety_stop(self, servo_on):
        alarms = []
        for joint, state in enumerate(self.robot.getActualState().servoState):
            alarm = (state[0] >> 3) & 0xFFFF
            if alarm:
                alarms.append("joint %d alarm 0x%x" % (joint, alarm))
        if alarms:
            return "servo alarm: " + ", ".join(alarms)
        with self._lock:
            expected = self._servo_expected
        if expected and not servo_on:
            return "servos dropped out without servo_off: emergency stop or relay off"
        return ""

    def _check_can_move(self):
        stop = self._safety_stop(bool(self.robot.isServoOn()))
        if stop:
            raise ControllerError(FAULT_SAFETY_STOP, stop)
        if not self.robot.isServoOn():
            raise ControllerError(FAULT_SERVO_OFF, "servos are off: call servo_on first")


def main(argv=None):
    parser = argparse.ArgumentParser(description="XML-RPC bridge between the harness cell and hrpsys")
    parser.add_argument("--host", default="0.0.0.0", help="address to listen on")
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    parser.add_argument("--robot", default="HiroNX(Robot)0", help="hrpsys robot RTC name")
    parser.add_argument("--url", default="", help="model URL passed to the hrpsys client's init()")
    parser.add_argument("--watchdog", type=float, default=1.0,
                        help="stop every motion after this many seconds without a call (0: off)")
    parser.add_argument("--dry-run", action="store_true", help="serve a controller that moves nothing")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    controller = DryRunController() if args.dry_run else HrpsysController(args.robot, args.url)
    server = BridgeServer(controller, args.host, args.port, watchdog_s=args.watchdog or None)
    host, port = server.address
    print("bridge listening on %s:%d" % (host, port))
    sys.stdout.flush()
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        try:
            controller.stop()
        finally:
            server.shutdown()


if __name__ == "__main__":
    main()
