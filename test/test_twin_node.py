"""The live twin node over real DDS (issue 12 item 5): plant + command source + twin + recorder.

The plant runs in real time at 500 Hz under random steps of the command; the twin
(the baseline on the rig the plant announces) predicts each sample it gets; the
recorder records the samples, the twin's state and /diagnostics, so the bag holds
both. From the bag:

- the twin predicted every sample it received (its /diagnostics counts), each once,
  in order; the share of the plant's samples it predicted, its cost per sample and
  its latency are printed (on a loaded machine a reader may lose samples upstream:
  the plant's writer keeps 10 s);
- its predictions over its longest free run equal the offline ``simulate`` of the
  samples it saw (taken from the bag: same kernel, same inputs; measured 0
  difference; tolerance 1e-9 rad / 1e-7 degC for the stamps' float rounding);
- the prediction on the standard message (sma/twin/joint_states) is the state's.
"""

import math
import signal

import numpy as np
import pytest

from test_recorder_process import _start_recorder

pytestmark = pytest.mark.ros

#: Seconds of random steps the plant is driven with: 2000 samples at 500 Hz, twice the 1000
#: predictions and four times the 500-sample free run the checks below need (it was 8 s).
PROFILE_SECONDS = 4.0
TOPICS = ('[sma/sample,sma/command,sma/rig,sma/twin/state,sma/twin/joint_states,'
          'sma/twin/fit_percent,/diagnostics]')


def _messages(bag, topic):
    from rosbags.rosbag2 import Reader
    from sma_core.bag import suite_typestore
    store = suite_typestore()
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic == topic]
        return [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages(connections=conns)]


def test_twin_predicts_every_sample_as_simulate_does(start_executable, tmp_path):
    from sma_core.bag import read_bag
    from sma_core.model import Model
    from sma_core.simulate import simulate
    bag = tmp_path / 'bag'
    rec_proc = _start_recorder(start_executable, bag, f'topics:={TOPICS}')
    plant = start_executable('sma_plant', 'plant')
    twin = start_executable('sma_identification', 'twin')
    twin.wait_for_log(r'twin of baseline', timeout=120)
    rec_proc.wait_for_log(r'first message on /sma/twin/state', timeout=120)
    source = start_executable('sma_control', 'command_source', '--ros-args',
                              '-p', 'profile:=random_steps', '-p', f'duration:={PROFILE_SECONDS}')
    assert source.wait(180) == 0, source.read_log()
    twin.send_signal(signal.SIGINT)
    assert twin.wait(30) == 0
    plant.stop()
    rec_proc.send_signal(signal.SIGINT)
    assert rec_proc.wait(60) == 0

    rec = read_bag(bag, on_gap='split')
    states = _messages(bag, '/sma/twin/state')
    seq = np.asarray(rec['sequence'], dtype=np.int64)
    tseq = np.array([s.sequence for s in states], dtype=np.int64)
    assert len(states) > 1000 and np.all(np.diff(tseq) > 0), 'each prediction once, in order'
    diag = [st for d in _messages(bag, '/diagnostics') for st in d.status
            if st.name.endswith('twin: twin')]
    counts = {kv.key: int(kv.value) for kv in diag[-1].values
              if kv.key in ('received', 'predicted', 'skipped', 'lost_upstream')}
    assert counts['predicted'] == counts['received'] and counts['skipped'] == 0, counts
    span = int(tseq[-1] - tseq[0] + 1)
    cost = np.array([s.compute_time for s in states]) * 1e6
    latency = np.array([s.latency for s in states]) * 1e3
    print(f"twin: {len(tseq)} of the plant's {span} samples in its span predicted "
          f"({len(tseq) / span:.2%}; lost upstream {counts['lost_upstream']}, the recorder lost "
          f"{rec.meta['lost_samples']}); twin.step median {np.median(cost):.1f} us, p99 "
          f"{np.percentile(cost, 99):.1f} us; stamp to publication median "
          f"{np.median(latency):.2f} ms, p99 {np.percentile(latency, 99):.2f} ms")
    assert states[0].model == 'baseline'

    # The longest free run. The recorder may have matched the twin's publisher after the
    # twin's first predictions: the run began ``index`` samples before its first state in the
    # bag, at the sample the twin started from (if the twin lost none upstream before it).
    runs = np.array([s.run for s in states])
    idx = np.flatnonzero(runs == np.bincount(runs).argmax())
    first = states[idx[0]]
    s0 = int(first.sequence) - int(first.index)
    assert first.index == 0 or counts['lost_upstream'] == 0, (
        f"the run's first {first.index} predictions are not in the bag and the twin lost "
        f"{counts['lost_upstream']} samples upstream: its start is unknown")
    # up to the first sample the twin lost upstream (its index stops following the sequence)
    index = np.array([states[i].index for i in idx], dtype=np.int64)
    follows = index == tseq[idx] - s0
    idx = idx[:np.argmin(follows)] if not follows.all() else idx
    # and up to the first sample of the run the recorder lacks
    wanted = np.arange(s0, tseq[idx[-1]] + 1) if idx.size else np.array([], dtype=np.int64)
    held = np.isin(wanted, seq)
    if not held.all():
        idx = idx[tseq[idx] < wanted[np.argmin(held)]]
    assert idx.size >= 500, f'a run of {idx.size} samples: too short to compare'
    rows = np.searchsorted(seq, np.arange(s0, tseq[idx[-1]] + 1))
    stamps = rec.meta['t0_ns'] + np.rint(rec.t * 1e9).astype(np.int64)
    t = (stamps[rows] - stamps[rows[0]]) * 1e-9
    tr = simulate(Model(rec.rig), t, currents=(rec['i_a'][rows], rec['i_b'][rows]),
                  theta0=rec['theta'][rows[0]], T0=(rec['T_a'][rows[0]], rec['T_b'][rows[0]]))
    at = tseq[idx] - s0                      # each compared state's row in the simulation
    rows = rows[at]
    theta_hat = np.array([states[i].theta_hat for i in idx])
    ta_hat = np.array([states[i].temperature_a_hat for i in idx])
    print(f'compared {idx.size} predictions of run {first.run} (it began {first.index} samples '
          'before its first state in the bag)')
    assert np.max(np.abs(theta_hat - tr['theta_meas'][at])) <= 1e-9
    assert np.max(np.abs(ta_hat - tr['T_a_meas'][at])) <= 1e-7
    err = np.array([states[i].theta_error for i in idx])
    assert np.array_equal(err, rec['theta'][rows] - theta_hat)
    assert math.isfinite(states[idx[-1]].theta_fit_percent)

    joints = _messages(bag, '/sma/twin/joint_states')
    by_stamp = {(s.header.stamp.sec, s.header.stamp.nanosec): s.theta_hat for s in states}
    matched = [(by_stamp[(j.header.stamp.sec, j.header.stamp.nanosec)], j.position[0])
               for j in joints if (j.header.stamp.sec, j.header.stamp.nanosec) in by_stamp]
    assert len(matched) > 0.9 * len(states)
    assert all(a == b for a, b in matched), "the standard message carries the state's prediction"
    fits = _messages(bag, '/sma/twin/fit_percent')
    assert fits and fits[-1].layout.dim[0].label == 'fit_percent: theta,torque,T_a,T_b'
