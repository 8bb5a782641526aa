"""The driver contract in the core (issue 13 item 1): names, the Sample's field map, and the
one samples -> Record conversion, its rules tested here once (the bag reader, the bench and
the in-process bench all go through it)."""

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from sma_core import contract
from sma_core.contract import CHANNEL_FIELDS, FIELDS, Sample, samples_to_record
from sma_core.record import RecordError, RecordWarning

MSG = Path(__file__).resolve().parents[2] / "sma_msgs" / "msg" / "Sample.msg"
PERIOD_NS = 2_000_000


def _msg_fields():
    """Field names of sma_msgs/Sample after its header, read from the .msg file itself."""
    names = []
    for line in MSG.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line:
            continue
        typ, name = line.split()[:2]
        if typ != "std_msgs/Header":
            names.append(name)
    return tuple(names)


def test_the_field_map_names_the_message_fields_and_the_spec_channels():
    assert FIELDS == _msg_fields()
    assert set(CHANNEL_FIELDS.values()) <= set(FIELDS)
    assert set(CHANNEL_FIELDS) == {"u", "i_a", "i_b", "theta", "torque", "T_a", "T_b"}
    s = Sample(5, 1, 0.1, 0.2, 30.0, 31.0, 0.5, 0.3, 1.0, 1.5, 0)
    assert s["T_a"] == s.temperature_a == 30.0 and s["i_b"] == 0.3 and s["sequence"] == 1
    cut = s.cut()
    assert cut.current_a == cut.current_b == 0.0 and np.isnan(cut.u) and cut.safety == 8


def test_topics_are_relative_but_diagnostics_and_clock():
    topics = [v for k, v in vars(contract.names).items() if k.endswith("_TOPIC")]
    topics += list(contract.WIRE_TEMPERATURE_TOPICS)
    absolute = {t for t in topics if t.startswith("/")}
    assert absolute == {"/diagnostics", "/clock"}
    assert contract.under_namespace("sma/sample", "/left") == "/left/sma/sample"
    assert contract.under_namespace("sma/sample") == "/sma/sample"
    assert contract.under_namespace("/diagnostics", "/left") == "/diagnostics"
    assert set(topics) <= set(contract.TOPIC_TYPES)


def _columns(n, **changes):
    k = np.arange(n)
    cols = {"stamp_ns": 10**12 + k * PERIOD_NS, "sequence": k.copy(), "theta": 1e-3 * k,
            "torque": np.full(n, np.nan), "temperature_a": np.full(n, 40.0),
            "temperature_b": np.full(n, 41.0), "current_a": np.full(n, 0.5),
            "current_b": np.full(n, 0.3), "u": np.full(n, 1.0), "u_requested": np.full(n, 1.0),
            "safety": np.zeros(n, dtype=np.uint8)}
    cols.update(changes)
    return cols


def test_a_clean_run_is_one_segment_from_t_0():
    rec = samples_to_record(_columns(50), source="s")
    assert rec.t[0] == 0 and rec.t[-1] == pytest.approx(49 * 2e-3)
    assert rec.meta["t0_ns"] == 10**12 and rec.meta["lost_samples"] == 0
    assert "torque" not in rec.channel_names and rec.meta["absent_channels"] == ["torque"]
    assert set(rec.extra) == {"sequence", "u_requested", "safety"}
    assert len(rec.segments) == 1


def test_stamps_must_rise_except_at_a_restart():
    stamps = 10**12 + np.arange(20) * PERIOD_NS
    stamps[7] = stamps[6]
    with pytest.raises(RecordError) as err:
        samples_to_record(_columns(20, stamp_ns=stamps), source="s")
    assert err.value.index == 7 and err.value.column == "t" and "repeats" in str(err.value)
    # a sim-time driver restarted: sequence and stamps both start again
    k = np.r_[np.arange(10), np.arange(10)]
    rec = samples_to_record(_columns(20, stamp_ns=k * PERIOD_NS, sequence=k), source="s",
                            on_gap="split")
    assert [s.start for s in rec.segments] == [0, 10]


def test_a_channel_nan_in_some_samples_is_an_error_naming_the_sample():
    theta = 1e-3 * np.arange(30)
    theta[12] = np.nan
    with pytest.raises(RecordError) as err:
        samples_to_record(_columns(30, theta=theta), source="s")
    assert err.value.index == 12 and err.value.column == "theta"


def test_a_cut_drive_leaves_the_currents_as_input_and_u_as_u_applied():
    u, safety = np.full(30, 1.0), np.zeros(30, dtype=np.uint8)
    u[5:9], safety[5:9] = np.nan, 1
    rec = samples_to_record(_columns(30, u=u, safety=safety), source="s")
    assert "u" not in rec.channel_names and {"i_a", "i_b"} <= set(rec.channel_names)
    np.testing.assert_array_equal(np.isnan(rec["u_applied"]), np.isnan(u))
    assert "drive was cut" in rec.meta["notes"][0]
    # NaN u with the drive enabled is not a cut: an error
    safety[6] = 0
    with pytest.raises(RecordError) as err:
        samples_to_record(_columns(30, u=u, safety=safety), source="s")
    assert err.value.column == "u" and err.value.index == 5


def test_duplicated_and_reordered_samples_are_errors():
    seq = np.arange(20)
    seq[8] = 7
    with pytest.raises(RecordError, match="duplicated or reordered"):
        samples_to_record(_columns(20, sequence=seq), source="s")


def test_lost_samples_are_counted_and_a_late_matched_restart_is_a_new_segment():
    seq = np.r_[np.arange(30), np.arange(5, 15)]    # restarted, matched 5 samples late
    seq[20:30] += 3                                   # and 3 lost before the restart
    stamps = 10**12 + np.r_[np.arange(30), np.arange(31, 41)] * PERIOD_NS
    with pytest.warns(RecordWarning, match="8 sample"):
        rec = samples_to_record(_columns(40, sequence=seq, stamp_ns=stamps), source="s")
    assert rec.meta["lost_samples"] == 8 and [s.start for s in rec.segments] == [0, 30]
    assert rec.segments[1].note == "driver restart"


def test_a_gap_is_refused_or_splits_the_run():
    stamps = 10**12 + np.r_[np.arange(20), np.arange(40, 60)] * PERIOD_NS
    seq = np.r_[np.arange(20), np.arange(40, 60)]
    cols = _columns(40, stamp_ns=stamps, sequence=seq)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecordWarning)
        with pytest.raises(RecordError, match="gap of 0.042 s") as err:
            samples_to_record(cols, source="s")
        assert err.value.index == 20
        rec = samples_to_record(cols, source="s", on_gap="split")
    assert [s.start for s in rec.segments] == [0, 20]
    assert re.search("after a gap", rec.segments[1].note)
    assert rec.meta["lost_samples"] == 20
