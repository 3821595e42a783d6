"""The ROS 2 layer: node, message pipeline, CDR codec, parameter schema."""
