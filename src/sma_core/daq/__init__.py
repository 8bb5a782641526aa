"""Real DAQ hardware for the SMA actuator: back-ends, channel maps, the driver loop, the HIL bench.

* :mod:`~sma_core.daq.backend`: the interface every back-end implements (open/read/write/safe/close)
  and its errors.
* :mod:`~sma_core.daq.modbus_tcp`: Modbus TCP analog I/O modules (ADAM-60xx kind), pymodbus.
* :mod:`~sma_core.daq.serial_line` and :mod:`~sma_core.daq.serial_protocol`: a microcontroller
  DAQ on a serial line, SMA-DAQ protocol v1 (``docs/serial-protocol.md``), pyserial.
* :mod:`~sma_core.daq.channels`: channel map and calibration YAML (which register/field is which
  signal, raw <-> SI, limits), loaded with errors naming file, line and key.
* :mod:`~sma_core.daq.calibrate`: least-squares gain/offset from known points; ``sma-calibrate``.
* :mod:`~sma_core.daq.device`: a session of back-end + channel map in SI units, fault detection.
* :mod:`~sma_core.daq.driver`: the driver loop (sample, safety, drive, publish, reconnect) that the
  ROS node ``sma_plant/daq_driver`` wraps.
* :mod:`~sma_core.daq.hil_bench`: the model behind a real Modbus server and a real pty, with
  fault injection; ``sma-hil-bench``.

No module here imports ROS.
"""

from .backend import (
    Backend,
    DeviceError,
    DeviceInfo,
    DeviceTimeout,
    DeviceUnavailable,
    ProtocolError,
    RawSample,
    SensorFault,
)
from .channels import ChannelMap, ChannelMapError, default_map_path, dump_channel_map, load_channel_map
from .device import Daq, Measurement, make_backend
from .driver import DaqDriver

__all__ = ["Backend", "ChannelMap", "ChannelMapError", "Daq", "DaqDriver", "DeviceError",
           "DeviceInfo", "DeviceTimeout", "DeviceUnavailable", "Measurement",
           "ProtocolError", "RawSample", "SensorFault", "default_map_path", "dump_channel_map",
           "load_channel_map", "make_backend"]
