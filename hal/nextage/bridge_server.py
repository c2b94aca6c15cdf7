"""Controller bridge: a small XML-RPC server that runs beside hrpsys on the NEXTAGE Open's PC.

The robot PC's hrpsys Python API usually lives in a Python 2.7 environment, so this file runs on
Python 2.7 and 3 with the standard library only (no f-strings, type hints or dataclasses here).

Start it on the robot PC, in a shell where hrpsys' Python API imports (the one where
`nextage_ros_bridge` / `hironx_ros_bridge` scripts work, e.g. after sourcing the ROS setup):

    python bridge_server.py --host 192.168.128.10 --port 8765 --key-file ~/.harness-bridge.key

`--host` is the robot PC's address on the cell's network (default 127.0.0.1: nothing else
reaches it). The key file holds the shared secret (the same file on the cell's PC) and must be
readable by its owner only; make one with

    python -c "import os, binascii; print(binascii.hexlify(os.urandom(32)).decode())" > key; chmod 600 key

The hrpsys client is `nextage_ros_bridge.nextage_client.NextageClient` on the robot
"RobotHardware0" (model /opt/jsk/etc/NEXTAGE/model/main.wrl) through the naming service at
nextage:15005 (`--robot`, `--url`, `--nameserver-host`, `--nameserver-port`, `--robot-module`,
`--robot-class` change them). `--dry-run` serves a stand-in controller that moves nothing: use it
to check the network, the key and the cell's client before the robot is involved. The server
prints `bridge listening on HOST:PORT` once it accepts calls (`--port 0` picks a free port).

Protocol version 2 (XML-RPC over HTTP; angles in rad, times in s; every method returns a value):

    ping()                               -> {"server": "harness-bridge", "version": 2, "uptime_s": s}
    challenge()                          -> a fresh session id (hex), single use, for hello
    hello(version, client_name)          -> {"server", "version", "lease_s"}; FAULT_VERSION on a mismatch
    acquire()                            -> {"lease_s": s}   take (or renew) the controlling lease
    release()                            -> True   give the lease up (stops any motion first)
    servo_on() / servo_off()             -> True   [lease]
    go_initial(duration_s)               -> True   [lease]
    play(group, angles_rad, durations_s) -> True   [lease] angles_rad: points, each the group's joint
                                                   angles; durations_s[i]: time to reach point i from
                                                   the last
    hand_open(side) / hand_close(side)   -> True   [lease] side "left" or "right"
    stop()                               -> True   every group holds where it is (any session)
    joint_angles(group)                  -> [rad, ...]  the ACTUAL (measured) angles
    commanded_angles(group)              -> [rad, ...]  the angles the controller commands
    tcp_pose(arm)                        -> 16 floats, row-major 4x4 of the arm's wrist link
                                            (LARM/RARM_JOINT5) as the controller measures it, WAIST frame
    status()                             -> {"moving": bool, "servo_on": bool,
                                             "fault": str, "safety_stop": str}  ("" = none)
    groups()                             -> {"larm": 6, ...}

Authentication. Every request but ping and challenge carries three HTTP headers:
X-Bridge-Session (the id challenge() handed out), X-Bridge-Counter (1, 2, ... per session) and
X-Bridge-Mac = hex HMAC-SHA256(key, "<session>\\n<counter>\\n" + the request body), the body
holding the method name and every parameter. A counter that was already used, or lies more than
REPLAY_WINDOW below the highest seen, is a replay (FAULT_REPLAY); an id the server did not hand
out, or has forgotten (a restart), is FAULT_SESSION (the client handshakes again).

Lease. One session at a time controls the robot: the calls marked [lease] take the lease when it
is free and renew it; while another session holds it they get FAULT_LEASE_HELD. The lease ends
with release(), or when its holder has made no call for `lease_s` (the watchdog period unless
set). Reading state and stop() need no lease: any authenticated session may stop the robot.

Errors cross the wire as xmlrpc Faults whose faultCode is one of the FAULT_* codes below.
The watchdog (`--watchdog S`) stops every motion when the lease holder has made no call for S
seconds while something moves: a cell that hangs or loses the link must not leave the arm running.
"""

