"""Access control of the controller bridge: signed requests, replays, the version handshake, one leased cell."""

from __future__ import annotations

import http.client
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import pytest

from hal.errors import DeviceFault
from hal.nextage import bridge_server
from hal.nextage.bridge_client import (
    BridgeAuthError,
    BridgeClient,
    BridgeConfig,
    BridgeLeaseHeld,
    BridgeReplayError,
    BridgeVersionError,
)
from hal.nextage.bridge_server import (
    FAULT_AUTH,
    FAULT_REPLAY,
    FAULT_SESSION,
    HEADER_COUNTER,
    HEADER_MAC,
    HEADER_SESSION,
    REPLAY_WINDOW,
    BridgeServer,
    DryRunController,
    KeyFileError,
    load_key,
    sign,
)

SERVER_FILE = Path(__file__).resolve().parents[1] / "hal" / "nextage" / "bridge_server.py"
KEY = b"the-cells-shared-bridge-key-0123456789"
OTHER_KEY = b"a-key-that-is-not-the-cells-9876543210"


@pytest.fixture
def server():
    bridge = BridgeServer(DryRunController(), "127.0.0.1", 0, key=KEY, lease_s=0.5).start()
    yield bridge
    bridge.shutdown()


def client_of(server, key=KEY, **config):
    config = {"reconnect_attempts": 0, **config}
    return BridgeClient(BridgeConfig(port=server.address[1], **config), key=key)


def raw_proxy(server):
    host, port = server.address
    return xmlrpc.client.ServerProxy(f"http://{host}:{port}")


def post(server, body: bytes, headers: dict):
    """One raw request; the decoded result, or the xmlrpc Fault the server answered."""
    connection = http.client.HTTPConnection(*server.address, timeout=2.0)
    try:
        connection.request("POST", "/RPC2", body, {"Content-Type": "text/xml", **headers})
        reply = connection.getresponse().read()
    finally:
        connection.close()
    try:
        return xmlrpc.client.loads(reply)[0][0]
    except xmlrpc.client.Fault as fault:
        return fault


def signed(session, counter, method, *params, key=KEY):
    body = xmlrpc.client.dumps(params, method).encode()
    headers = {HEADER_SESSION: session, HEADER_COUNTER: str(counter), HEADER_MAC: sign(key, session, counter, body)}
    return body, headers


def test_an_unauthenticated_client_gets_only_ping(server):
    proxy = raw_proxy(server)
    assert proxy.ping()["version"] == 2  # the version check works before any key does
    for call in (proxy.status, proxy.stop, proxy.servo_on):
        with pytest.raises(xmlrpc.client.Fault) as raised:
            call()
        assert raised.value.faultCode == FAULT_AUTH and "signed" in raised.value.faultString
    keyless = BridgeClient(BridgeConfig(port=server.address[1]))  # the old constructor: no key configured
    with pytest.raises(BridgeAuthError, match="no bridge key: set BridgeConfig.key_file"):
        keyless.status()


def test_a_wrong_key_is_refused(server):
    with pytest.raises(BridgeAuthError, match="different keys") as raised:
        client_of(server, key=OTHER_KEY).connect()
    assert isinstance(raised.value, DeviceFault)
    assert not server.controller.status()["servo_on"]


def test_a_tampered_request_is_refused(server):
    client = client_of(server)
    client.connect()
    session = client._session
    body, headers = signed(session, 50, "joint_angles", "larm")
    tampered = body.replace(b"<methodName>joint_angles<", b"<methodName>servo_on<")  # same MAC, another call
    assert post(server, tampered, headers).faultCode == FAULT_AUTH
    assert post(server, body, headers) == [0.0] * 6  # the untampered one runs


def test_a_replayed_request_is_refused(server):
    session = raw_proxy(server).challenge()  # a session of its own, signed here by hand
    body, headers = signed(session, 100, "servo_on")
    assert post(server, body, headers) is True
    assert post(server, *signed(session, 101, "servo_off")) is True
    replay = post(server, body, headers)
    assert replay.faultCode == FAULT_REPLAY and not server.controller.status()["servo_on"]
    # a counter out of order but inside the window is new; one below the window is a replay
    assert post(server, *signed(session, 100 - 3, "status"))["servo_on"] is False
    assert post(server, *signed(session, 100 - REPLAY_WINDOW, "status")).faultCode == FAULT_REPLAY
    # the client maps the fault to a typed error
    with pytest.raises(BridgeReplayError):
        raise client_of(server)._fault_error("servo_on", replay)


