"""ROS message conversions for tether_planner (the only place that builds ROS messages).

Pure functions, no node: ``time`` (Time/Duration <-> seconds and nanoseconds),
``winch_profile`` (WinchProfile <-> trajectory_msgs/JointTrajectory, setpoints as
sensor_msgs/JointState), ``payload_path`` (PayloadPath <-> nav_msgs/Path),
``plan_report`` (plan JSON <-> diagnostic_msgs/DiagnosticArray) and
``plan_response`` (std_srvs/Trigger message JSON <-> plan result or error);
``cdr`` writes the serialized form of the large messages (profile, path) with numpy.
"""