from __future__ import print_function

import argparse
import binascii
import collections
import hashlib
import hmac
import logging
import math
import os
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

PROTOCOL_VERSION = 2
SERVER_NAME = "harness-bridge"

FAULT_BAD_REQUEST = 1  # malformed arguments (unknown group, wrong lengths, not finite): nothing moved
FAULT_SERVO_OFF = 2  # motion refused: the servos are off
FAULT_SAFETY_STOP = 3  # a protective or emergency stop is active: an operator must reset it
FAULT_BUSY = 4  # a motion still plays on that group: stop it first
FAULT_CONTROLLER = 5  # the controller refused or failed the call
FAULT_INTERNAL = 6  # a bug in the bridge or the controller adapter
FAULT_AUTH = 7  # no signature, or one that does not verify (a wrong key): nothing ran
FAULT_REPLAY = 8  # the request's counter was already used in its session: nothing ran
FAULT_SESSION = 9  # an unknown or forgotten session id: handshake again (challenge, hello)
FAULT_LEASE_HELD = 10  # another cell holds the bridge: wait for its lease to lapse or be released
FAULT_VERSION = 11  # the client speaks another protocol version

HEADER_SESSION = "X-Bridge-Session"
HEADER_COUNTER = "X-Bridge-Counter"
HEADER_MAC = "X-Bridge-Mac"
REPLAY_WINDOW = 64  # counters this far below the highest seen may still arrive (concurrent calls)
MIN_KEY_BYTES = 16
_MAX_SESSIONS = 16  # remembered sessions; the least recently used is forgotten (its client re-handshakes)
_MAX_CHALLENGES = 32  # outstanding challenges; unauthenticated callers cannot grow this
_CHALLENGE_TTL_S = 30.0
_UNSIGNED = frozenset(("ping", "challenge"))
_LEASED = frozenset(("servo_on", "servo_off", "go_initial", "play", "hand_open", "hand_close", "acquire"))
HAND_SIDES = ("left", "right")
ARM_LINKS = {"larm": "LARM_JOINT5", "rarm": "RARM_JOINT5"}  # the wrist links getCurrentPose knows

# monotonic only exists on Python 3; the watchdog tolerates the wall clock on 2.7
_now = getattr(time, "monotonic", time.time)
_log = logging.getLogger("bridge_server")


class ControllerError(Exception):
    """Raised by a controller to refuse or fail a call; crosses the wire as Fault(code, message)."""

    def __init__(self, code, message):
        Exception.__init__(self, message)
        self.code = code
        self.message = message


class KeyFileError(Exception):
    """The shared key file is missing, too short, or readable by others than its owner."""


def load_key(path):
    """The shared secret from `path`: its content, surrounding whitespace stripped.

    Refuses a file that its group or others may read: the key is as good as public then.
    """
    path = os.path.expanduser(path)
    try:
        mode = os.stat(path).st_mode
        if mode & 0o077:
            raise KeyFileError("key file %s is readable by others than its owner (mode %o): "
                               "run chmod 600 %s" % (path, mode & 0o777, path))
        with open(path, "rb") as handle:
            key = handle.read().strip()
    except (IOError, OSError) as error:
        raise KeyFileError("cannot read the key file %s: %s" % (path, error))
    if len(key) < MIN_KEY_BYTES:
        raise KeyFileError("key file %s holds %d bytes; at least %d are needed" % (path, len(key), MIN_KEY_BYTES))
    return key


def sign(key, session, counter, body):
    """The request signature: hex HMAC-SHA256 over session, counter and the exact request body."""
    message = ("%s\n%d\n" % (session, counter)).encode("ascii") + body
    return hmac.new(key, message, hashlib.sha256).hexdigest()


def _new_id():
    return binascii.hexlify(os.urandom(16)).decode("ascii")


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool) and not (
        math.isnan(value) or math.isinf(value))


def _check_play(group_sizes, group, angles_rad, durations_s):
    """Raise ControllerError(FAULT_BAD_REQUEST) naming what is wrong with a play request."""
    if not isinstance(group, str) or group not in group_sizes:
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


