"""The recorder's ``~/fit`` action: a recording diagnosed (or fitted) by the core.

Served by ``sma_ros.actions.JobServer`` (a node ``recorder_fit`` of its own, spun in a
thread of its own, so a fit lasting minutes never stalls the recorder's
subscriptions). The work is ``sma_core.fit_recording.fit_recording``; its progress
lines are the feedback (stage, candidate k of N, elapsed, time left, the line); a
cancel stops the worker pool and the goal ends canceled with nothing written. The
result of a finished fit is also published on sma/identification/summary
(sma_msgs/FitSummary, latched). A record the checks refuse names the repair as the
recorder's parameters (``fit_on_stuck``, ``fit_on_jump``).
"""

from pathlib import Path
import traceback

from sma_core import contract
from sma_core.fit_recording import fit_recording
from sma_core.identify.parallel import Cancelled
from sma_core.record import RecordError
from sma_core.record_checks import name_repairs
from sma_msgs.action import FitRecording
from sma_msgs.msg import FitSummary
from sma_ros.actions import JobServer
from sma_ros.messages import fit_summary
from sma_ros.profiles import SUMMARY_QOS


class FitServer(JobServer):
    """The recorder's ``~/fit`` (sma_msgs/action/FitRecording)."""

    cancelled = (Cancelled,)

    def __init__(self, recorder, **kwargs):
        super().__init__(recorder, FitRecording, '~/fit', 'fit', **kwargs)
        self._summary_pub = self.create_publisher(FitSummary, contract.FIT_SUMMARY_TOPIC,
                                                  SUMMARY_QOS)

    def run(self, goal, progress, cancel):
        rec = self.host
        result = FitRecording.Result(success=False)
        path = goal.path or (str(rec.last_bag) if rec.last_bag else '')
        if not path:
            result.message = 'nothing recorded yet and no path given'
            return result
        with rec.lock:
            if rec.recording is not None and Path(path) == rec.recording.path:
                result.message = f'{path} is still being recorded: call ~/stop first'
                return result
        log = self.get_logger()
        try:
            log.info(f'{goal.mode or "diagnose"} of {path}')
            report, out_dir = fit_recording(
                path, goal.out_dir or None, mode=goal.mode or 'diagnose',
                effects=goal.effects, rig=goal.rig or rec.p['rig_file'] or None,
                on_stuck=rec.p['fit_on_stuck'], on_jump=rec.p['fit_on_jump'],
                progress=progress, cancel=cancel)
        except RecordError as exc:
            # A refused record: its reason, with the repairs named as this node's parameters.
            msg = name_repairs(str(exc), lambda key, value: f'fit_{key}:={value}')
            log.error(f'fit of {path} refused: {msg}')
            result.message = f'record refused: {msg}'
            return result
        except ImportError as exc:
            result.message = ('not available: the identification (sma_core.identify.api) is '
                              f'not installed ({exc})')
            return result
        except Cancelled:
            raise
        except ValueError as exc:
            result.message = str(exc)
            return result
        except Exception as exc:  # noqa: BLE001 (a failed fit: its reason, the node lives on)
            log.error(f'fit of {path} failed:\n{traceback.format_exc()}')
            result.message = f'fit failed: {type(exc).__name__}: {exc}'
            return result
        self._summary_pub.publish(fit_summary(report, path, out_dir,
                                              self.get_clock().now().nanoseconds))
        result.success, result.report_path = True, str(out_dir)
        result.message = f'report in {out_dir}'
        return result
