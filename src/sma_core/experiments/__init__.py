"""Experiments on the controllers (ROS-free, in-process bench): step response,
frequency response and cut-off, the bang-bang bound, robustness to model error,
and the analysis of loop-timing logs recorded over ROS."""
