"""Recorded runs as data, their per-task figures and their plots (no rclpy).

``rundata`` reads a bag into one sim-time axis, ``metrics`` computes per-task
tracking, energy, saturation and latencies, ``plots`` draws them. Used by
``auv-reconfig report`` and by the mission bring-up's summary.
"""
