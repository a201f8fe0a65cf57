# One motion of a sequence (shaped after moveit_msgs/MotionSequenceItem: the motion request + blend_radius).
# The motion fields are those of srv/PlanMotion.srv; frames of goal_pose / circ_aux_point are resolved with
# the sequence's start state. Units SI (m, rad, s).
uint8 PTP = 0
uint8 LIN = 1
uint8 CIRC = 2
uint8 motion_type
string[] goal_joint_names
float64[] goal_joint_positions
geometry_msgs/PoseStamped goal_pose
uint8 AUX_NONE = 0
uint8 AUX_INTERIM = 1
uint8 AUX_CENTER = 2
uint8 circ_aux_mode
geometry_msgs/Point circ_aux_point
float64 tcp_speed             # m/s for LIN/CIRC; 0 = config default
float64 velocity_scaling      # (0, 1]; 0 = 1.0
float64 acceleration_scaling  # (0, 1]; 0 = 1.0
string planner_id             # PTP: OMPL planner name; empty = RRTConnect
float64 planning_time         # s, PTP time limit; 0 = config default
# m: 0 stops at this goal; > 0 passes inside the sphere of this radius about it. The last item's must be 0;
# the radii at both ends of an item must not overlap on its path.
float64 blend_radius
