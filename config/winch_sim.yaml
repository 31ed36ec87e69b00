# Simulated winch parameters (docs/winch_sim.md). Generous limits: the default
# plan (config/planner.yaml) peaks at about 480 m/s reel-in and 200 N.
#   ros2 run tether_planner winch_sim_node --ros-args --params-file config/winch_sim.yaml
winch_sim:
  ros__parameters:
    tether_stiffness: 100.0         # k while taut (N/m)
    tether_damping: 50.0            # c while taut (N s/m)
    drum_inertia: 1.0               # J (kg m^2)
    drum_radius: 0.5                # R_d (m)
    motor_torque_limit: 1000.0      # (N m)
    motor_speed_limit: 2000.0       # drum speed (rad/s): 1000 m/s of tether at R_d = 0.5 m
    tension_kp: 5.0                 # tension loop proportional gain (N/N)
    tension_ki: 2.0                 # tension loop integral gain (1/s)
    follow_bandwidth: 2.0           # free-arc follow loop / hold brake bandwidth (rad/s)
    tether_capacity: 1.0e8          # tether on the drum: longest length a profile may ask for (m)
    time_scale: 1.0                 # simulated s per clock s; 1 = real time
    update_rate: 20.0               # simulation update and joint_states rate (Hz), read-only
    tracking_rate: 1.0              # ~/tracking rate (Hz), read-only
    joint_name: tether_winch        # read-only
    profile_topic: /tether_planner/winch_profile      # read-only
    plan_report_topic: /tether_planner/plan_report    # read-only
    constraints.tether_winch.trajectory: 0.0  # tether length error bound in flight (m); 0 = off
    constraints.tether_winch.goal: 0.0        # tether length error bound at release (m); 0 = off
