# motion_planner (industrial_motion.planning.generators.PlannerConfig), SI units.
# Loaded into the node's private namespace by launch/planner.launch.
default_tcp_speed: 0.25      # m/s, LIN/CIRC speed when the request's tcp_speed is 0
max_step: 0.002              # m, largest distance between LIN/CIRC waypoints (paper ΔL); joint steps then stay below the scene motion_check_resolution, so the waypoint batch check covers the segments
max_angle_step: 0.02         # rad, largest orientation change between LIN/CIRC waypoints
default_planning_time: 1.0   # s, PTP time limit when the request's planning_time is 0
ptp_max_joint_step: 0.1      # rad, PTP vertices densified to this joint step before timing
output_period: 0.001         # s, the timed trajectory is sampled at the bus period for the trajectory server
action_ns: arm_controller/follow_joint_trajectory
jerk_limited: true           # jerk-limited timing (continuous acceleration within max_jerk); false: velocity/acceleration only,
                             # for comparison: its acceleration steps are beyond max_jerk, so the trajectory server refuses to
                             # execute them (INVALID_GOAL naming the joint) unless controller.yaml's jerk_limit_tolerance allows
