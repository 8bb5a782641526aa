"""Both back-ends against the real protocols: a pymodbus TCP server on 127.0.0.1 and a pty.

The device side is the hardware-in-the-loop bench (sma_core.daq.hil_bench), in
this process; nothing here is mocked below the socket or the pty.
"""

import dataclasses
import os
import threading
import time

import numpy as np
import pytest

from sma_core.daq import serial_protocol as sp
from sma_core.daq.backend import DeviceTimeout, DeviceUnavailable, ProtocolError, unwrap
from sma_core.daq.channels import default_map_path, load_channel_map
from sma_core.daq.device import Daq
from sma_core.daq.hil_bench import HilBench
from sma_core.daq.modbus_tcp import ModbusBackend, register_runs
from sma_core.daq.serial_line import SerialBackend, nearest_wrap


def modbus_map(port, **device):
    cm = load_channel_map(default_map_path("bench_modbus"))
    return dataclasses.replace(cm, device={**cm.device, "port": port, **device})


def serial_map(path, **device):
    cm = load_channel_map(default_map_path("bench_serial"))
    return dataclasses.replace(cm, device={**cm.device, "port": str(path), **device})


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    path = tmp_path_factory.mktemp("hil") / "ttySMA"
    with HilBench(load_channel_map(default_map_path("bench_modbus")),
                  load_channel_map(default_map_path("bench_serial")),
                  serial_path=str(path)) as b:
        yield b


def test_counters_unwrap():
    assert unwrap(None, 5, 16) == 5
    assert unwrap(65534, 1, 16) == 65537       # forward across the wrap
    assert unwrap(65537, 65535, 16) == 65535   # a small step back stays back
    assert nearest_wrap(10, 32, 2**32 + 5) == 2**32 + 10
    assert register_runs([3, 0, 1, 2, 20, 21, 30]) == [(0, 4), (20, 2), (30, 1)]
    assert register_runs([0, 3, 20], merge_gap=2) == [(0, 4), (20, 1)]


@pytest.mark.parametrize("kind", ["modbus", "serial"])
def test_reads_the_model_and_drives_its_currents(bench, kind):
    if kind == "modbus":
        cm, plant = modbus_map(bench.modbus.port), bench.modbus.plant
    else:
        cm, plant = serial_map(bench.serial.path), bench.serial.plant
    daq = Daq(cm)
    info = daq.open(200.0)
    try:
        assert info.has_device_clock and info.has_device_sequence
        assert plant.currents() == (0.0, 0.0)  # open leaves the outputs safe
        for _ in range(5):
            daq.read()
        m = daq.read()
        obs = plant.stepper.observe()
        # Readings are the model's plus the sensor noise, quantised by the channel map.
        assert m.theta == pytest.approx(obs["theta_meas"], abs=5e-4)
        assert m.temperature_a == pytest.approx(obs["T_a_meas"], abs=0.6)
        assert m.temperature_b == pytest.approx(obs["T_b_meas"], abs=0.6)
        assert m.torque == pytest.approx(obs["torque_meas"], abs=1e-4)
        assert abs(m.host_time - m.t_sample) < 0.5
        applied, _ = daq.apply(0.5, (0.45, 0.35))
        assert applied == pytest.approx((0.45, 0.35), abs=2.5e-4)
        deadline = time.monotonic() + 2.0
        while plant.currents() == (0.0, 0.0) and time.monotonic() < deadline:
            daq.read()
            daq.apply(0.5, (0.45, 0.35))
        assert plant.currents() == pytest.approx(applied, abs=1e-9)
        assert daq.safe()
        deadline = time.monotonic() + 2.0
        while plant.currents() != (0.0, 0.0) and time.monotonic() < deadline:
            time.sleep(0.005)
        assert plant.currents() == (0.0, 0.0)
        assert plant.safe_log and plant.safe_log[-1][1] == "host_safe"
    finally:
        daq.safe()
        daq.close()


def test_modbus_identity_and_connection_errors(bench):
    wrong = dataclasses.replace(modbus_map(bench.modbus.port),
                                device={**modbus_map(bench.modbus.port).device,
                                        "identity": {"register": 210, "expect": 0x6017}})
    with pytest.raises(ProtocolError, match=r"reads 0x6024, expected 0x6017") as e:
        ModbusBackend(wrong).open(100.0)
    assert e.value.kind == "identity"
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    with pytest.raises(DeviceUnavailable, match=f"127.0.0.1:{free}"):
        ModbusBackend(modbus_map(free)).open(100.0)


