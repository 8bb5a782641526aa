"""The SMA-DAQ serial protocol v1: checksum, frames, parsing (sma_core.daq.serial_protocol)."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.daq import serial_protocol as sp


def test_crc_is_ccitt_false():
    assert sp.crc16(b"123456789") == 0x29B1  # the published check value of CRC-16/CCITT-FALSE


def test_encode_decode_round_trip():
    line = sp.encode("S", 7, 1234, 100, -5, 0)
    assert line.endswith(b"\n") and line.count(b"*") == 1
    f = sp.decode(line)
    assert f == sp.Frame("S", ("7", "1234", "100", "-5", "0"))
    assert sp.decode(line.rstrip(b"\n") + b"\r\n") == f


def test_checksum_error_and_garbage_are_told_apart():
    line = sp.encode("C", 1, 2000, 2000, 1)
    crc = int(line[-5:-1], 16)
    bad = line[:-5] + b"%04X\n" % (crc ^ 1)
    with pytest.raises(sp.FrameError) as e:
        sp.decode(bad)
    assert e.value.kind == "checksum"
    flipped = line.replace(b"2000", b"2001", 1)  # a corrupted digit is still a number
    with pytest.raises(sp.FrameError) as e:
        sp.decode(flipped)
    assert e.value.kind == "checksum"
    for junk in (b"hello\n", b"S,1,2*12G4\n", b"s,1*0000\n", b"S,1 2*0000\n", b"x" * 300 + b"\n"):
        with pytest.raises(sp.FrameError) as e:
            sp.decode(junk)
        assert e.value.kind == "garbage", junk


def test_hello_and_sample_frames():
    h = sp.Hello(1, "dev", "1.2", 2000.0, ("pot", "load"), ("dac_a", "dac_b", "en"))
    assert sp.Hello.parse(sp.decode(h.encode())) == h
    other = sp.Hello.parse(sp.decode(sp.encode("HELLO", 2, "future", "stuff")))
    assert other.version == 2
    s = sp.SampleFrame(4294967295, 12, (1, 2), (3, 4, 1), 9, sp.STATUS_WATCHDOG)
    assert sp.SampleFrame.parse(sp.decode(s.encode()), 2, 3) == s
    with pytest.raises(sp.FrameError, match="has 9 fields, expected 10"):
        sp.SampleFrame.parse(sp.decode(s.encode()), 3, 3)
    with pytest.raises(sp.FrameError, match="not a decimal integer"):
        sp.SampleFrame.parse(sp.decode(sp.encode("S", 1, 2, "1.5", 4, 5, 6, 7, 8, 9)), 2, 3)
    assert sp.status_text(sp.STATUS_WATCHDOG | sp.STATUS_SAFE) == "watchdog|safe"
    assert sp.status_text(0) == "ok"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=120))
def test_random_bytes_never_pass_as_a_different_frame(data):
    """Whatever decodes is exactly what encode would produce for it: nothing corrupt passes."""
    try:
        f = sp.decode(data)
    except sp.FrameError as e:
        assert e.kind in ("checksum", "garbage")
        return
    assert sp.encode(f.kind, *f.fields).rstrip(b"\n") == data.rstrip(b"\n").rstrip(b"\r")


@settings(max_examples=300, deadline=None)
@given(fields=st.lists(st.integers(-2**31, 2**32), max_size=12), k=st.integers(0, 200),
       bit=st.integers(0, 7))
def test_any_single_bit_flip_is_caught(fields, k, bit):
    line = bytearray(sp.encode("S", *fields))
    k %= len(line) - 1  # not the newline
    line[k] ^= 1 << bit
    with pytest.raises(sp.FrameError):
        sp.decode(bytes(line))


def test_every_frame_of_the_documented_session_decodes_with_its_checksum():
    """docs/serial-protocol.md's example session: real checksums, and its TRIP codes
    are those the host computes for maps/serial.yaml at 45 degC, 2 degC hysteresis."""
    from pathlib import Path

    from sma_core.daq.channels import default_map_path, load_channel_map
    from sma_core.daq.trip import temperature_trips
    doc = Path(__file__).resolve().parents[2] / "docs" / "serial-protocol.md"
    lines = [ln.strip()[2:] for ln in doc.read_text().splitlines()
             if ln.startswith("    > ") or ln.startswith("    < ")]
    frames = [sp.decode(ln.encode() + b"\n") for ln in lines]
    assert len(frames) >= 14
    trips = {f.fields[0]: (int(f.fields[1]), int(f.fields[2])) for f in frames if f.kind == "TRIP"}
    cm = load_channel_map(default_map_path("serial"))
    expect = {cm.inputs[n].address: codes
              for n, codes in temperature_trips(cm.inputs, 45.0, 2.0).items()}
    assert trips == expect
