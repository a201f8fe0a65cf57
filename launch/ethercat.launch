<launch>
  <!-- EtherCAT master (pysoem / SOEM, CiA 402 CSP): the hardware side of the bridge.
       virtual:=true   creates a veth pair (interface <-> drives_interface) and runs the six virtual
                       drives on drives_interface (launch/virtual_drives.launch); the master opens
                       interface exactly as a real NIC.
       virtual:=false  the master opens interface, a real NIC cabled to the real drives
                       (edit config/ethercat.yaml: identities, encoder, gear, direction, offsets).
       Needs CAP_NET_RAW (+ CAP_NET_ADMIN to create the veth pair, CAP_SYS_NICE for SCHED_FIFO):
       see README "EtherCAT master". Robot limits: robot_description/robot_config when loaded
       (bringup.launch, description.launch), else the package's IRB 120 files. -->
  <arg name="virtual" default="true"/>
  <arg name="interface" default="ecat0m"/>
  <arg name="drives_interface" default="ecat0s"/>
  <arg name="config" default="$(find industrial_motion)/config/ethercat.yaml"/>
  <arg name="drives_config" default="$(find industrial_motion)/config/virtual_drives.yaml"/>
  <!-- SCHED_FIFO of the drives' bus thread and of their other (rospy) threads: both above the
       master's cycle thread (80), which busy-polls for the reply (poll_receive) and would keep a
       lower-priority emulator on the same core from answering; real drives need no CPU. -->
  <arg name="drives_rt_priority" default="90"/>
  <arg name="drives_process_priority" default="70"/>
  <arg name="bringup_timeout" default="20.0"/>

  <!-- The virtual drives (scripts/virtual_drives, as launch/virtual_drives.launch starts it): the
       bus runs in a child process of the node with no rospy in it (VirtualBusProcess), every thread
       SCHED_FIFO (chrt, inherited), the bus thread above the others. -->
  <node if="$(arg virtual)" pkg="industrial_motion" type="virtual_drives" name="virtual_drives" output="screen"
        required="true" launch-prefix="chrt -f $(arg drives_process_priority)"
        args="--ros --config $(arg drives_config) --interface $(arg drives_interface) --create-veth $(arg interface) --rt $(arg drives_rt_priority)"/>

  <node pkg="industrial_motion" type="ethercat_master" name="ethercat_master" output="screen" required="true">
    <param name="config" value="$(arg config)"/>
    <param name="interface" value="$(arg interface)"/>
    <param name="bringup_timeout" value="$(arg bringup_timeout)"/>
    <param name="joint_state_rate" value="500.0"/>
    <param name="status_rate" value="100.0"/>
  </node>
</launch>