class _Session(object):
    def __init__(self, now):
        self.highest = 0
        self.seen = set()  # counters used within REPLAY_WINDOW of the highest
        self.last_call = now

    def admit(self, counter):
        """Whether `counter` is new in this session; records it."""
        if counter <= self.highest - REPLAY_WINDOW or counter in self.seen:
            return False
        self.seen.add(counter)
        if counter > self.highest:
            self.highest = counter
            floor = counter - REPLAY_WINDOW
            self.seen = set(c for c in self.seen if c > floor)
        return True


class _Server(ThreadingMixIn, SimpleXMLRPCServer):
    # One thread per request: a call that blocks in the controller (servo on waits for the
    # operator's confirmation) must not hold back stop() or status().
    daemon_threads = True
    allow_reuse_address = True
    bridge = None  # the BridgeServer, which checks every request before it runs


class _Handler(SimpleXMLRPCRequestHandler):
    rpc_paths = ("/", "/RPC2")

    def decode_request_content(self, data):
        data = SimpleXMLRPCRequestHandler.decode_request_content(self, data)
        self._bridge_body = data  # the signature covers these exact bytes
        return data

    def _dispatch(self, method, params):
        # called by _marshaled_dispatch, which turns a raised Fault into a Fault reply
        return self.server.bridge._dispatch_request(method, params, self.headers, self._bridge_body)


