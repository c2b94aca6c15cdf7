"""Controller bridge on loopback: the simulated controller behind the XML-RPC server, the cell's client."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cell.real_cell.rehearsal import robot_pc_python
from hal.errors import DeviceFault, DeviceTimeout, HalError, SafetyStop
from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.bridge_server import FAULT_BUSY, BridgeServer, ControllerError
from hal.nextage.sim_controller import SimController

SERVER_FILE = Path(__file__).resolve().parents[1] / "hal" / "nextage" / "bridge_server.py"
PERIOD_S = 0.005
KEY = b"0123456789abcdef0123456789abcdef"  # the shared secret of these tests' servers and clients


def _client(config):
    return BridgeClient(config, key=KEY)


@pytest.fixture(scope="module")
def key_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("bridge") / "key"
    path.write_bytes(KEY + b"\n")
    path.chmod(0o600)
    return path


@pytest.fixture
def sim():
    controller = SimController(control_period_s=PERIOD_S)
    yield controller
    controller.close()


@pytest.fixture
def served(sim):
    server = BridgeServer(sim, "127.0.0.1", 0, key=KEY).start()
    host, port = server.address
    client = _client(
        BridgeConfig(host=host, port=port, call_timeout_s=1.0, reconnect_attempts=1, reconnect_delay_s=0.02)
    )
    yield sim, server, client
    server.shutdown()


def larm_from(client, delta_rad, joint=0):
    start = client.joint_angles("larm")
    target = start.copy()
    target[joint] += delta_rad
    return start, target


def test_play_progresses_in_real_time(served):
    sim, _, client = served
    assert client.connect()["version"] == 2
    client.servo_on()
    start, target = larm_from(client, 0.3)
    duration_s = 0.4
    t_before_play = time.monotonic()
    client.play("larm", [target], [duration_s])
    t_after_play = time.monotonic()
    samples = []  # (time before the read, time after it, angle, moving)
    while time.monotonic() - t_before_play < duration_s + 0.15:
        before = time.monotonic()
        angle = client.joint_angles("larm")[0]
        samples.append((before, time.monotonic(), angle, client.status().moving))
        time.sleep(0.02)
    t0, t1, q, moving = map(np.array, zip(*samples))
    assert np.all(np.diff(q) >= -1e-12), "the joint moves one way only"
    rate = 0.3 / duration_s
    # never ahead of the clock; behind it by at most a few control periods (a busy machine: 50 ms)
    ahead_limit = start[0] + rate * np.clip(t1 - t_before_play, 0, duration_s) + rate * PERIOD_S
    behind_limit = start[0] + rate * np.clip(t0 - t_after_play - 0.05, 0, duration_s)
    assert np.all(q <= ahead_limit + 1e-9) and np.all(q >= behind_limit - 1e-9)
    middle = (t0 - t_after_play > 0.1) & (t1 - t_before_play < duration_s - 0.1)
    assert middle.sum() >= 3 and moving[middle].all()
    assert start[0] < q[middle][0] < q[middle][-1] < target[0]
    assert q[-1] == pytest.approx(target[0]) and not moving[-1]
    np.testing.assert_allclose(client.joint_angles("larm"), target)


def test_sequence_passes_its_points(served):
    sim, _, client = served
    client.servo_on()
    start = client.joint_angles("larm")
    points = np.array([start + 0.1, start + 0.2, start - 0.05])
    client.play("larm", points, [0.05, 0.05, 0.05])
    deadline = time.monotonic() + 2.0
    while client.status().moving and time.monotonic() < deadline:
        time.sleep(0.01)
    np.testing.assert_allclose(client.joint_angles("larm"), points[-1])


def test_stop_halts_within_one_control_period(served, wait_until):
    sim, _, client = served
    client.servo_on()
    start, target = larm_from(client, 1.0)  # 1 rad in 1 s: angle = start + elapsed time
    t_play = time.monotonic()
    client.play("larm", [target], [1.0])
    time.sleep(0.15)
    client.stop()
    t_stopped = time.monotonic()
    held = client.joint_angles("larm")[0]
    ticks = sim.ticks
    assert wait_until(lambda: sim.ticks >= ticks + 5)
    assert client.joint_angles("larm")[0] == held, "nothing moves once stop() returned"
    assert not client.status().moving
    # held where the motion was when stop() returned, give or take one control period
    assert held - start[0] <= (t_stopped - t_play) + PERIOD_S
    assert held - start[0] > 0.1


def test_servo_off_refuses_motion(served):
    sim, _, client = served
    _, target = larm_from(client, 0.1)
    with pytest.raises(DeviceFault, match="servo"):
        client.play("larm", [target], [0.5])
    assert not client.status().moving
    client.servo_on()
    client.play("larm", [target], [0.5])
    client.servo_off()  # drops the running motion too
    assert not client.status().moving and not client.status().servo_on


def test_bad_requests_are_faults_that_name_the_problem(served):
    sim, _, client = served
    client.servo_on()
    with pytest.raises(DeviceFault, match="unknown group"):
        client.joint_angles("tail")
    with pytest.raises(DeviceFault, match="bad request"):
        client._call("joint_angles")  # an argument short
    with pytest.raises(DeviceFault, match="6 joint angles"):
        client.play("larm", [[0.0, 0.0]], [1.0])
    with pytest.raises(DeviceFault, match="duration"):
        client.play("larm", [client.joint_angles("larm")], [0.0])
    _, target = larm_from(client, 0.2)
    client.play("larm", [target], [0.5])
    with pytest.raises(DeviceFault, match="busy"):
        client.play("larm", [target], [0.5])


def test_safety_stop_and_controller_fault_are_typed(served):
    sim, _, client = served
    client.servo_on()
    _, target = larm_from(client, 0.2)
    client.play("larm", [target], [0.5])
    sim.trigger_safety_stop("protective stop: collision detected")
    with pytest.raises(SafetyStop, match="collision"):
        client.status()
    with pytest.raises(SafetyStop):
        client.play("larm", [target], [0.5])
    with pytest.raises(SafetyStop):
        client.servo_on()
    assert client.status(check=False).safety_stop
    sim.reset_safety_stop()
    sim.set_fault("encoder error on LARM_JOINT2")
    with pytest.raises(DeviceFault, match="encoder"):
        client.status()


class _BlockingController(SimController):
    """stop() hangs until released: the client must time out, not hang."""

    def __init__(self):
        super().__init__(control_period_s=PERIOD_S)
        self.release = threading.Event()

    def stop(self):
        self.release.wait(5.0)
        super().stop()


def test_a_call_that_does_not_answer_times_out():
    controller = _BlockingController()
    server = BridgeServer(controller, "127.0.0.1", 0, key=KEY).start()
    try:
        client = _client(BridgeConfig(port=server.address[1], call_timeout_s=0.2))
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout, match="stop within 0.2 s"):
            client.stop()
        assert time.monotonic() - t0 < 0.5
        assert client.status().servo_on is False  # other calls still served meanwhile
    finally:
        controller.release.set()
        server.shutdown()
        controller.close()


def test_no_server_at_all_is_a_device_fault_after_the_retries():
    port = _free_port()
    client = _client(BridgeConfig(port=port, reconnect_attempts=2, reconnect_delay_s=0.02))
    t0 = time.monotonic()
    with pytest.raises(DeviceFault, match="link to the bridge .* is down.*3 attempt"):
        client.ping()
    assert time.monotonic() - t0 < 1.0


def test_reconnects_after_a_server_restart(sim):
    server = BridgeServer(sim, "127.0.0.1", 0, key=KEY).start()
    port = server.address[1]
    client = _client(BridgeConfig(port=port, reconnect_attempts=20, reconnect_delay_s=0.02))
    client.servo_on()
    server.shutdown()
    restarted = []

    def restart():
        time.sleep(0.15)  # the client is retrying by now
        restarted.append(BridgeServer(sim, "127.0.0.1", port, key=KEY).start())

    thread = threading.Thread(target=restart, daemon=True)
    thread.start()
    try:
        assert client.status().servo_on  # retried until the new server answered
        assert client.ping()["server"] == "harness-bridge"
    finally:
        thread.join(2.0)
        for s in restarted:
            s.shutdown()


def test_play_is_not_repeated_on_a_dropped_link(sim):
    """A reset mid-call may have started the motion: play must fail, not send it twice."""
    server = BridgeServer(sim, "127.0.0.1", 0, key=KEY).start()
    port = server.address[1]
    server.shutdown()
    client = _client(BridgeConfig(port=port, reconnect_attempts=0))
    with pytest.raises(DeviceFault, match="link .* down"):
        client.play("larm", [sim.joint_angles("larm")], [0.1])


def test_watchdog_stops_motion_when_the_cell_goes_quiet(sim):
    server = BridgeServer(sim, "127.0.0.1", 0, watchdog_s=0.2, key=KEY).start()
    try:
        client = _client(BridgeConfig(port=server.address[1]))
        client.servo_on()
        _, target = larm_from(client, 0.5)
        client.play("larm", [target], [3.0])
        deadline = time.monotonic() + 2.0
        while sim.status()["moving"] and time.monotonic() < deadline:  # direct look: not a call
            time.sleep(0.02)
        assert not sim.status()["moving"]
        with pytest.raises(DeviceFault, match="watchdog"):
            client.status()
        client.play("larm", [client.joint_angles("larm")], [0.05])  # a new motion clears the note
        assert client.status().fault == ""
    finally:
        server.shutdown()


# ---- the server as its own process: killed, and under Python 2 ---------------------------------


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn_server(python, key_file, *extra):
    process = subprocess.Popen(
        [
            python,
            str(SERVER_FILE),
            "--dry-run",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--key-file",
            str(key_file),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = _readline(process, timeout_s=10.0)
    if not line.startswith("bridge listening on"):
        process.kill()
        process.wait(5)
        raise RuntimeError(f"bridge server did not start: {line!r}")
    return process, int(line.rsplit(":", 1)[1])


def _readline(process, timeout_s):
    lines = []
    reader = threading.Thread(target=lambda: lines.append(process.stdout.readline()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    return lines[0].strip() if lines else ""


def _kill(process):
    process.kill()
    process.wait(5)
    process.stdout.close()


def test_server_process_killed_gives_a_typed_error(key_file):
    process, port = _spawn_server(sys.executable, key_file)
    client = _client(BridgeConfig(port=port, reconnect_attempts=2, reconnect_delay_s=0.02))
    try:
        client.connect()
        client.servo_on()
        client.play("larm", [[0.1] * 6], [0.1])
        np.testing.assert_allclose(client.joint_angles("larm"), [0.1] * 6)
    finally:
        _kill(process)
    with pytest.raises(DeviceFault) as raised:
        client.status()
    assert isinstance(raised.value, HalError) and raised.value.device == "arm"


def test_a_dropped_bridge_stops_the_cell(sim, run_cell, small_config):
    """Wired into a fake cell as a controller heartbeat: the lost link ends the run with a fault."""
    server = BridgeServer(sim, "127.0.0.1", 0, key=KEY).start()
    client = _client(BridgeConfig(port=server.address[1], reconnect_attempts=1, reconnect_delay_s=0.01))
    polls = []

    def prepare(backend):
        poll = backend.arm.poll_motion

        def poll_with_heartbeat():
            polls.append(1)
            if len(polls) == 3:
                server.shutdown()  # the robot PC goes away mid-motion
            client.status()
            return poll()

        backend.arm.poll_motion = poll_with_heartbeat

    result, _ = run_cell(small_config(objects=2), prepare=prepare)
    assert result.fault is not None and result.fault.kind == "DeviceFault"
    assert "bridge" in result.fault.message and "down" in result.fault.message
    assert len(polls) == 3 and result.summary["attempts"] == 0


PYTHON2 = robot_pc_python()


@pytest.mark.skipif(PYTHON2 is None, reason="no python2 interpreter here")
def test_server_compiles_under_python2():
    code = "import sys; p = sys.argv[1]; compile(open(p).read(), p, 'exec')"
    run = subprocess.run([PYTHON2, "-c", code, str(SERVER_FILE)], capture_output=True, text=True, timeout=20)
    assert run.returncode == 0, run.stderr


@pytest.mark.skipif(PYTHON2 is None, reason="no python2 interpreter here")
def test_python2_server_talks_to_the_client(key_file):
    process, port = _spawn_server(PYTHON2, key_file, "--watchdog", "0")
    try:
        client = _client(BridgeConfig(port=port))
        assert client.connect()["server"] == "harness-bridge"
        assert client.groups() == {"torso": 1, "head": 2, "rarm": 6, "larm": 6}
        with pytest.raises(DeviceFault, match="servo"):
            client.play("larm", [[0.2] * 6], [0.1])
        client.servo_on()
        client.play("larm", [[0.2] * 6], [0.1])
        np.testing.assert_allclose(client.joint_angles("larm"), [0.2] * 6)
        assert client.status().moving is False
        with pytest.raises(DeviceFault, match="unknown group"):
            client.joint_angles("tail")
    finally:
        _kill(process)


def test_controller_error_carries_its_code():
    error = ControllerError(FAULT_BUSY, "larm still moving")
    assert error.code == FAULT_BUSY and "larm" in str(error)
