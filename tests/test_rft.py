"""Robotous RFT over CAN: the decoder, and the driver against a fake sensor on python-can's virtual bus."""

from __future__ import annotations

import time
import uuid

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal.errors import DeviceFault, DeviceTimeout, HalError
from hal.nextage.fake_rft import FakeRftSensor
from hal.nextage.rft import (
    CMD_BIAS,
    CMD_SET_RATE,
    CMD_START,
    CMD_STOP,
    RftConfig,
    RftDivisors,
    RftForceTorqueSensor,
    RftFrameError,
    decode_rft_field,
)

# Fx 1.5 N, Fy -2.5 N, Fz 100 N, Tx 0.5 N m, Ty -1 N m, Tz 0.0005 N m at /50 and /2000
KNOWN_FIRST = bytes([0x0B, 0x00, 0x4B, 0xFF, 0x83, 0x13, 0x88, 0x03])
KNOWN_SECOND = bytes([0xE8, 0xF8, 0x30, 0x00, 0x01, 0x00, 0x00, 0x00])
FORCE_N, TORQUE_NM = (1.5, -2.5, 100.0), (0.5, -1.0, 0.0005)


def test_decode_known_field():
    force_n, torque_nm, overload = decode_rft_field(KNOWN_FIRST, KNOWN_SECOND)
    np.testing.assert_allclose(force_n, FORCE_N)
    np.testing.assert_allclose(torque_nm, TORQUE_NM)
    assert overload == 0


def test_decode_extremes_overload_and_other_divisors():
    first = bytes([0x0A, 0x80, 0x00, 0x7F, 0xFF, 0xFF, 0xFF, 0x80])  # -32768, 32767, -1, Tx high byte 0x80
    second = bytes([0x00, 0x00, 0x00, 0x00, 0x00, 0x05, 0xAA, 0xBB])  # Tx -32768, 0, 0, overload 0x05
    force_n, torque_nm, overload = decode_rft_field(first, second)
    np.testing.assert_allclose(force_n, [-655.36, 655.34, -0.02])
    np.testing.assert_allclose(torque_nm, [-16.384, 0.0, 0.0])
    assert overload == 0x05
    force_n, torque_nm, _ = decode_rft_field(
        bytearray(KNOWN_FIRST), memoryview(KNOWN_SECOND), RftDivisors(force=1000.0, torque=100000.0)
    )
    np.testing.assert_allclose(force_n, np.array(FORCE_N) * 50 / 1000)
    np.testing.assert_allclose(torque_nm, np.array(TORQUE_NM) * 2000 / 100000)


@pytest.mark.parametrize(
    "first, second, words",
    [
        (KNOWN_FIRST[:7], KNOWN_SECOND, "first frame holds 7 bytes"),
        (KNOWN_FIRST, KNOWN_SECOND + b"\x00", "second frame holds 9 bytes"),
        (bytes([0x11]) + KNOWN_FIRST[1:], KNOWN_SECOND, "0x11, not a data answer"),
        ("not bytes", KNOWN_SECOND, "must be bytes"),
        (8, KNOWN_SECOND, "must be bytes"),  # bytes(8) would silently be eight zeros
    ],
)
def test_decode_rejects_bad_frames(first, second, words):
    with pytest.raises(RftFrameError, match=words) as raised:
        decode_rft_field(first, second)
    assert isinstance(raised.value, DeviceFault)


def test_bad_divisors_are_value_errors():
    with pytest.raises(ValueError):
        RftDivisors(force=0.0)
    with pytest.raises(ValueError):
        decode_rft_field(KNOWN_FIRST, KNOWN_SECOND, (50.0, 2000.0))


@settings(max_examples=200, deadline=None)
@given(
    st.one_of(st.binary(max_size=12), st.integers(), st.none(), st.text(max_size=4)),
    st.one_of(st.binary(max_size=12), st.integers(), st.none(), st.lists(st.integers(0, 255), max_size=8)),
)
def test_decoder_fuzz_gives_a_value_or_a_typed_error(first, second):
    try:
        force_n, torque_nm, overload = decode_rft_field(first, second)
    except RftFrameError:
        return
    assert force_n.shape == (3,) and torque_nm.shape == (3,) and 0 <= overload <= 255
    assert np.all(np.abs(force_n) <= 655.36) and np.all(np.abs(torque_nm) <= 16.384)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=8, max_size=8), st.binary(min_size=8, max_size=8))
def test_decoder_fuzz_on_eight_byte_frames(first, second):
    try:
        decode_rft_field(first, second)
    except RftFrameError as error:
        assert first[0] not in (0x0A, 0x0B) and "byte 0" in str(error)


# ---- the driver on the virtual bus -----------------------------------------------------------------


def constant(force_n=FORCE_N, torque_nm=TORQUE_NM):
    return lambda t_s: (force_n, torque_nm)


