# Planner node: start-up-only (read-only) parameters. ROS refuses them after start-up, so this file is
# for --params-file only; everything that can change at runtime is in planner_runtime.yaml.
# Units and ranges: README.md, "ROS 2 interface".
#   ros2 run tether_planner planner_node --ros-args \
#       --params-file config/planner.yaml --params-file config/planner_runtime.yaml
tether_planner:
  ros__parameters:
    joint_name: tether_winch        # winch joint of the profile and the setpoints
    frame_id: orbiter_lvlh          # frame of payload_path (and of the profile header)
    stream_rate: 10.0               # setpoint stream rate (Hz, wall time)
