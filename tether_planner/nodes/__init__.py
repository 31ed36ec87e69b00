"""ROS 2 nodes of tether_planner (thin: parameters, services and topics around the core)."""
