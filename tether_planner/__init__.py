"""tether_planner: optimal tether-lofting plans (numeric core) and the ROS 2 nodes."""
