"""The recorder's ``~/fit`` service: a recording diagnosed (or fitted) by the core.

A node of its own (``recorder_fit``), spun in a thread of its own by the recorder, so
a fit lasting minutes never stalls the recorder's subscriptions. The work is
``sma_core.fit_recording.fit_recording``; the result is published on
sma/identification/summary (sma_msgs/FitSummary, latched).
"""

import traceback
from pathlib import Path

from rclpy.node import Node
from sma_core import contract
from sma_core.fit_recording import fit_recording
from sma_core.record import RecordError
from sma_core.record_checks import name_repairs
from sma_msgs.msg import FitSummary
from sma_msgs.srv import FitRecording
from sma_ros.messages import fit_summary
from sma_ros.profiles import SUMMARY_QOS


class FitServer(Node):
    """The recorder's ``~/fit``, in a node and thread of its own (a fit lasts minutes)."""

    def __init__(self, recorder, **kwargs):
        super().__init__(f'{recorder.get_name()}_fit', namespace=recorder.get_namespace(), **kwargs)
        self.recorder = recorder
        self._summary_pub = self.create_publisher(FitSummary, contract.FIT_SUMMARY_TOPIC,
                                                  SUMMARY_QOS)
        self.create_service(FitRecording, f'{recorder.get_fully_qualified_name()}/fit', self._fit)

    def _fit(self, request, response):
        rec = self.recorder
        path = request.path or (str(rec.last_bag) if rec.last_bag else '')
        response.success = False
        if not path:
            response.message = 'nothing recorded yet and no path given'
            return response
        with rec.lock:
            if rec.recording is not None and Path(path) == rec.recording.path:
                response.message = f'{path} is still being recorded: call ~/stop first'
                return response
        log = self.get_logger()
        try:
            log.info(f'{request.mode or "diagnose"} of {path}')
            report, out_dir = fit_recording(
                path, request.out_dir or None, mode=request.mode or 'diagnose',
                effects=request.effects, rig=request.rig or rec.p['rig_file'] or None,
                on_stuck=rec.p['fit_on_stuck'], on_jump=rec.p['fit_on_jump'], progress=log.info)
        except RecordError as exc:
            # A refused record: its reason, with the repairs named as this node's parameters.
            msg = name_repairs(str(exc), lambda key, value: f'fit_{key}:={value}')
            log.error(f'fit of {path} refused: {msg}')
            response.message = f'record refused: {msg}'
            return response
        except ImportError as exc:
            response.message = ('not available: the identification (sma_core.identify.api) is '
                                f'not installed ({exc})')
            return response
        except ValueError as exc:
            response.message = str(exc)
            return response
        except Exception as exc:  # noqa: BLE001 (a failed fit: its reason, the node lives on)
            log.error(f'fit of {path} failed:\n{traceback.format_exc()}')
            response.message = f'fit failed: {type(exc).__name__}: {exc}'
            return response
        self._summary_pub.publish(fit_summary(report, path, out_dir,
                                              self.get_clock().now().nanoseconds))
        response.success, response.report_path = True, str(out_dir)
        response.message = f'report in {out_dir}'
        return response
