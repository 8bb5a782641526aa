"""Drivers of the SMA actuator: simulated plant, DAQ driver and replay.

The nodes only move data between topics and the ROS-free core library, sma_core.
"""
