# trajectory_server (industrial_motion.execution.config.ControllerConfig), SI units (s, rad, rad/s).
# Loaded into the node's private namespace by launch/trajectory_server.launch.
start_delay: 0.005           # s, lead of a start from rest over now (a first chunk arriving later only delays the start)
max_start_delay: 0.1         # s, longest lead of a replacement while moving
delivery_margin_target: 0.005  # s, the moving lead is start_delay + this + the worst lateness hardware/status reported
lookahead: 0.3               # s of setpoints kept queued in the hardware (a goal replacement still starts its lead ahead)
chunk_duration: 0.1          # s, refill once less than lookahead - chunk_duration is queued
path_tolerance: 0.1          # rad, default position path tolerance (goal's JointTolerance 0)
goal_tolerance: 0.01         # rad, default position goal tolerance
goal_velocity_tolerance: 0.05  # rad/s, joints must have stopped to this at the goal
goal_time_tolerance: 0.5     # s after the trajectory end to reach the goal tolerance
velocity_limit_tolerance: 0.02      # relative, fine-interpolation check at goal validation
acceleration_limit_tolerance: 0.05  # relative (motion_planner's 1 ms plans pass at 1e-6; sparse clients overshoot)
jerk_limit_tolerance: 0.05          # relative, acceleration change per bus cycle / period against max_jerk
position_limit_tolerance: 1.0e-6    # rad
max_scaling_rate: 2.0        # 1/s, fastest speed-scaling change (further limited by accelerations and jerks)
max_scaling_acceleration: 20.0  # 1/s^2, the speed scaling follows an S-curve (continuous joint accelerations)
start_timeout: 2.0           # s, a goal whose first row the hardware has not reported played this long after it was due is aborted
state_rate: 50.0             # Hz, ~state and action feedback
action_ns: arm_controller/follow_joint_trajectory
