"""The controller's parameters (``sma_control/controller``), one table: descriptions, ranges,
read-only, and the core's checks (``sma_core.control.gains``); the shipped parameter file
``config/controller.yaml`` holds their defaults."""

from sma_core import contract
from sma_core.control.gains import GAINS
from sma_core.control.gains import LAWS
from sma_core.control.gains import MODES
from sma_core.control.gains import SETTINGS
from sma_core.control.references import KINDS
from sma_core.control.trigger import TRIGGERS
from sma_core.rig import load_rig
from sma_ros.parameters import Param
from sma_ros.parameters import STRING_ARRAY
from sma_ros.realtime import REALTIME

LIVE = ' May change live.'
REFERENCE = {  # reference generator parameters: name -> (default, description, range)
    'amplitude': (0.0, 'Reference amplitude, rad (position) or N*m (torque).', (-10.0, 10.0)),
    'frequency': (0.5, 'Sine/square frequency, chirp start frequency, Hz.', (1e-3, 100.0)),
    'offset': (0.0, 'Reference offset, rad or N*m.', (-10.0, 10.0)),
    'start': (0.0, 'Start of the reference after it is (re)set, s.', (0.0, 1e6)),
    'frequency_end': (2.0, 'Chirp end frequency, Hz.', (1e-3, 100.0)),
    'sweep_duration': (20.0, 'Chirp sweep duration, s.', (1e-3, 1e6)),
}
#: The controller's parameters.
CONTROLLER = (
    Param('law', 'smc', 'Control law: fl (feedback linearisation) or smc (sliding mode).' + LIVE,
          choices=LAWS),
    Param('mode', 'position', 'Controlled output: position (theta) or torque (T_l = k_load '
          'theta; needs k_load > 0 in the rig).' + LIVE, choices=MODES),
    Param('rig', '', 'Rig of the internal model: a shipped rig by name (e.g. torque) or a rig '
          'YAML file; "" = the rig the driver announces on sma/rig, waited for at start.',
          read_only=True, check=lambda v: v and load_rig(v)),
    Param('model_parameters', STRING_ARRAY, 'Internal model parameter values "name=value" (SI), '
          'e.g. "R=31" or "A_s=60".', read_only=True),
    *(Param(n, g.default, f'{g.doc} [{g.unit}]; paper: {g.paper:g}.' + LIVE,
            range=(g.lower, g.upper), check=g.check) for n, g in GAINS.items()),
    *(Param(n, g.default, f'{g.doc} [{g.unit}].' + (' Fixed at start.' if n == 'rate_hz' else LIVE),
            range=(g.lower, g.upper), check=g.check, read_only=n == 'rate_hz')
      for n, g in SETTINGS.items()),
    Param('reference.kind', 'constant', 'Reference: constant, step, sine, square, chirp, or topic '
          '(std_msgs/Float64 on reference.topic). A change restarts the reference now.',
          choices=KINDS + ('topic',)),
    *(Param(f'reference.{n}', d, doc, range=r) for n, (d, doc, r) in REFERENCE.items()),
    Param('reference.topic', contract.REFERENCE_TOPIC, 'Topic of the reference with '
          "reference.kind:=topic (std_msgs/Float64; relative: under the node's namespace).",
          read_only=True),
    Param('trigger', 'sample', 'When the loop computes: sample (on each new sample as it '
          'arrives, at most rate_hz by the sample stamps; the rate_hz timer is the watchdog, '
          'computing when no sample came for 2.5 periods) or timer (a free-running rate_hz '
          'timer computes on the samples waiting at its tick). docs/control.md.',
          read_only=True, choices=TRIGGERS),
    Param('executor', 'events', 'Executor: events (rclpy.experimental.EventsExecutor, the better '
          'one in the loop benchmark, docs/control.md) or single.', read_only=True,
          choices=('events', 'single')),
    *REALTIME,
)
