# Trade study for `tether-plan sweep config/trade_study.yaml --out DIR` (README, "Trade studies"):
# what Delta E does each tether length limit buy, for three winch tensions, at T_f = 30 min?
# SI units throughout; the fields are those of LoftingProblem and SideConditions (tether_planner/problem.py),
# the format is described in tether_planner/sweep/spec.py. Not a ROS parameter file.
fixed:
  v0: 10.0                 # ejection speed (m/s)
  t_final: 1800.0          # release time T_f (s): 30 min
  orbit_period: 5400.0     # 90-min reference orbit (s)
  tension_arcs: auto       # search 1..5 tension arcs: a tight tether limit needs more than one
  max_solve_time: 2.0      # planning budget per plan (s)
sweep:
  tau_max: [2.0, 5.0, 10.0]   # tether acceleration limit = tension per unit payload mass (m/s^2)
  # tether length limit (m); 0 = unlimited (drawn as a dashed line per tau_max)
  max_tether_length: [0.0, 2000.0, 4000.0, 6000.0, 8000.0, 10000.0, 15000.0, 20000.0, 30000.0, 40000.0]
plots:
  line: {x: max_tether_length, series: tau_max}
  heatmap: {x: max_tether_length, y: tau_max}
