"""The suite's ROS graph, described without ROS: what every layer may read.

``names``: the nodes, topics, services and their types, spelled once;
``params``: the ``Param`` rows the nodes declare, and their rules. Nothing here
imports rclpy or a message package, so the bring-up, the analysis, the
recording library and the launch file read them on a machine without ROS; the
ROS side (declaring, descriptors, callbacks) is ``ros.params``.
"""
