"""Channel maps: loading, precise errors, calibrations, round trips (sma_core.daq.channels)."""

import math
import textwrap

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from sma_core.daq.channels import (
    ChannelMapError,
    Linear,
    Table,
    channel_map_from_mapping,
    default_map_path,
    dump_channel_map,
    load_channel_map,
)

SHIPPED = ("adam6024", "bench_modbus", "serial", "bench_serial")

GOOD = textwrap.dedent("""\
    version: 1
    device:
      backend: modbus
      host: 127.0.0.1
      port: 5020
    inputs:
      theta:
        register: 0
        calibration: {gain: 1.0e-4, offset: -3.0}
        limits: [-3.0, 3.0]
      temperature_a:
        register: 2
        calibration:
          table: [[0, -20.0], [30000, 50.0], [65535, 200.0]]
      temperature_b:
        register: 3
        calibration: {gain: 0.005, offset: -50.0}
    outputs:
      current_a: {register: 10, calibration: {gain: 2.5e-4, offset: 0.0}, raw_range: [0, 4095],
                  limits: [0.0, 0.8]}
      current_b: {register: 11, calibration: {gain: 2.5e-4, offset: 0.0}, raw_range: [0, 4095],
                  limits: [0.0, 0.8]}
      enable: {coil: 16}
    """)


def write(tmp_path, text, name="map.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_maps_load_and_have_safe_codes_of_zero_current(name):
    cmap = load_channel_map(default_map_path(name))
    assert cmap.drive == "currents"
    for out in ("current_a", "current_b"):
        ch = cmap.outputs[out]
        assert ch.to_si(ch.safe_code()) == pytest.approx(0.0, abs=1e-9)
    assert cmap.enable is not None and cmap.enable.code(False) == 0


def test_good_map_values(tmp_path):
    cmap = load_channel_map(write(tmp_path, GOOD))
    th = cmap.inputs["theta"]
    assert th.to_si(30000) == pytest.approx(1e-4 * 30000 - 3.0)
    ta = cmap.inputs["temperature_a"]
    assert ta.to_si(15000) == pytest.approx(-20.0 + 70.0 * 0.5)
    assert math.isnan(ta.to_si(-1)) and ta.fault(-1, ta.to_si(-1)) is not None
    assert th.fault(65535, th.to_si(65535)) is not None  # 3.55 rad over the limit
    ca = cmap.outputs["current_a"]
    assert ca.to_raw(0.5) == 2000
    assert ca.to_raw(5.0) == ca.to_raw(0.8) == 3200  # clipped to the SI limit
    with pytest.raises(ValueError, match="not a finite"):
        ca.to_raw(math.nan)


@pytest.mark.parametrize("edit, message", [
    (("version: 1", "version: 2"), r"map.yaml:1: version: must be 1"),
    (("backend: modbus", "backend: can"), r"map.yaml:3: device.backend: must be one of modbus, serial"),
    (("gain: 1.0e-4", "gain: abc"), r"map.yaml:9: inputs.theta.calibration.gain: must be a finite number, got 'abc'"),
    (("gain: 1.0e-4", "gain: 0"), r"inputs.theta.calibration.gain: must be a non-zero"),
    (("limits: [-3.0, 3.0]", "limits: [3.0, -3.0]"), r"map.yaml:10: inputs.theta.limits: low must be below high"),
    (("[30000, 50.0]", "[70000, 50.0]"), r"inputs.temperature_a.calibration.table: raw codes must strictly increase"),
    (("[30000, 50.0]", "[30000, 250.0]"), r"SI values must be strictly monotonic"),
    (("  temperature_b:\n", "  temp_b:\n"), r"map.yaml:\d+: inputs.temp_b: unknown key 'temp_b'"),
    (("  enable: {coil: 16}\n", ""), None),
    (("port: 5020", "port: 99999"), r"map.yaml:5: device.port: must be an integer in \[1, 65535\], got 99999"),
    (("register: 11", "register: 10"), r"outputs current_a and current_b both use register 10"),
])
def test_errors_name_file_line_and_key(tmp_path, edit, message):
    text = GOOD.replace(*edit)
    assert text != GOOD
    if message is None:
        load_channel_map(write(tmp_path, text))  # enable is optional with two current outputs
        return
    with pytest.raises(ChannelMapError, match=message):
        load_channel_map(write(tmp_path, text))


def test_missing_required_input_and_differential_needs_enable(tmp_path):
    no_temp = GOOD.replace("  temperature_b:\n    register: 3\n"
                           "    calibration: {gain: 0.005, offset: -50.0}\n", "")
    assert no_temp != GOOD
    with pytest.raises(ChannelMapError, match=r"inputs: needs temperature_b"):
        load_channel_map(write(tmp_path, no_temp))
    diff = GOOD.split("outputs:")[0] + textwrap.dedent("""\
        outputs:
          u: {register: 10, calibration: {gain: 0.002, offset: -4.0}, raw_range: [0, 4000]}
        """)
    with pytest.raises(ChannelMapError, match="only the enable line cuts both currents"):
        load_channel_map(write(tmp_path, diff))
    cmap = load_channel_map(write(tmp_path, diff.rstrip() + "\n  enable: {coil: 16}\n"))
    assert cmap.drive == "differential"
    assert cmap.outputs["u"].safe_code() == 2000


def test_an_offset_current_output_cannot_be_the_safe_state(tmp_path):
    text = GOOD.replace("current_a: {register: 10, calibration: {gain: 2.5e-4, offset: 0.0}, "
                        "raw_range: [0, 4095]",
                        "current_a: {register: 10, calibration: {gain: 2.5e-4, offset: 0.1}, "
                        "raw_range: [0, 4095]")
    with pytest.raises(ChannelMapError, match="the safe state would not be off"):
        load_channel_map(write(tmp_path, text))


def test_yaml_syntax_and_empty_and_missing_file(tmp_path):
    with pytest.raises(ChannelMapError, match="not valid YAML"):
        load_channel_map(write(tmp_path, "version: [1\n"))
    with pytest.raises(ChannelMapError, match="the file is empty"):
        load_channel_map(write(tmp_path, ""))
    with pytest.raises(ChannelMapError, match="cannot read channel map"):
        load_channel_map(tmp_path / "nope.yaml")
    with pytest.raises(ChannelMapError, match="appears twice"):
        load_channel_map(write(tmp_path, GOOD.replace("  port: 5020\n", "  port: 5020\n  port: 5021\n")))


def test_serial_map_rules(tmp_path):
    text = GOOD.replace("backend: modbus", "backend: serial").replace("host: 127.0.0.1", "port: /dev/x")
    text = text.replace("  port: 5020\n", "")
    with pytest.raises(ChannelMapError, match=r"map.yaml:7: inputs.theta.register: unknown key "
                                              r"'register'; allowed: field,"):
        load_channel_map(write(tmp_path, text))
    fields = text
    for k, f in (("register: 0", "field: pot"), ("register: 2", "field: ta"), ("register: 3", "field: tb"),
                 ("register: 10", "field: da"), ("register: 11", "field: db"), ("coil: 16", "field: en")):
        fields = fields.replace(k, f)
    cmap = load_channel_map(write(tmp_path, fields))
    assert cmap.inputs["theta"].address == "pot"
    with pytest.raises(ChannelMapError, match="frame field name"):
        load_channel_map(write(tmp_path, fields.replace("field: pot", "field: 'p,t'")))


def test_dump_round_trip_and_atomic_write(tmp_path):
    cmap = load_channel_map(write(tmp_path, GOOD))
    out = tmp_path / "out.yaml"
    dump_channel_map(cmap, out)
    again = load_channel_map(out)
    assert again.to_yaml() == cmap.to_yaml()
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


@settings(max_examples=200, deadline=None)
@given(gain=st.floats(1e-6, 1e3) | st.floats(-1e3, -1e-6), offset=st.floats(-1e4, 1e4),
       raw=st.integers(0, 65535))
def test_linear_inverse(gain, offset, raw):
    cal = Linear(gain, offset)
    assert cal.raw_of(cal.si_of(raw)) == pytest.approx(raw, abs=1e-6 * max(1, abs(offset / gain)))
    assert cal.si_of(raw) == pytest.approx(float(cal.to_si(raw)))


@settings(max_examples=200, deadline=None)
@given(points=st.lists(st.tuples(st.integers(0, 65535), st.floats(-100, 300)), min_size=2,
                       max_size=12, unique_by=lambda p: p[0]),
       x=st.floats(0, 65535))
def test_table_scalar_matches_arrays_and_inverts(points, x):
    points = sorted(points)
    raw = [p[0] for p in points]
    si = np.sort([p[1] for p in points])
    if np.any(np.diff(si) <= 1e-6):
        return
    cal = Table(tuple(map(float, raw)), tuple(si))
    a, b = cal.si_of(x), float(cal.to_si(x))
    assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b)
    if raw[0] <= x <= raw[-1]:
        assert cal.raw_of(a) == pytest.approx(x, abs=1e-6 * 65535)
    else:
        assert math.isnan(a)


