# A robot program for `rosrun industrial_motion move program config/programs/square.yaml`: a PTP to a
# start configuration, three sides of a square in the y-z plane (LIN) and a half circle back up (CIRC).
# Positions are offsets from the TCP at the start of each motion (relative: true), m; speeds m/s.
# blend_radius is read and ignored for now: each motion stops at its goal.
- {type: ptp, joints: [0.3, 0.2, 0.1, 0.0, 0.5, 0.0]}
- {type: lin, xyz: [0.0, 0.1, 0.0], relative: true, speed: 0.2, blend_radius: 0.02}
- {type: lin, xyz: [0.0, 0.0, -0.1], relative: true, speed: 0.2, blend_radius: 0.02}
- {type: lin, xyz: [0.0, -0.1, 0.0], relative: true, speed: 0.2}
- {type: circ, xyz: [0.0, 0.0, 0.1], interim: [0.0, -0.05, 0.05], relative: true, speed: 0.1}
