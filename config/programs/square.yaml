# A robot program for `rosrun industrial_motion move program config/programs/square.yaml` (format:
# src/industrial_motion/planning/program.py; m, rad, m/s): from a start configuration (the move tool runs a
# PTP there first when the robot is elsewhere), three sides of a square in the y-z plane (LIN, the first two
# corners blended with 20 mm, a stop at the third) and a half circle back up (CIRC). The program is planned
# as one motion sequence and executed as one trajectory.
start: [0.3, 0.2, 0.1, 0.0, 0.5, 0.0]
items:
  - {type: LIN, offset: [0.0, 0.1, 0.0], speed: 0.2, blend_radius: 0.02}
  - {type: LIN, offset: [0.0, 0.0, -0.1], speed: 0.2, blend_radius: 0.02}
  - {type: LIN, offset: [0.0, -0.1, 0.0], speed: 0.2}
  - {type: CIRC, offset: [0.0, 0.0, 0.1], interim_offset: [0.0, -0.05, 0.05], speed: 0.1}