class BridgeServer(object):
    """Serves one controller object over XML-RPC to one authenticated, leased client at a time.

    The controller provides servo_on(), servo_off(), go_initial(duration_s),
    play(group, angles_rad, durations_s), stop(), joint_angles(group) -> list (actual angles),
    status() -> dict(moving, servo_on, fault, safety_stop) and group_sizes() -> dict; optionally
    commanded_angles(group), tcp_pose(arm) -> 16 floats, hand_open(side), hand_close(side) (a
    controller without them answers FAULT_CONTROLLER). It is thread-safe and its calls return
    promptly (motions run in the background).

    `key` is the shared secret (bytes, see load_key). `lease_s` defaults to the watchdog period,
    or 10 s without a watchdog.
    """

    def __init__(self, controller, host="127.0.0.1", port=0, watchdog_s=None, key=None, lease_s=None):
        if not isinstance(key, bytes) or len(key) < MIN_KEY_BYTES:
            raise KeyFileError("BridgeServer needs the shared key: bytes, at least %d of them" % MIN_KEY_BYTES)
        self.controller = controller
        self.watchdog_s = watchdog_s
        self.lease_s = float(lease_s or watchdog_s or 10.0)
        self._key = key
        self._group_sizes = dict(controller.group_sizes())
        self._server = _Server((host, port), requestHandler=_Handler, logRequests=False, allow_none=False)
        self._server.bridge = self
        self._started_at = _now()
        self._last_control_call = _now()  # the lease holder's last call: what the watchdog watches
        self._watchdog_note = ""
        self._lock = threading.Lock()
        self._sessions = collections.OrderedDict()  # id -> _Session, least recently used first
        self._challenges = collections.OrderedDict()  # id -> issue time
        self._holder = None  # the session id holding the lease
        self._closing = threading.Event()
        self._serving = threading.Event()
        self._threads = []
        self._methods = {}
        for name in ("ping", "challenge", "hello", "acquire", "release", "servo_on", "servo_off", "go_initial",
                     "play", "stop", "joint_angles", "commanded_angles", "tcp_pose", "hand_open", "hand_close",
                     "status", "groups"):
            self._methods[name] = self._wrap(getattr(self, "_rpc_" + name))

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

    # ---- admission: signature, replay, session, lease ---------------------------------------

    def _dispatch_request(self, method, params, headers, body):
        session = self._admit(method, headers, body)
        call = self._methods.get(method)
        if call is None:
            raise Fault(FAULT_BAD_REQUEST, "method %r is not supported" % (method,))
        return call(session, *params)

    def _admit(self, method, headers, body):
        """The request's session id (None for an unsigned ping/challenge); raises Fault to refuse it."""
        session, counter, mac = headers.get(HEADER_SESSION), headers.get(HEADER_COUNTER), headers.get(HEADER_MAC)
        if session is None and counter is None and mac is None:
            if method in _UNSIGNED:
                return None
            raise Fault(FAULT_AUTH, "unauthenticated request for %r: this bridge (protocol %d) needs every call "
                        "signed with the shared key" % (method, PROTOCOL_VERSION))
        try:
            counter = int(counter)
            verified = counter >= 1 and hmac.compare_digest(sign(self._key, session, counter, body or b""), mac)
        except (TypeError, ValueError, UnicodeError):
            raise Fault(FAULT_AUTH, "malformed authentication headers")
        if not verified:
            raise Fault(FAULT_AUTH, "the request's signature does not verify: the cell and the robot PC "
                        "hold different keys")
        now = _now()
        with self._lock:
            state = self._sessions.get(session)
            if state is None:
                issued = self._challenges.pop(session, None)
                if issued is None or now - issued > _CHALLENGE_TTL_S:
                    raise Fault(FAULT_SESSION, "unknown or expired session: handshake again")
                state = self._sessions[session] = _Session(now)
                self._forget_sessions()
            if not state.admit(counter):
                raise Fault(FAULT_REPLAY, "counter %d of this session was already used: a replayed request" % counter)
            self._sessions.pop(session)  # most recently used last
            self._sessions[session] = state
            state.last_call = now
            self._end_lapsed_lease(now)
            if method in _LEASED:
                if self._holder is not None and self._holder != session:
                    left = self.lease_s - (now - self._sessions[self._holder].last_call)
                    raise Fault(FAULT_LEASE_HELD, "another cell holds the bridge (its lease lapses %.1f s after its "
                                "last call, in %.1f s at most)" % (self.lease_s, max(0.0, left)))
                self._holder = session
            if self._holder == session:
                self._last_control_call = now
        return session

    def _forget_sessions(self):
        # with the lock held; never forgets the lease holder
        while len(self._sessions) > _MAX_SESSIONS:
            for old in self._sessions:
                if old != self._holder:
                    del self._sessions[old]
                    break
            else:
                break

    def _end_lapsed_lease(self, now):
        # with the lock held
        if self._holder is None:
            return False
        state = self._sessions.get(self._holder)
        if state is None or now - state.last_call >= self.lease_s:
            _log.warning("the lease of session %s lapsed", self._holder[:8])
            self._holder = None
            return True
        return False

    # ---- calls -----------------------------------------------------------------------------

    def _wrap(self, method):
        def call(session, *args):
            try:
                return method(session, *args)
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

    def _optional(self, name):
        method = getattr(self.controller, name, None)
        if method is None:
            raise ControllerError(FAULT_CONTROLLER, "this controller (%s) has no %s"
                                  % (type(self.controller).__name__, name))
        return method

    def _rpc_ping(self, session):
        return {"server": SERVER_NAME, "version": PROTOCOL_VERSION, "uptime_s": _now() - self._started_at}

    def _rpc_challenge(self, session):
        now = _now()
        with self._lock:
            for old, issued in list(self._challenges.items()):
                if now - issued > _CHALLENGE_TTL_S or len(self._challenges) >= _MAX_CHALLENGES:
                    del self._challenges[old]
            challenge = _new_id()
            self._challenges[challenge] = now
        return challenge

    def _rpc_hello(self, session, version, client_name=""):
        if version != PROTOCOL_VERSION:
            raise ControllerError(FAULT_VERSION, "bridge protocol version %d on the robot PC, the cell speaks %r: "
                                  "update bridge_server.py on the robot PC" % (PROTOCOL_VERSION, version))
        _log.info("session %s: hello from %r", session[:8], client_name)
        return {"server": SERVER_NAME, "version": PROTOCOL_VERSION, "lease_s": self.lease_s}

    def _rpc_acquire(self, session):
        return {"lease_s": self.lease_s}  # _admit took or renewed it

    def _rpc_release(self, session):
        with self._lock:
            held = self._holder == session
            if held:
                self._holder = None
        if held and self.controller.status().get("moving"):
            self.controller.stop()  # nobody controls it any more: nothing may keep moving
        return True

    def _rpc_groups(self, session):
        return dict(self._group_sizes)

    def _rpc_servo_on(self, session):
        self.controller.servo_on()
        self._clear_watchdog_note()
        return True

    def _rpc_servo_off(self, session):
        self.controller.servo_off()
        return True

    def _rpc_go_initial(self, session, duration_s):
        if not _is_number(duration_s) or duration_s <= 0:
            raise ControllerError(FAULT_BAD_REQUEST, "go_initial duration must be a finite number > 0 s")
        self.controller.go_initial(float(duration_s))
        self._clear_watchdog_note()
        return True

    def _rpc_play(self, session, group, angles_rad, durations_s):
        _check_play(self._group_sizes, group, angles_rad, durations_s)
        self.controller.play(group, [[float(a) for a in point] for point in angles_rad],
                             [float(d) for d in durations_s])
        self._clear_watchdog_note()
        return True

    def _rpc_stop(self, session):
        self.controller.stop()
        return True

    def _check_group(self, group):
        if not isinstance(group, str) or group not in self._group_sizes:
            raise ControllerError(FAULT_BAD_REQUEST, "unknown group %r; groups are %s"
                                  % (group, sorted(self._group_sizes)))

    def _angles(self, group, angles):
        angles = [float(a) for a in angles]
        if len(angles) != self._group_sizes[group]:
            raise ControllerError(FAULT_CONTROLLER, "the controller sent %d angles for %s, not %d"
                                  % (len(angles), group, self._group_sizes[group]))
        return angles

    def _rpc_joint_angles(self, session, group):
        self._check_group(group)
        return self._angles(group, self.controller.joint_angles(group))

    def _rpc_commanded_angles(self, session, group):
        self._check_group(group)
        read = getattr(self.controller, "commanded_angles", None) or self.controller.joint_angles
        return self._angles(group, read(group))

    def _rpc_tcp_pose(self, session, arm):
        if not isinstance(arm, str) or arm not in ARM_LINKS:
            raise ControllerError(FAULT_BAD_REQUEST, "unknown arm %r; arms are %s" % (arm, sorted(ARM_LINKS)))
        pose = [float(v) for v in self._optional("tcp_pose")(arm)]
        if len(pose) != 16 or not all(_is_number(v) for v in pose):
            raise ControllerError(FAULT_CONTROLLER, "the controller's pose of %s is not 16 finite numbers" % arm)
        return pose

    def _check_side(self, side):
        if side not in HAND_SIDES:
            raise ControllerError(FAULT_BAD_REQUEST, "unknown hand %r; hands are %s" % (side, list(HAND_SIDES)))

    def _rpc_hand_open(self, session, side):
        self._check_side(side)
        self._optional("hand_open")(side)
        return True

    def _rpc_hand_close(self, session, side):
        self._check_side(side)
        self._optional("hand_close")(side)
        return True

    def _rpc_status(self, session):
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
            now = _now()
            with self._lock:
                silent_s = now - self._last_control_call
                self._end_lapsed_lease(now)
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
        self.hands = {"left": "open", "right": "open"}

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

    def hand_open(self, side):
        with self._lock:
            self.hands[side] = "open"

    def hand_close(self, side):
        with self._lock:
            self.hands[side] = "closed"

    def status(self):
        with self._lock:
            return {"moving": False, "servo_on": self._servo_on, "fault": "", "safety_stop": ""}


