"""ROS 2 nodes: thin wrappers that wire topics and call the library."""
