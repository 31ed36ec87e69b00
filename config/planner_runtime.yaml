# Planner node: the parameters that can change at runtime, set to the paper's case (v0 = 10 m/s,
# tau_max = 2 m/s^2, 90-min reference orbit, release after 60 min). Use it at start-up (after
# planner.yaml, which holds the read-only ones) or on a running node:
#   ros2 param load /tether_planner config/planner_runtime.yaml
# Units and ranges: README.md, "ROS 2 interface".
tether_planner:
  ros__parameters:
    v0: 10.0                        # ejection speed (m/s)
    tau_max: 2.0                    # tether acceleration limit tau+ (m/s^2)
    t_final: 3600.0                 # release time after ejection (s)
    orbit_period: 5400.0            # reference circular orbit period (s)
    tension_arcs: 1                 # number of tension arcs N; 0 = auto
    objective: loft                 # loft | deorbit
    model: hill                     # hill (Eq. 3, what the winch flies) | paper (the paper's analytic arcs)
    zero_release_cable_rate: false  # impose r_dot(T_f) = 0
    release_tangent: false          # impose rho_dot(T_f) = 0
    min_release_separation: 0.0     # (m)
    max_tether_length: 0.0          # (m), 0 = unlimited
    max_reel_speed: 0.0             # (m/s), 0 = unlimited
    reel_at_limit: true             # reel at max_reel_speed where full tension would exceed it (paper model)
    min_tension_separation: 0.0     # (m), stricter limit on the tension arcs only
    keep_out_radius: 100.0          # (m), sphere never re-entered after the first exit; 0 = none
    max_solve_time: 10.0            # (s), planning time budget
    extra_starts: 0                 # more local runs per arc structure after the search (0..64)
    payload_mass: 100.0             # (kg)
    orbiter_mass: 100000.0          # (kg)
    profile_rate: 1.0               # winch-profile points per second of plan time (Hz)
    ejection_time: 0.0              # s since the epoch; 0 = start at the first sample
    stream_time_scale: 60.0         # plan seconds per wall second when streaming
