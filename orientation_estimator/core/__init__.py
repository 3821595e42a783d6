"""ROS-free estimation core: numpy and scipy only (conventions in :mod:`.conventions`)."""
