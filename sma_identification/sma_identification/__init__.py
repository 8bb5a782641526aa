"""Recorder and identification node of the SMA actuator.

The nodes only move data between topics and the ROS-free core library, sma_core.
"""