def linked(t_s):
    """Every axis a function of one ramp: two halves of different samples do not fit together."""
    a = round((t_s * 1000.0) % 400.0 - 200.0, 2)
    return (a, -a / 2, a / 4), (a / 100, -a / 200, a / 400)


def fits_together(wrench) -> bool:
    a = wrench.force_n[0]
    values = np.concatenate([wrench.force_n, wrench.torque_nm])
    return bool(np.all(np.abs(values - [a, -a / 2, a / 4, a / 100, -a / 200, a / 400]) <= 0.021))


@pytest.fixture
def rig():
    """(make, fakes, sensors): make(wrench_fn, **config) -> (fake, sensor), each test on its own channel."""
    made = []

    def make(wrench_fn=constant(), rate_hz=1000.0, connect=True, fake_kwargs=None, **config):
        channel = f"rft-test-{uuid.uuid4().hex}"
        fake = FakeRftSensor(channel, wrench_fn=wrench_fn, rate_hz=rate_hz, **(fake_kwargs or {}))
        sensor = RftForceTorqueSensor(RftConfig(interface="virtual", channel=channel, bitrate=None, **config))
        made.append((fake, sensor))
        if connect:
            sensor.connect()
        return fake, sensor

    yield make
    for fake, sensor in made:
        sensor.disconnect()
        fake.close()


def test_round_trip_through_the_driver(rig, wait_until):
    fake, sensor = rig()
    wrench = sensor.read(0.2)
    np.testing.assert_allclose(wrench.force_n, FORCE_N, atol=1e-9)
    np.testing.assert_allclose(wrench.torque_nm, TORQUE_NM, atol=1e-9)
    assert abs(wrench.stamp_s - time.monotonic()) < sensor.config.frame_timeout_s + 0.01
    assert wait_until(lambda: sensor.stats().samples >= 50)
    later = sensor.read(0.2)
    assert later.stamp_s > wrench.stamp_s
    once = sensor.read_once(0.2)
    np.testing.assert_allclose(once.force_n, FORCE_N)
    stats = sensor.stats()
    assert stats.dropped_halves == 0 and stats.malformed_frames == 0
    assert fake.commands[0] == (CMD_START, 0)


def test_streamed_samples_keep_their_order_and_values(rig, wait_until):
    fake, sensor = rig(linked, rate_hz=2000.0)
    # a count, not a rate (benchmarks/rft.py measures the rate): a busy machine just takes longer
    assert wait_until(lambda: sensor.stats().samples >= 400, timeout_s=5.0)
    samples = sensor.drain()
    assert len(samples) >= 400
    assert [s.sequence for s in samples] == list(range(samples[0].sequence, samples[0].sequence + len(samples)))
    assert all(fits_together(s.wrench) for s in samples)
    stamps = [s.wrench.stamp_s for s in samples]
    assert all(b >= a for a, b in zip(stamps, stamps[1:]))


def test_software_bias_zeroes_the_current_load(rig, wait_until):
    fake, sensor = rig()
    sensor.set_bias()
    wrench = sensor.read(0.2)
    np.testing.assert_allclose(wrench.force_n, 0.0, atol=1e-9)
    np.testing.assert_allclose(wrench.torque_nm, 0.0, atol=1e-9)
    fake.wrench_fn = constant((2.5, -2.5, 101.0), TORQUE_NM)  # a load appears
    assert wait_until(lambda: sensor.read(0.2).force_n[2] > 0.5)
    np.testing.assert_allclose(sensor.read(0.2).force_n, [1.0, 0.0, 1.0], atol=1e-9)
    sensor.clear_bias()
    np.testing.assert_allclose(sensor.read(0.2).force_n, [2.5, -2.5, 101.0], atol=1e-9)


def test_sensor_side_bias_sends_0x11(rig, wait_until):
    fake, sensor = rig(sensor_bias=True, software_bias=False)
    sensor.set_bias()
    assert wait_until(lambda: (CMD_BIAS, 1) in fake.commands)
    np.testing.assert_allclose(sensor.read(0.2).force_n, 0.0, atol=1e-9)
    sensor.clear_bias()
    assert wait_until(lambda: (CMD_BIAS, 0) in fake.commands)
    assert wait_until(lambda: abs(sensor.read(0.2).force_n[2] - 100.0) < 1e-9)


