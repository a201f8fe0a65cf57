# EtherCAT master (src/industrial_motion/ethercat/config.py documents every key; SI units).
# The six CiA 402 drives of the arm in bus order; matches config/virtual_drives.yaml, so
# `roslaunch industrial_motion ethercat.launch virtual:=true` runs against the emulated chain.
# For real drives: set interface to the NIC, vendor_id / product_code / gear_ratio /
# encoder_counts_per_rev / direction / home_offset_counts from the drive and arm data sheets.
interface: ecat0            # overridden by the launch file (arg interface, or the veth end)
cycle_period: 0.001         # s, bus cycle = SYNC0 period = 0x60C2
distributed_clocks:
  enabled: true
  sync0_shift: 0.0005       # s, SYNC0 fires this long after the frame passes (half a cycle)
bus_timeout: 0.2            # s without valid process data -> fault; shorter gaps (host stalls, late or lost
                            # frames) are counted in hardware/status, never a fault. Above the longest silence
                            # of the host (virtual drives on a shared 2-core VM: 55 ms under stress-ng, 69 ms
                            # seen in CI); 10-50 ms on a PREEMPT_RT host with an isolated CPU and real drives.
sm_watchdog: 0.5            # s, process-data watchdog written to every slave (ESC 0x0420): a drive without
                            # outputs this long leaves OP on its own; always > bus_timeout
receive_timeout: 0.0007     # s, wait for the process-data frame
poll_receive: true          # non-blocking socket: a lost frame costs receive_timeout, not a 4 ms jiffy
state_timeout: 5.0          # s, INIT -> PRE-OP -> SAFE-OP -> OP
enable_timeout: 2.0         # s, CiA 402 enable sequence
encoder_frozen_cycles: 20   # cycles with a constant 0x6064 while the target moves ...
encoder_frozen_min_counts: 50   # ... by at least this many counts -> "encoder frozen"
spin_margin: 0.0            # s, busy-wait before each deadline (0: clock_nanosleep only)
realtime_priority: 80       # SCHED_FIFO priority of the cycle thread when permitted (0: off)
step_limit_margin: 0.05     # setpoint step refused above max_velocity * period * (1 + margin)

drive_defaults:
  encoder_counts_per_rev: 1048576   # 20-bit absolute encoder
  gear_ratio: 100                   # motor revolutions per joint revolution
  direction: 1
  home_offset_counts: 0
  following_error_window_counts: 1700000  # 0x6065, = 0.102 rad at the joint (lag v / Kp at 7.33 rad/s, 20 Hz loop: 0.058 rad)
  rx_pdo:
    index: 0x1600
    entries:
      - [0x6040, 0, 16]   # controlword
      - [0x607A, 0, 32]   # target position
  tx_pdo:
    index: 0x1A00
    entries:
      - [0x6041, 0, 16]   # statusword
      - [0x6064, 0, 32]   # position actual value
      - [0x606C, 0, 32]   # velocity actual value
      - [0x603F, 0, 16]   # error code
      - [0x60F4, 0, 32]   # following error actual value
      - [0x6061, 0, 8]    # modes of operation display (checked = 8 before running)
  startup_sdos:           # written after the PDO remap, 0x6060 = 8, 0x60C2 and 0x6065
    - {index: 0x1C32, subindex: 1, type: u16, value: 2, description: "SM2 sync mode = DC SYNC0 (ETG.1020)"}

slaves:
  - {name: j1_drive, vendor_id: 0x56445256, product_code: 0x00000402, joint: joint_1}
  - {name: j2_drive, vendor_id: 0x56445256, product_code: 0x00000402, joint: joint_2}
  - {name: j3_drive, vendor_id: 0x56445256, product_code: 0x00000402, joint: joint_3}
  - {name: j4_drive, vendor_id: 0x56445256, product_code: 0x00000402, joint: joint_4}
  - {name: j5_drive, vendor_id: 0x56445256, product_code: 0x00000402, joint: joint_5}
  - {name: j6_drive, vendor_id: 0x56445256, product_code: 0x00000402, joint: joint_6}
