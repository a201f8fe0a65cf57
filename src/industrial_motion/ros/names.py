"""ROS names several nodes and tools share (no rospy needed to read them)."""

#: Namespace of the FollowJointTrajectory action (ros_control's ``<controller>/follow_joint_trajectory``).
DEFAULT_ACTION_NS = "arm_controller/follow_joint_trajectory"
