"""ARTE as a live ROS1 node (rospy from Debian's packages; imported only here).

`arte ros node` runs `ArteNode`: callbacks queue the messages, one worker thread converts them
(`arte.io.feed`, the same code as `arte bag process`), runs the loop and publishes the costmap,
the uncertainty and diagnostics. See docs/ros.md.
"""
