"""sma bench's run in its bag (sma_core.cli.bench.bag_to_record): the run starts at the sample
the command source started the profile at, and a bag that lacks that sample is refused."""

import numpy as np
import pytest

from sma_core.bag import write_bag
from sma_core.cli.bench import BenchError, bag_to_record
from sma_core.record import Record


def _bag(tmp_path, first_sequence: int, n: int = 600):
    """A recording that starts at sequence ``first_sequence``, u = its sequence number."""
    seq = np.arange(first_sequence, first_sequence + n)
    t = 0.002 * np.arange(n)
    rec = Record(t, {"u": seq * 1e-3, "theta": 0.1 * t, "T_a": 30 + t, "T_b": 31 + t,
                     "i_a": 0.4 + 0 * t, "i_b": 0.4 + 0 * t},
                 extra={"sequence": seq.astype(float), "safety": np.zeros(n)})
    return write_bag(rec, tmp_path / "bag", t0_ns=1_000_000_000)


def test_the_run_starts_at_the_command_sources_first_sample(tmp_path):
    bag = _bag(tmp_path, first_sequence=100)
    record, facts = bag_to_record(bag, 0.5, first=180)
    assert len(record) == 250 and record.t[0] == 0.0
    assert record["u"][0] == pytest.approx(0.180) and record["u"][-1] == pytest.approx(0.429)
    assert facts["recorded"] == 600


def test_a_bag_that_missed_the_start_is_refused(tmp_path):
    # The recorder matched the plant late: the drive was enabled from sequence 1, the bag
    # holds only the samples from 2416 on (seen under load before lockstep_readers).
    bag = _bag(tmp_path, first_sequence=2416)
    with pytest.raises(BenchError, match=r"lacks the run's first sample \(sequence 1; it holds "
                                         r"2416 to 3015\): the recorder missed the start"):
        bag_to_record(bag, 0.5, first=1)
