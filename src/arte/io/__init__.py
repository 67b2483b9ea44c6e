"""Sensor data in and out: ROS message layouts (no ROS needed), bags (rosbags only here), Rerun logs."""
