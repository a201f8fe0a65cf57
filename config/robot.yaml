# ABB IRB 120: planning group, limits and servo period (SI units: m, rad, s).
# Read by industrial_motion.model.robot.load_robot together with urdf/irb120.urdf.
robot_name: abb_irb120
urdf: urdf/irb120.urdf

# MoveIt SRDF-style chain group: joints are the movable joints from base_link to tool0.
planning_group:
  name: manipulator
  base_link: base_link
  tip_link: tool0

# MoveIt joint_limits.yaml form.  max_velocity: ABB product specification IRB 120,
# "Robot motion" (250, 250, 250, 320, 320, 420 deg/s), identical to the URDF <limit velocity>.
# max_acceleration: ABB publishes no joint accelerations.  Engineering value: every joint
# reaches its maximum speed in T_ACC = 0.2 s, a = v_max / 0.2 s.  Check against what ABB does
# publish (max TCP acceleration 28 m/s^2, TCP 0 -> 1 m/s in 0.07 s): joint 1 at full reach
# (0.58 m) then gives 21.8 rad/s^2 * 0.58 m = 12.7 m/s^2 at the TCP, well inside 28 m/s^2, so
# a real IRB 120 meets these values at rated payload; the 1 kHz quintic interpolation and the
# drive model see accelerations a real arm can follow.
# max_jerk (MoveIt 2 joint_limits form): not published either.  Engineering value: the
# acceleration rises from 0 to its limit in T_JERK = 0.04 s, j = a_max / 0.04 s; a ramp that
# long puts the acceleration's spectrum below 25 Hz, under the first structural modes of an
# arm of this size, so a jerk-limited plan does not ring the structure.
joint_limits:
  joint_1: {has_velocity_limits: true, max_velocity: 4.36332, has_acceleration_limits: true, max_acceleration: 21.8166, has_jerk_limits: true, max_jerk: 545.4}
  joint_2: {has_velocity_limits: true, max_velocity: 4.36332, has_acceleration_limits: true, max_acceleration: 21.8166, has_jerk_limits: true, max_jerk: 545.4}
  joint_3: {has_velocity_limits: true, max_velocity: 4.36332, has_acceleration_limits: true, max_acceleration: 21.8166, has_jerk_limits: true, max_jerk: 545.4}
  joint_4: {has_velocity_limits: true, max_velocity: 5.58505, has_acceleration_limits: true, max_acceleration: 27.9253, has_jerk_limits: true, max_jerk: 698.1}
  joint_5: {has_velocity_limits: true, max_velocity: 5.58505, has_acceleration_limits: true, max_acceleration: 27.9253, has_jerk_limits: true, max_jerk: 698.1}
  joint_6: {has_velocity_limits: true, max_velocity: 7.33038, has_acceleration_limits: true, max_acceleration: 36.6519, has_jerk_limits: true, max_jerk: 916.3}

# Pilz industrial motion planner cartesian_limits.yaml form (max_trans_dec is negative there).
# max_trans_vel / max_trans_acc: ABB product specification IRB 120, "Performance":
# max TCP velocity 6.2 m/s, max TCP acceleration 28 m/s^2; deceleration taken equal to it.
# max_rot_vel: not published; the slowest wrist axis speed (axes 4 and 5, 320 deg/s).
# max_trans_jerk (not in Pilz's file; the jerk-limited LIN/CIRC timing): the same 0.04 s rule,
# 28 m/s^2 / 0.04 s.
cartesian_limits:
  max_trans_vel: 6.2
  max_trans_acc: 28.0
  max_trans_dec: -28.0
  max_rot_vel: 5.58505
  max_trans_jerk: 700.0

# EtherCAT / fine-interpolation cycle (DC SYNC0 period), s.
servo_period: 0.001
