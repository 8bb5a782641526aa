"""The parameters of ``sma_identification/recorder`` and ``sma_identification/twin``, one
table each: descriptions, ranges, read-only, and the core's checks; the shipped parameter
files ``config/recorder.yaml`` and ``config/twin.yaml`` hold their defaults."""

from sma_core import contract
from sma_core.record_checks import ON_JUMP
from sma_core.record_checks import ON_STUCK
from sma_core.twin import DEFAULT_WINDOW
from sma_ros.parameters import Param
from sma_ros.parameters import STRING_ARRAY

#: Topics recorded by default: the driver's sample and rig, the commands, the controller's
#: state, the live twin's state (model beside measurement), the diagnostics (relative names: under the recorder's namespace).
DEFAULT_TOPICS = [contract.SAMPLE_TOPIC, contract.COMMAND_TOPIC, contract.CONTROLLER_STATE_TOPIC,
                  contract.RIG_TOPIC, contract.TWIN_STATE_TOPIC, contract.DIAGNOSTICS_TOPIC]
RELIABILITY = ('auto', 'reliable', 'best_effort')
DURABILITY = ('auto', 'transient_local', 'volatile')
STORAGES = ('mcap', 'sqlite3')


def _topics(entries):
    if not entries:
        raise ValueError('topics must name at least one topic')
    for entry in entries:
        contract.topic_entry(entry)


def _not_empty(value):
    if not str(value).strip():
        raise ValueError('must not be empty')


RECORDER = (
    Param('topics', DEFAULT_TOPICS, 'Topics to record: a suite topic by name (relative names '
          'are under the node\'s namespace: sma/sample), any other as "name:pkg/msg/Type".',
          read_only=True, check=_topics),
    Param('output_dir', 'recordings', 'Directory where a new bag is created when ~/start gets no '
          'path.', check=_not_empty),
    Param('bag_path', '', 'Bag directory for autostart ("" = a new one in output_dir).'),
    Param('autostart', False, 'Start recording when the node starts.', read_only=True),
    Param('storage', 'mcap', 'rosbag2 storage of new bags.', choices=STORAGES),
    Param('chunk_seconds', 1.0, 'MCAP: close a chunk every this many seconds of messages; a '
          "SIGKILL loses at most this much. 0 = rosbags' 1 MiB chunks.", range=(0.0, 60.0)),
    Param('queue_size', 100000, 'Messages the writer queue holds before dropping (and counting) '
          'new ones.', range=(100, 10_000_000)),
    Param('qos_depth', 10000, 'History depth of the subscriptions: messages the middleware keeps '
          'while the callback is behind (10000 = 20 s at 500 Hz; a loaded machine stalled it '
          '2.8 s).', range=(1, 100_000), read_only=True),
    Param('qos_reliability', 'auto', 'Reliability of the subscriptions: reliable, best_effort, '
          'or auto (reliable unless a publisher offers best effort, re-checked every second).',
          read_only=True, choices=RELIABILITY),
    Param('qos_durability', 'auto', 'Durability of the subscriptions: transient_local (a '
          "driver's last samples published before this recorder matched it), volatile, or auto "
          '(transient_local if every publisher offers it, volatile if one does not; with no '
          'publisher yet, transient_local on sma/sample and sma/rig; re-checked every second).',
          read_only=True, choices=DURABILITY),
    Param('write_csv', False, 'On stop, also write the record as <bag>.csv '
          '(shared/spec/data-format.md).'),
    Param('rig_file', '', 'Rig for ~/fit when the request gives none: a rig file or a shipped rig '
          'by name ("" = the rig the bag recorded on sma/rig, else the documented defaults).'),
    Param('fit_on_stuck', 'refuse', '~/fit of a record with a sensor stuck at one value: refuse, '
          'split (fit the pieces around it) or ignore (fit it as it is).', choices=ON_STUCK),
    Param('fit_on_jump', 'refuse', '~/fit of a record whose clock jumps against its sample count: '
          'refuse or split at the jump.', choices=ON_JUMP),
    Param('stats_period', 5.0, 'Seconds between progress lines in the log while recording.',
          range=(0.1, 3600.0), read_only=True),
)


TWIN = (
    Param('model', '', 'The model the twin runs: "" = the baseline on the rig (plus effects), or '
          'a report.json of sma-identify / ~/fit (or its directory): the model of its ladder step '
          "`rung`, on the report's rig.", read_only=True),
    Param('rung', -1, 'With model: the ladder step of the report (-1: the last, every effect the '
          'diagnosis added; 0: the fitted start model).', range=(-100, 100), read_only=True),
    Param('rig', '', 'Without model: the bench constants, a shipped rig by name or a rig file ("" = '
          'the rig the driver announces on sma/rig, waited for at start).', read_only=True),
    Param('effects', STRING_ARRAY, 'Without model: effects added to the baseline (ids or '
          'file.py:Class).', read_only=True),
    Param('model_parameters', STRING_ARRAY, 'Model parameter values "name=value" (SI), e.g. '
          '"R=31".', read_only=True),
    Param('effect_files', STRING_ARRAY, 'With model: "name=file.py:Class" for each effect of the '
          "report that is not in the catalogue (a user's effect file).", read_only=True),
    Param('window', DEFAULT_WINDOW, 'Samples of the running fit % (5000 = 10 s at 500 Hz).',
          range=(2, 10_000_000), read_only=True),
    Param('batch_period', 0.01, 'How often the waiting samples are taken, s; each one is '
          'predicted and published (shorter: less latency, more wake-ups).',
          range=(0.0005, 1.0), read_only=True),
    Param('standard_messages', True, 'Also publish the prediction on standard messages '
          '(sma/twin/joint_states, load_cell, wire_*/temperature) and the error and fit % '
          '(sma/twin/error, sma/twin/fit_percent).', read_only=True),
    Param('diagnostics_period', 1.0, 'Seconds between /diagnostics (fit %, cost, samples '
          'predicted).', range=(0.1, 60.0), read_only=True),
)
