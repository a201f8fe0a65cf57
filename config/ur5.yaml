# Universal Robots UR5 (CB3): the second robot, which has no spherical wrist, so that the
# tests prove nothing assumes the default robot.  SI units (m, rad, s).
robot_name: ur5
urdf: urdf/ur5.urdf

planning_group:
  name: manipulator
  base_link: base_link
  tip_link: tool0

# MoveIt joint_limits.yaml form.  max_velocity: UR5 technical specification, all joints
# 180 deg/s.  max_acceleration: UR publishes no joint accelerations; same engineering rule as
# for the IRB 120 (maximum speed reached in 0.2 s): 3.14159 / 0.2 = 15.708 rad/s^2.
# max_jerk: the IRB 120's rule, acceleration limit reached in 0.04 s: 15.708 / 0.04 rad/s^3.
joint_limits:
  shoulder_pan_joint:  {has_velocity_limits: true, max_velocity: 3.14159, has_acceleration_limits: true, max_acceleration: 15.708, has_jerk_limits: true, max_jerk: 392.7}
  shoulder_lift_joint: {has_velocity_limits: true, max_velocity: 3.14159, has_acceleration_limits: true, max_acceleration: 15.708, has_jerk_limits: true, max_jerk: 392.7}
  elbow_joint:         {has_velocity_limits: true, max_velocity: 3.14159, has_acceleration_limits: true, max_acceleration: 15.708, has_jerk_limits: true, max_jerk: 392.7}
  wrist_1_joint:       {has_velocity_limits: true, max_velocity: 3.14159, has_acceleration_limits: true, max_acceleration: 15.708, has_jerk_limits: true, max_jerk: 392.7}
  wrist_2_joint:       {has_velocity_limits: true, max_velocity: 3.14159, has_acceleration_limits: true, max_acceleration: 15.708, has_jerk_limits: true, max_jerk: 392.7}
  wrist_3_joint:       {has_velocity_limits: true, max_velocity: 3.14159, has_acceleration_limits: true, max_acceleration: 15.708, has_jerk_limits: true, max_jerk: 392.7}

# Pilz cartesian_limits.yaml form.  max_trans_vel: UR5 specification "typical tool speed
# 1 m/s".  Accelerations not published: engineering value 2.5 m/s^2 (tool speed reached in
# 0.4 s), deceleration equal.  max_rot_vel: the joint speed, 180 deg/s.  max_trans_jerk:
# 2.5 m/s^2 reached in 0.04 s.
cartesian_limits:
  max_trans_vel: 1.0
  max_trans_acc: 2.5
  max_trans_dec: -2.5
  max_rot_vel: 3.14159
  max_trans_jerk: 62.5

servo_period: 0.001
