"""The recorder writes a /sma/sample delivered twice once (docs/records.md).

A transient-local subscription made again (the recorder re-subscribes when the
publishers' QoS changes) gets the driver's history once more: those samples are
byte-identical to ones already written. No DDS here: the recorder's bag writer
is fed the raw CDR bytes of a real bag.
"""

import logging

import numpy as np
from rosbags.highlevel import AnyReader
from sma_core.bag import read_bag
from sma_core.bag import SAMPLE_TOPIC
from sma_core.bag import SAMPLE_TYPE
from sma_core.bag import suite_typestore
from sma_core.bag import write_bag
from sma_core.identify.synthetic import simulated_record
from sma_core.model import Model
from sma_core.recording import Recording
import yaml


def raw_samples(bag):
    with AnyReader([bag], default_typestore=suite_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == SAMPLE_TOPIC]
        return [(t, bytes(raw)) for _, t, raw in reader.messages(connections=conns)]


def test_samples_delivered_again_are_written_once_and_counted(tmp_path):
    src = write_bag(simulated_record(Model(), duration=2.0, seed=3), tmp_path / 'src')
    msgs = raw_samples(src)
    rec = Recording(tmp_path / 'bag', {SAMPLE_TOPIC: SAMPLE_TYPE}, {}, storage='mcap',
                     chunk_seconds=1.0, queue_size=100000, logger=logging.getLogger('test'),
                     custom_data={})
    # The first 600, then a re-subscription re-delivers the last 400 of them, then the rest.
    order = msgs[:600] + msgs[200:600] + msgs[600:]
    for t, data in order:
        rec.offer(SAMPLE_TOPIC, t, data)
    rec.finish()
    assert rec.error is None
    assert rec.duplicates == 400 and rec.written == len(msgs) and rec.sequence_gaps == 0
    back = read_bag(tmp_path / 'bag')
    assert np.array_equal(back.extra['sequence'], np.arange(len(msgs)))
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['custom_data']['sma.sample_duplicates_dropped'] == '400'