def test_channel_map_from_mapping_accepts_plain_dicts():
    data = yaml.safe_load(GOOD)
    cmap = channel_map_from_mapping(data, "inline")
    assert cmap.source == "inline" and set(cmap.inputs) == {"theta", "temperature_a", "temperature_b"}
    data["inputs"]["theta"]["stuck_after"] = -1
    with pytest.raises(ChannelMapError, match=r"inline: inputs.theta.stuck_after: must be an integer"):
        channel_map_from_mapping(data, "inline")


def test_trip_register_only_on_modbus_wire_temperatures_and_round_trips(tmp_path):
    text = GOOD.replace("    calibration: {gain: 0.005, offset: -50.0}\n",
                        "    calibration: {gain: 0.005, offset: -50.0}\n    trip_register: 40\n")
    cmap = load_channel_map(write(tmp_path, text))
    assert cmap.inputs["temperature_b"].trip_register == 40
    assert cmap.inputs["temperature_a"].trip_register is None
    out = tmp_path / "out.yaml"
    dump_channel_map(cmap, out)
    assert load_channel_map(out).inputs["temperature_b"].trip_register == 40
    on_theta = GOOD.replace("    limits: [-3.0, 3.0]\n", "    limits: [-3.0, 3.0]\n    trip_register: 40\n")
    with pytest.raises(ChannelMapError, match=r"map.yaml:11: inputs.theta.trip_register: a trip "
                                              r"register is for the wire temperatures, not theta"):
        load_channel_map(write(tmp_path, on_theta))
    with pytest.raises(ChannelMapError, match=r"trip_register: must be an integer in \[0, 65534\]"):
        load_channel_map(write(tmp_path, text.replace("trip_register: 40", "trip_register: 65535")))
    serial = load_channel_map(default_map_path("bench_serial")).to_yaml()
    serial["inputs"]["temperature_a"]["trip_register"] = 40
    with pytest.raises(ChannelMapError, match="only Modbus inputs name a trip register"):
        channel_map_from_mapping(serial)