class HrpsysController(object):
    """Adapter onto hrpsys' Python API on the robot PC (HIRONX / NextageClient).

    Tested against hal/nextage/robot_api_double.py, a stand-in with the public API's names and
    signatures. hrpsys conventions it bridges:

    - rtm.nshost / rtm.nsport are read when the client's constructor runs initCORBA: they are set
      before the client is created.
    - playPatternOfGroup(gname, angles in rad, per-point durations) queues behind a running
      pattern and ignores a group it does not know: the server validates the group, and a play
      on a group still playing is refused here (FAULT_BUSY). The sequencer only says whether
      every queue is empty (seq_svc.isEmpty()), so each group's end time is kept here: a group
      is busy until its last pattern's end, unless the sequencer is empty. So the chest and
      the arm of one motion go as two plays, torso first, and play together.
    - stop: seq_svc.clearOfGroup(group, 0.0) drops each queue at once and the arm holds
      (HIRONX.clearOfGroup takes the group only).
    - servoOn() returns 1 even when power-on failed and asks the operator to confirm on the
      robot PC (on purpose: the cell cannot power the arm by itself, so the client gives
      servo_on a long timeout): the result is checked with isServoOn().
    - joint_angles are the ACTUAL angles (getActualState().angle, rad, in HIRONX.Groups order);
      commanded_angles the commanded ones (getJointAngles(), degrees).
    - tcp_pose: getCurrentPose of the arm's JOINT5 link, 16 floats, WAIST frame.
    - hands: robot._hands.gripper_l_open() etc. (NextageClient.gripper_*() are deprecated no-ops).

    A protective stop is reported when the servos drop out without a servo_off from here
    (emergency button or relay), or a joint reports a servo alarm (servoState bits 3..18).
    """

    GROUPS = (("torso", 1), ("head", 2), ("rarm", 6), ("larm", 6))  # HIRONX.Groups order

    def __init__(self, robot_name="RobotHardware0", url="/opt/jsk/etc/NEXTAGE/model/main.wrl",
                 module="nextage_ros_bridge.nextage_client", class_name="NextageClient",
                 nameserver_host="nextage", nameserver_port=15005, rtm_module="rtm"):
        import importlib  # lazily: hrpsys only exists on the robot PC
        robot_class = getattr(importlib.import_module(module), class_name)
        self._set_naming_service(importlib, rtm_module, nameserver_host, int(nameserver_port))
        self.robot = robot_class()  # runs initCORBA, which reads rtm.nshost / rtm.nsport
        self.robot.init(robotname=robot_name, url=url)
        self._servo_expected = False
        self._busy_until = {}  # group -> end time of its last pattern (_now clock)
        self._lock = threading.Lock()

    @staticmethod
    def _set_naming_service(importlib, rtm_module, host, port):
        # hrpsys' modules import rtm as "rtm" or as "hrpsys.rtm": set every copy that is loaded
        copies = [m for name, m in list(sys.modules.items())
                  if m is not None and (name == rtm_module or name.endswith("." + rtm_module))
                  and hasattr(m, "initCORBA")]
        if not copies:
            copies = [importlib.import_module(rtm_module)]
        for rtm in copies:
            rtm.nshost = host
            rtm.nsport = port

    def group_sizes(self):
        return dict(self.GROUPS)

    def servo_on(self):
        self.robot.servoOn()  # returns 1 whether or not the power came on
        if not self.robot.isServoOn():
            raise ControllerError(FAULT_CONTROLLER, "servoOn returned but the servos are off: not calibrated, "
                                  "an emergency stop pressed, or not confirmed at the robot PC")
        with self._lock:
            self._servo_expected = True

    def servo_off(self):
        with self._lock:
            self._servo_expected = False
            self._busy_until.clear()
        self.robot.servoOff(wait=False)  # wait=True would ask at the robot PC's console

    def go_initial(self, duration_s):
        self._check_can_move()
        if not self.robot.seq_svc.isEmpty():
            raise ControllerError(FAULT_BUSY, "a motion is still playing: stop it first")
        with self._lock:
            for group, _ in self.GROUPS:
                self._busy_until[group] = _now() + duration_s
        self.robot.goInitial(tm=duration_s, wait=False)

    def play(self, group, angles_rad, durations_s):
        self._check_can_move()
        with self._lock:
            busy = _now() < self._busy_until.get(group, 0.0)
        if busy and not self.robot.seq_svc.isEmpty():
            raise ControllerError(FAULT_BUSY, "%s is still playing a motion (busy): stop it first" % group)
        if not self.robot.playPatternOfGroup(group, angles_rad, durations_s):
            raise ControllerError(FAULT_CONTROLLER, "playPatternOfGroup(%s) refused the pattern" % group)
        with self._lock:
            self._busy_until[group] = _now() + sum(durations_s)

    def stop(self):
        for group, _ in self.GROUPS:
            self.robot.seq_svc.clearOfGroup(group, 0.0)  # 0 s: drop the queue at once, hold here
        with self._lock:
            self._busy_until.clear()

    def _slice(self, flat, group):
        start = 0
        for name, size in self.GROUPS:
            if name == group:
                return list(flat[start:start + size])
            start += size
        raise ControllerError(FAULT_BAD_REQUEST, "unknown group %r" % group)

    def joint_angles(self, group):
        return [float(a) for a in self._slice(self.robot.getActualState().angle, group)]

    def commanded_angles(self, group):
        return [math.radians(a) for a in self._slice(self.robot.getJointAngles(), group)]

    def tcp_pose(self, arm):
        return [float(v) for v in self.robot.getCurrentPose(ARM_LINKS[arm])]

    def hand_open(self, side):
        self._check_hand_power()
        (self.robot._hands.gripper_l_open if side == "left" else self.robot._hands.gripper_r_open)()

    def hand_close(self, side):
        self._check_hand_power()
        (self.robot._hands.gripper_l_close if side == "left" else self.robot._hands.gripper_r_close)()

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

    def _check_hand_power(self):
        stop = self._safety_stop(bool(self.robot.isServoOn()))
        if stop:  # the hand's valves must not move while an operator is at a stopped robot
            raise ControllerError(FAULT_SAFETY_STOP, stop)

    def _check_can_move(self):
        stop = self._safety_stop(bool(self.robot.isServoOn()))
        if stop:
            raise ControllerError(FAULT_SAFETY_STOP, stop)
        if not self.robot.isServoOn():
            raise ControllerError(FAULT_SERVO_OFF, "servos are off: call servo_on first")