def test_a_session_the_server_did_not_hand_out_is_refused(server):
    assert post(server, *signed("0" * 32, 1, "status")).faultCode == FAULT_SESSION
    challenge = raw_proxy(server).challenge()
    assert post(server, *signed(challenge, 1, "status"))["servo_on"] is False
    # a stolen challenge is useless without the key
    other = raw_proxy(server).challenge()
    assert post(server, *signed(other, 1, "status", key=OTHER_KEY)).faultCode == FAULT_AUTH


def test_a_second_cell_is_refused_until_the_lease_is_released_or_lapses(server):
    first, second = client_of(server), client_of(server)
    first.connect()
    first.servo_on()
    with pytest.raises(BridgeLeaseHeld, match="another cell holds the bridge"):
        second.connect()
    with pytest.raises(BridgeLeaseHeld):
        second.play("larm", [[0.1] * 6], [0.1])
    with pytest.raises(BridgeLeaseHeld):
        second.hand_close("left")
    assert second.status().servo_on  # reading state and stopping need no lease
    second.stop()
    first.play("larm", [[0.1] * 6], [0.1])  # the holder still controls the robot
    first.release()
    second.connect()
    with pytest.raises(BridgeLeaseHeld):
        first.servo_off()
    time.sleep(0.6)  # the second goes quiet longer than the 0.5 s lease
    first.servo_off()  # the lease lapsed: the first cell takes it back
    assert not first.status().servo_on


def test_the_watchdog_ends_a_silent_cells_lease():
    bridge = BridgeServer(DryRunController(), "127.0.0.1", 0, key=KEY, watchdog_s=0.2).start()
    try:
        assert bridge.lease_s == 0.2
        first, second = client_of(bridge), client_of(bridge)
        first.connect()
        with pytest.raises(BridgeLeaseHeld):
            second.connect()
        time.sleep(0.4)
        assert bridge._holder is None  # ended by the watchdog thread, not by the next call
        second.connect()
    finally:
        bridge.shutdown()


def test_a_protocol_version_mismatch_is_a_typed_error_that_says_what_to_do(server, monkeypatch):
    client = client_of(server)
    client.connect()
    with pytest.raises(BridgeVersionError, match="the cell speaks 3"):
        client._call("hello", 3, "a newer cell")  # the server checks the client's version
    monkeypatch.setattr(bridge_server, "PROTOCOL_VERSION", 1)  # an old bridge on the robot PC
    with pytest.raises(
        BridgeVersionError,
        match="bridge protocol version 1 on the robot PC, the cell speaks 2: update bridge_server.py on the robot PC",
    ):
        client_of(server).connect()


def test_a_restarted_server_is_handshaken_again(server):
    client = client_of(server, reconnect_attempts=20, reconnect_delay_s=0.02)
    client.connect()
    port = server.address[1]
    server.shutdown()
    restarted = BridgeServer(DryRunController(), "127.0.0.1", port, key=KEY).start()
    try:
        client.servo_on()  # FAULT_SESSION from the new server: a new session, then the call again
        assert restarted.controller.status()["servo_on"]
    finally:
        restarted.shutdown()


def test_key_files_readable_by_others_are_refused(tmp_path):
    path = tmp_path / "key"
    path.write_bytes(KEY + b"\n")
    path.chmod(0o640)
    with pytest.raises(KeyFileError, match="readable by others than its owner"):
        load_key(str(path))
    with pytest.raises(BridgeAuthError, match="chmod 600"):
        BridgeClient(BridgeConfig(key_file=str(path))).connect()
    run = subprocess.run(
        [sys.executable, str(SERVER_FILE), "--dry-run", "--port", "0", "--key-file", str(path)],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert run.returncode == 2 and "bridge not started: key file" in run.stderr and "chmod 600" in run.stderr
    path.chmod(0o600)
    assert load_key(str(path)) == KEY
    (tmp_path / "short").write_bytes(b"abc")
    (tmp_path / "short").chmod(0o600)
    with pytest.raises(KeyFileError, match="at least 16"):
        load_key(str(tmp_path / "short"))
    with pytest.raises(KeyFileError, match="needs the shared key"):
        BridgeServer(DryRunController(), "127.0.0.1", 0)


def test_the_server_listens_on_loopback_unless_told(tmp_path):
    path = tmp_path / "key"
    path.write_bytes(KEY)
    path.chmod(0o600)
    process = subprocess.Popen(
        [sys.executable, str(SERVER_FILE), "--dry-run", "--port", "0", "--key-file", str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        line = process.stdout.readline()
        assert line.startswith("bridge listening on 127.0.0.1:")
        client = BridgeClient(BridgeConfig(port=int(line.rsplit(":", 1)[1]), key_file=str(path)))
        assert client.connect()["version"] == 2  # the key read from its file, as on the cell's PC
    finally:
        process.kill()
        process.wait(5)
        process.stdout.close()
