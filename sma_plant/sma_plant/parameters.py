"""The parameters of the drivers of sma_plant, one table per node: descriptions, ranges,
read-only, and the core's checks; the shipped parameter files ``config/<node>.yaml`` hold
their defaults (docs/driver-contract.md lists them)."""

import functools
import math

from sma_core.bench import DEFAULT_RIG
from sma_core.rig import shipped_rigs
from sma_core.safety import check_limit
from sma_core.safety import DEFAULT_COMMAND_TIMEOUT
from sma_core.safety import DEFAULT_TEMPERATURE_HYSTERESIS
from sma_core.safety import DEFAULT_TEMPERATURE_LIMIT
from sma_core.safety import SAFETY_BOUNDS
from sma_core.simulate import DEFAULT_DT_MAX
from sma_ros.parameters import Param
from sma_ros.parameters import STRING_ARRAY
from sma_ros.realtime import REALTIME

LIVE = ' May change live.'
#: The safety thresholds, checked together (sma_core.safety.SafetyLimits).
LIMITS = ('command_timeout', 'temperature_limit', 'temperature_hysteresis')


def _bound(name):
    """The range of a safety threshold and its check: sma_core.safety.SAFETY_BOUNDS."""
    b = SAFETY_BOUNDS[name]
    return {'range': (b.lower, b.upper), 'check': functools.partial(check_limit, name)}


#: The safety thresholds every driver runs (sma_core.safety.DriveSafety).
SAFETY = (
    Param('command_timeout', DEFAULT_COMMAND_TIMEOUT, 'Watchdog, s: no valid command for this '
          'long cuts both currents (SAFETY_STALE_COMMAND).' + LIVE, **_bound('command_timeout')),
    Param('temperature_limit', DEFAULT_TEMPERATURE_LIMIT, 'Wire over-temperature cut-off, degC '
          '(SAFETY_OVER_TEMPERATURE).' + LIVE, **_bound('temperature_limit')),
    Param('temperature_hysteresis', DEFAULT_TEMPERATURE_HYSTERESIS, 'Re-enable after a cut once '
          'both wires read below temperature_limit - this, degC.' + LIVE,
          **_bound('temperature_hysteresis')),
)

PLANT = (
    Param('rig', DEFAULT_RIG, f'The bench: a shipped rig by name ({", ".join(shipped_rigs())}) '
          'or a rig YAML file (keys of shared/spec/data-format.md, SI units); "" = the '
          f'documented defaults of sma_core.rig (no elastic load). Default {DEFAULT_RIG}: the '
          "paper's bench with the elastic load of its torque experiments, on which position "
          'and torque control both run. Announced on sma/rig.', read_only=True),
    Param('effects', STRING_ARRAY, 'Effects of the simulated plant: ids of sma_core.effects '
          '(e.g. latent_heat) or "path/to/file.py:ClassName"; an unknown name is refused, '
          'listing the known ones.', read_only=True),
    Param('effect_parameters', STRING_ARRAY, 'Model parameter values "name=value" (SI units), '
          'e.g. "latent_heat.delta_H=20000" or "A_s=60".', read_only=True),
    Param('noise', True, 'Sensor noise and ADC quantisation (sma_core.sensors); false = ideal '
          'sensors.' + LIVE),
    Param('seed', 0, 'Seed of the sensor noise; -1 = fresh entropy (not reproducible).',
          range=(-1, 2 ** 31 - 1), read_only=True),
    Param('load_cell', True, 'The bench has a load cell; false: Sample.torque is NaN and '
          'sma/load_cell is not published.', read_only=True),
    Param('rate_hz', 500.0, 'DAQ rate, Hz: one Sample per tick.', range=(1.0, 5000.0),
          read_only=True),
    Param('dt_max', DEFAULT_DT_MAX, 'Largest internal integration step, s (RK4; 1e-3 = 1 kHz).',
          range=(1e-5, 1e-3), read_only=True),
    *SAFETY,
    Param('initial_angle', 0.0, 'Shaft angle at start, rad.', range=(-math.pi, math.pi),
          read_only=True),
    Param('real_time', True, 'true: paced on the steady clock, stamps on the system clock. '
          'false: faster than real time, the plant is the time source (sim time from 0, /clock '
          'published), paced by time_scale.', read_only=True),
    Param('time_scale', 0.0, 'With real_time:=false: simulated s per wall s; 0 = as fast as '
          'possible.' + LIVE, range=(0.0, 1000.0)),
    Param('lockstep', True, 'With real_time:=false: each tick waits for the command answering '
          'the previous sample while a command publisher is matched.' + LIVE),
    Param('lockstep_readers', 1, 'With lockstep: sim time is held until this many readers of '
          'sma/sample are matched (and a command writer); a recorder beside the client '
          'makes it 2, so it misses no sample of the start.', range=(1, 100), read_only=True),
    Param('lockstep_timeout', 1.0, 'Longest wait of a lockstep tick for its command, wall s.'
          + LIVE, range=(1e-3, 60.0)),
    Param('publish_mirrors', True, 'Publish the standard-message mirrors besides sma/sample.'
          + LIVE),
    *REALTIME,
    Param('diagnostics_period', 1.0, 'Period of /diagnostics, wall s.', range=(0.1, 60.0),
          read_only=True),
)

