# A PlanMotion request (srv/PlanMotion.srv) for `rosservice call`: LIN 5 cm along the tool's y axis from
# the current joint_states, orientation kept, 0.1 m/s, planned only (execute: false) and answered without
# the 1 kHz points (summary_only: true). Send it with
#   rosservice call /motion_planner/plan_motion "$(cat $(rospack find industrial_motion)/config/requests/lin_tool_y.yaml)"
motion_type: 1            # LIN
goal_pose:
  header: {frame_id: tool0}   # a link of the robot: the goal is relative to its pose at the start state
  pose:
    position: {x: 0.0, y: 0.05, z: 0.0}
    orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
tcp_speed: 0.1
execute: false
summary_only: true
