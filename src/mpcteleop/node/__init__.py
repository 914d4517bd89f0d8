"""The assistance as a live node: a transport-free core and thin ROS adapters."""