DAQ_DRIVER = (
    Param('channel_map', '', 'Channel map YAML of the device (file path, or a map shipped with '
          'sma_core: adam6024, serial, bench_modbus, bench_serial). Read at configure.'),
    Param('device', '', 'Override of the map\'s device address: Modbus "host:port" (or a port), '
          'serial a device path. "" = as in the map. Read at configure.', dynamic=True),
    Param('rig', '', 'The bench: a rig YAML file or a shipped rig by name (its drive law i_bias, '
          "i_gain, u_max, and the constants announced on sma/rig for the controller's model); "
          '"" = the documented defaults. Read at configure.'),
    Param('rate_hz', 500.0, 'Sample rate asked of the device (serial) or poll rate (Modbus), Hz: '
          'one Sample per device sample. An ADAM-6024 converts about 10 samples/s.',
          range=(0.1, 5000.0)),
    *SAFETY,
    Param('recovery_samples', 50, 'Good samples in a row after a device fault before the drive '
          'is enabled again.', **_bound('recovery_samples')),
    Param('reconnect_after', 0.5, 'Seconds without a good sample (bad frames, faulty readings) '
          'before the device is re-opened.', range=(0.01, 60.0)),
    Param('max_latency', 0.1, 'A device-clocked sample older than this (s) when read, with newer '
          'ones waiting, is skipped and counted as dropped.', range=(0.002, 10.0),
          read_only=True),
    Param('stale_after', 0.01, 'A reading older than this (s) when the driver gets it means the '
          'host is behind the device: both currents are cut and held off (DEVICE_FAULT) until a '
          'reading within this age with no older frame queued. 10 ms: 5 periods at 500 Hz.',
          read_only=True, **_bound('stale_after')),
    Param('backoff_initial', 0.05, 'First reconnection delay, s; doubles on each failure.',
          range=(0.001, 60.0)),
    Param('backoff_max', 2.0, 'Longest reconnection delay, s.', range=(0.001, 600.0)),
    Param('realtime_priority', 0, 'SCHED_FIFO priority of the sampling thread (1..99; 0 = '
          'normal). Needs CAP_SYS_NICE or an rtprio limit; refused = logged, normal.',
          range=(0, 99), read_only=True),
    Param('publish_mirrors', True, 'Publish the standard-message mirrors besides sma/sample.'
          + LIVE),
    Param('diagnostics_period', 1.0, 'Period of /diagnostics, s.', range=(0.1, 60.0),
          read_only=True),
    Param('autostart', False, 'Configure (retrying while the device is absent) and activate at '
          'start-up, for use without a lifecycle manager.', read_only=True),
)

REPLAY = (
    Param('record', '', 'The record: a measurement CSV, a rosbag2 directory, or several '
          'comma-separated files of one experiment.', read_only=True),
    Param('on_gap', 'refuse', 'A gap longer than 10 sample periods: "refuse" (error) or "split" '
          '(play the segments, the sequence jumps over the gap).', read_only=True,
          choices=('refuse', 'split')),
    Param('rig', '', 'The recorded bench: a rig YAML file or a shipped rig by name, for the drive '
          'law (currents from u, or u from currents) and announced on sma/rig; "" = the '
          'documented defaults.', read_only=True),
    Param('speed', 1.0, 'Playback speed, times real time.', range=(0.01, 1000.0), read_only=True),
    Param('loop', False, 'Start again at the end (the sequence keeps counting).', read_only=True),
    Param('wait_for_subscriber', True, 'Hold playback until something subscribes to sma/sample.',
          read_only=True),
    Param('exit_at_end', False, 'Exit when the record has been played (else stay, publishing '
          'diagnostics).', read_only=True),
    Param('publish_mirrors', True, 'Publish the standard-message mirrors.', read_only=True),
)
