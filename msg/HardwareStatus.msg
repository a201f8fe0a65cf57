# Bridge hardware -> trajectory_server (design.md "Bridge"), published by sim_hardware and
# ethercat_master on hardware/status.
Header header
string hardware           # "sim" or "ethercat"
uint64 cycle              # bus cycle being played now
float64 period            # s, nominal bus cycle period
uint32 buffer_depth       # setpoints queued after the current cycle
uint64 trajectory_id      # trajectory_id of the setpoint played this cycle (0 = holding)
bool moving               # commanded velocity non-zero
bool underrun             # true from an underrun stop until the next chunk arrives
uint64 underrun_count
bool fault                # a fault stopped the motion; trajectory_server aborts its goal
string fault_message      # names the slave/joint and the cause
string[] joint_names
float64[] position        # rad, joint_names order: measured in `cycle` (stamped header.stamp); pairs a
                          # measurement with the setpoint row of the same cycle (empty: not reported)
string[] drive_states     # CiA 402 state per joint (e.g. OPERATION_ENABLED, FAULT)
uint16[] drive_error_codes  # CiA 402 0x603F per joint
uint8[] slave_al_states   # EtherCAT AL state per slave (1 INIT, 2 PRE-OP, 4 SAFE-OP, 8 OP); empty for sim
uint16[] slave_al_status_codes
uint64 lost_frames        # frames with a wrong working counter or no answer
uint64 deadline_misses
float64 cycle_period_mean # s, measured
float64 cycle_period_p99  # s
float64 cycle_period_max  # s
float64 cycle_jitter_max  # s, max |period - nominal|
# One time base: the cycle counter above is the clock of execution. Rows of a chunk are played at
# first_cycle + cycle_offset (a late start from rest delays the trajectory instead of cutting it).
int64 cycle_offset
# The last few trajectories started (oldest first, same index in the three arrays):
uint64[] started_trajectory_ids
uint64[] started_first_cycles   # SetpointChunk.first_cycle of its first chunk (what the server asked)
uint64[] started_cycles         # cycle at which the hardware really played its row 0
# Delivery margin of moving chunks, cycles: first_cycle + cycle_offset minus the next cycle to be
# played when the chunk arrived (>= 0 in time, < 0 late). Minimum since start and the last chunk.
int64 delivery_margin_min
int64 delivery_margin_last
# Gaps of the cyclic exchange (time between consecutive cycles with valid process data; for sim,
# between consecutive simulated cycles): counts above 2 ms and 10 ms and the longest, s.
uint64 gaps_over_2ms
uint64 gaps_over_10ms
float64 longest_gap