def main(argv=None):
    parser = argparse.ArgumentParser(description="XML-RPC bridge between the harness cell and hrpsys")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on: the robot PC's address on the cell's network")
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free port)")
    parser.add_argument("--key-file", required=True,
                        help="file holding the shared key (the cell has the same); mode 600")
    parser.add_argument("--robot", default="RobotHardware0", help="hrpsys robot RTC name")
    parser.add_argument("--url", default="/opt/jsk/etc/NEXTAGE/model/main.wrl",
                        help="model URL passed to the hrpsys client's init()")
    parser.add_argument("--nameserver-host", default="nextage", help="the CORBA naming service's host")
    parser.add_argument("--nameserver-port", type=int, default=15005, help="the CORBA naming service's port")
    parser.add_argument("--robot-module", default="nextage_ros_bridge.nextage_client",
                        help="module of the hrpsys client class")
    parser.add_argument("--robot-class", default="NextageClient", help="the hrpsys client class")
    parser.add_argument("--rtm-module", default="rtm", help="the module whose nshost/nsport initCORBA reads")
    parser.add_argument("--watchdog", type=float, default=1.0,
                        help="stop every motion after this many seconds without a call from the cell (0: off)")
    parser.add_argument("--lease", type=float, default=0.0,
                        help="the controlling cell's lease lapses after this many silent seconds "
                             "(0: the watchdog period, or 10 s)")
    parser.add_argument("--dry-run", action="store_true", help="serve a controller that moves nothing")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        key = load_key(args.key_file)
    except KeyFileError as error:
        sys.stderr.write("bridge not started: %s\n" % error)
        return 2
    if args.dry_run:
        controller = DryRunController()
    else:
        try:
            controller = HrpsysController(args.robot, args.url, args.robot_module, args.robot_class,
                                          args.nameserver_host, args.nameserver_port, args.rtm_module)
        except Exception as error:
            sys.stderr.write("bridge not started: cannot reach the controller through the naming service at "
                             "%s:%d (%s: %s)\n" % (args.nameserver_host, args.nameserver_port,
                                                   type(error).__name__, error))
            return 3
    server = BridgeServer(controller, args.host, args.port, watchdog_s=args.watchdog or None, key=key,
                          lease_s=args.lease or None)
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
