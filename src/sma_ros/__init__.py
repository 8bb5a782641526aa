"""The ROS-side helper library of the SMA actuator suite.

Every node package (sma_plant, sma_control, sma_identification) builds on this
instead of on each other:

- :mod:`.runner`: ``main`` of a node: rclpy without its signal handlers, the stop
  event of ``sma_core.processes.stop_on_signals``, exit 2 with the reason on a
  refused configuration;
- :mod:`.parameters`: parameters declared from a table (descriptor, range,
  read-only, a check) whose checks are the core's own validation;
- :mod:`.qos`, :mod:`.messages`: the core's driver contract (``sma_core.contract``)
  as rclpy QoS profiles and messages;
- :mod:`.driver_topics`: what a driver publishes (Sample, mirrors, rig, diagnostics);
- :mod:`.outbox`, :mod:`.polled`: publishing off the loop and polling a
  subscription, through the one seam to rclpy's private API, :mod:`.rclpy_private`.
"""