def test_modbus_exception_response_is_a_protocol_error(bench):
    b = ModbusBackend(modbus_map(bench.modbus.port))
    b.open(100.0)
    try:
        bench.modbus.exceptions(1)
        with pytest.raises(ProtocolError, match="exception response") as e:
            b.read()
        assert e.value.kind == "exception"
        b.read()  # the next one is fine
    finally:
        b.close()


def test_serial_missing_device_and_fields(bench, tmp_path):
    with pytest.raises(DeviceUnavailable, match="cannot open"):
        SerialBackend(serial_map(tmp_path / "absent")).open(100.0)
    cm = serial_map(bench.serial.path)
    theta = dataclasses.replace(cm.inputs["theta"], address="encoder")
    bad = dataclasses.replace(cm, inputs={**cm.inputs, "theta": theta})
    with pytest.raises(ProtocolError, match=r"no input field for theta \(field 'encoder'\); "
                                            r"its inputs: pot, load, tc_a, tc_b") as e:
        SerialBackend(bad).open(100.0)
    assert e.value.kind == "identity"
    # The refused session left the device usable.
    b = SerialBackend(cm)
    b.open(100.0)
    b.read()
    b.close()


def _fake_device(master, reply):
    """Answer every line on a pty master with reply(line) (a device of another kind)."""
    buf = b""
    while True:
        try:
            data = os.read(master, 1024)
        except OSError:
            return
        if not data:
            return
        buf += data
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            out = reply(line + b"\n")
            if out:
                try:
                    os.write(master, out)
                except OSError:
                    return


@pytest.mark.parametrize("reply, match, kind", [
    (lambda line: sp.encode("ERR", "VERSION", "device-speaks-2") if line.startswith(b"HELLO") else
     sp.encode("OK", sp.decode(line).kind), "refused HELLO: VERSION", "version"),
    (lambda line: sp.encode("HELLO", 2, "future", "x") if line.startswith(b"HELLO") else
     sp.encode("OK", sp.decode(line).kind), "protocol version 2; this driver speaks 1", "version"),
])
def test_serial_version_handshake(tmp_path, reply, match, kind):
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    t = threading.Thread(target=_fake_device, args=(master, reply), daemon=True)
    t.start()
    try:
        cm = serial_map(os.ttyname(slave))
        with pytest.raises(ProtocolError, match=match) as e:
            SerialBackend(cm, handshake_timeout=0.5).open(100.0)
        assert e.value.kind == kind
    finally:
        os.close(slave)  # the fake device's read gets EIO and it returns
        t.join(timeout=5.0)
        os.close(master)
    assert not t.is_alive()


def test_serial_silent_device_times_out(tmp_path):
    import tty
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with pytest.raises(DeviceTimeout, match="no answer to HELLO"):
            SerialBackend(serial_map(os.ttyname(slave)), handshake_timeout=0.2).open(100.0)
    finally:
        os.close(slave)
        os.close(master)


def test_thermistor_table_and_device_clock_end_to_end(tmp_path):
    """serial.yaml: NTC tables for the temperatures and the device's own clock (mapped to
    the host's by the minimum-delay estimate), over the real pty protocol."""
    cm = load_channel_map(default_map_path("serial"))
    cm = dataclasses.replace(cm, device={**cm.device, "port": str(tmp_path / "tty")})
    assert cm.device["clock"] == "device"
    with HilBench(serial_map=cm, serial_path=str(tmp_path / "tty")) as bench:
        daq = Daq(cm)
        daq.open(200.0)
        try:
            ms = [daq.read() for _ in range(100)]
            obs = bench.serial.plant.stepper.observe()
            m = ms[-1]
            # Through the NTC divider code and back: the table's interpolation and the
            # 16-bit code (0.004 degC at 40 degC) plus the 0.1 degC sensor noise.
            assert m.temperature_a == pytest.approx(obs["T_a_meas"], abs=0.6)
            assert m.temperature_b == pytest.approx(obs["T_b_meas"], abs=0.6)
            raw = m.raw["temperature_a"]
            ch = cm.inputs["temperature_a"]
            assert ch.calibration.raw[0] < raw < ch.calibration.raw[-1]
            # Device clock mapped onto the host's: instants increase at the device period
            # and are never after the arrival.
            t = np.array([x.t_sample for x in ms])
            assert np.all(np.diff(t) > 0)
            assert np.median(np.diff(t)) == pytest.approx(1 / 200.0, rel=0.05)
            assert all(x.t_sample <= x.host_time + 1e-6 for x in ms)
        finally:
            daq.safe()
            daq.close()
