"""The controller bridge takes arbitrary messages and answers only with results or typed errors."""

import xmlrpc.client

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hal.errors import HalError
from hal.nextage.bridge_client import BridgeClient, BridgeConfig
from hal.nextage.bridge_server import BridgeServer
from hal.nextage.sim_controller import GROUP_SIZES, SimController

METHODS = [
    "ping",
    "servo_on",
    "servo_off",
    "go_initial",
    "play",
    "stop",
    "joint_angles",
    "status",
    "groups",
    "nonexistent",
    "__init__",
    "_private",
]
values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**31), 2**31 - 1),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
    ),
    lambda inner: st.lists(inner, max_size=5),
    max_leaves=20,
)


KEY = b"fuzz-bridge-shared-key-0123456789"


@pytest.fixture(scope="module")
def server():
    controller = SimController(control_period_s=0.005)
    bridge = BridgeServer(controller, "127.0.0.1", 0, key=KEY).start()
    yield bridge
    bridge.shutdown()
    controller.close()


def xml_safe(value):
    """XML-RPC cannot carry None or NaN through every server: those are encoding errors, not messages."""
    try:
        xmlrpc.client.dumps((value,), allow_none=False)
        return True
    except (TypeError, OverflowError, ValueError):
        return False


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(METHODS), st.lists(values, max_size=4))
def test_raw_calls_get_an_answer_or_an_xmlrpc_fault_and_the_server_lives(server, method, args):
    host, port = server.address
    signer = BridgeClient(BridgeConfig(host=host, port=port), key=KEY)  # every raw call signed, as a cell's
    proxy = xmlrpc.client.ServerProxy(f"http://{host}:{port}", signer.authenticated_transport(), allow_none=False)
    if not all(xml_safe(a) for a in args):
        return
    try:
        proxy._ServerProxy__request(method, tuple(args))  # any name, even ones a proxy attribute would shadow
    except xmlrpc.client.Fault as fault:
        assert isinstance(fault.faultCode, int) and fault.faultString
    proxy.stop()  # the server still answers (and nothing keeps moving)
    assert proxy.ping()
    proxy.release()  # the next example's session may take the lease


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(max_size=10), values, values)
def test_the_client_turns_every_bad_request_into_a_typed_error(server, group, angles, durations):
    host, port = server.address
    client = BridgeClient(
        BridgeConfig(host=host, port=port, call_timeout_s=1.0, reconnect_attempts=1, reconnect_delay_s=0.01), key=KEY
    )
    try:
        client.play(group, angles, durations)
    except HalError as error:  # from the controller: it names the device and says why
        assert error.device == client.config.device and str(error)
    except (ValueError, TypeError) as error:  # the client's own argument check, before anything is sent
        assert str(error)
    else:  # accepted: only a request for one of the controller's joint groups can be
        assert group in GROUP_SIZES, f"play({group!r}, {angles!r}, {durations!r}) was accepted"
    client.stop()  # any other exception fails the test, and the server still answers after each request
    client.release()  # the next example's client may take the lease
