"""ROS 2 nodes: thin layers from parameters and messages to the library and back."""
