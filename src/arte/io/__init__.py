"""Reading and writing robot logs (ROS bags) without ROS; rosbags lives only here."""
