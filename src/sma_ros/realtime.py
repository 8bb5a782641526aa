"""The real-time knobs of a node that runs a loop (``sma_core.realtime``), as parameters.

The same three rows in every such node's table (the controller, the plant), applied
once at start-up by :func:`apply`, which logs what is in force and each refusal
with its reason (the node runs on without what was refused).
"""

from sma_core import realtime

from .parameters import INTEGER_ARRAY
from .parameters import Param

#: The knobs: CPU affinity, SCHED_FIFO, memory locking (docs/control.md, "Real-time knobs").
REALTIME = (
    Param('cpu_affinity', INTEGER_ARRAY, 'CPUs the process may run on, e.g. [1] (a core kept '
          'for the loop with isolcpus); [] = any. Applied at start.', read_only=True,
          check=lambda v: realtime.check(cpu_affinity=list(v or []))),
    Param('fifo_priority', 0, 'SCHED_FIFO priority of the process, all its threads (1..99; 0 = '
          'the normal scheduler). Needs CAP_SYS_NICE or an rtprio limit; refused = logged, runs '
          'on normally.', range=(0, realtime.FIFO_PRIORITIES[1]),
          read_only=True),
    Param('lock_memory', False, 'Lock every page of the process in memory (mlockall, current and '
          'future), so none is swapped out or faulted in during the loop. Needs CAP_IPC_LOCK or a '
          'memlock limit; refused = logged.', read_only=True),
)


def apply(node, values) -> realtime.Applied:
    """Apply the knobs of ``values`` (the declared parameters) to this process; log the outcome."""
    applied = realtime.apply(list(values['cpu_affinity'] or []), values['fifo_priority'],
                             values['lock_memory'])
    log = node.get_logger()
    log.info(f'real time: {applied.summary()}')
    for refused in applied.refused:
        log.warning(f'real time: {refused}; running on without it')
    return applied


__all__ = ['REALTIME', 'apply']