def test_overload_flag(rig, wait_until):
    fake, sensor = rig(constant((0.0, 0.0, 400.0), (0.0, 0.0, 0.0)), fake_kwargs={"rated_force_n": 300.0})
    sample = sensor.read_sample(0.2)
    assert sample.overload == 0b100 and sensor.overloaded
    fake.wrench_fn = constant((0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    assert wait_until(lambda: not sensor.overloaded)
    assert sensor.stats().overloaded_samples > 0


def test_silence_is_a_timeout_within_the_timeout(rig):
    fake, sensor = rig(frame_timeout_s=0.03)
    sensor.read(0.2)
    fake.go_silent()
    time.sleep(0.05)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="silent") as raised:
        sensor.read(0.1)
    assert 0.09 <= time.monotonic() - t0 < 0.2
    assert raised.value.device == "wrist_ft"
    fake.resume()
    sensor.read(0.2)  # back as soon as frames come again


def test_no_sensor_on_the_bus_fails_connect_with_a_timeout(rig):
    fake, sensor = rig(connect=False, connect_timeout_s=0.1)
    fake.go_silent()
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="connect"):
        sensor.connect()
    assert time.monotonic() - t0 < 0.3
    with pytest.raises(DeviceFault, match="not connected"):
        sensor.read(0.1)


def test_unknown_interface_is_a_device_fault():
    sensor = RftForceTorqueSensor(RftConfig(interface="no-such-interface", channel="x", bitrate=None))
    with pytest.raises(DeviceFault, match="cannot open CAN bus"):
        sensor.connect()


@pytest.mark.parametrize(
    "kind, dropped, malformed",
    [
        ("lone_first", 1, 0),
        ("lone_second", 1, 0),
        ("swapped", 2, 0),
        ("short", 1, 1),
        ("bad_echo", 1, 1),
        ("foreign_id", 0, 1),
    ],
)
def test_broken_pairs_are_dropped_and_counted_never_mispaired(rig, kind, dropped, malformed, wait_until):
    fake, sensor = rig(linked)
    sensor.drain()
    fake.inject(kind)
    assert wait_until(lambda: fake.pending_injections() == 0)
    time.sleep(0.02)
    stats = sensor.stats()
    assert (stats.dropped_halves, stats.malformed_frames) == (dropped, malformed)
    samples = sensor.drain()
    assert samples and all(fits_together(s.wrench) for s in samples)
    sensor.read(0.1)  # a single bad frame does not fault the sensor


def test_persistent_malformed_frames_are_a_device_fault(rig, wait_until):
    fake, sensor = rig(malformed_limit=20)
    fake.inject("short", 300)  # 0.3 s of broken frames at 1 kHz
    time.sleep(0.06)
    with pytest.raises(DeviceFault, match="malformed") as raised:
        sensor.read(0.1)
    assert "8" in raised.value.message
    assert wait_until(lambda: fake.pending_injections() == 0)
    time.sleep(0.02)
    sensor.read(0.1)  # good frames again: the fault clears


def test_bus_error_is_a_typed_error():
    channel = f"rft-test-{uuid.uuid4().hex}"
    fake = FakeRftSensor(channel, wrench_fn=constant())
    bus = can.Bus(interface="virtual", channel=channel)
    sensor = RftForceTorqueSensor(RftConfig(interface="virtual", channel=channel, bitrate=None), bus=bus)
    try:
        sensor.connect()
        sensor.read(0.1)
        bus.shutdown()  # the interface goes away under the driver
        with pytest.raises(DeviceFault, match="CAN bus error"):
            for _ in range(20):
                sensor.read(0.1)
                time.sleep(0.01)
        with pytest.raises(HalError):
            sensor.set_bias()
    finally:
        sensor.disconnect()
        fake.close()


def test_disconnect_stops_streaming_and_joins_the_reader(rig, wait_until):
    fake, sensor = rig()
    assert fake.streaming
    thread = sensor._thread
    sensor.disconnect()
    assert wait_until(lambda: not fake.streaming)
    assert fake.commands[-1] == (CMD_STOP, 0)  # seen: streaming went off
    assert not thread.is_alive()
    sensor.disconnect()  # twice is fine
    sent = fake.samples_sent
    time.sleep(0.03)
    assert fake.samples_sent == sent


def test_output_rate_is_set_at_connect(rig):
    fake, sensor = rig(rate_hz=100.0, output_rate_hz=500)
    assert (CMD_SET_RATE, 7) in fake.commands and fake.rate_hz == 500.0
    before = sensor.stats().samples
    time.sleep(0.2)
    assert 60 <= sensor.stats().samples - before <= 140


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="first_id"):
        RftConfig(first_id=0x800)
    with pytest.raises(ValueError, match="output_rate_hz"):
        RftConfig(output_rate_hz=123)
    with pytest.raises(ValueError, match="frame_timeout_s"):
        RftConfig(frame_timeout_s=0)
    assert RftConfig(interface=None, channel=None, bitrate=None).bus_kwargs() == {}
    assert RftConfig(bus_options=(("fd", False),)).bus_kwargs() == {
        "interface": "socketcan",
        "channel": "can0",
        "bitrate": 1_000_000,
        "fd": False,
    }
