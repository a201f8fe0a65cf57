<?xml version="1.0"?>
<!-- The paper's experiment end to end (§V, Fig. 8): the whole stack (bringup.launch), a rosbag of the
     set and actual values, optionally rviz (with the snapshot node, which publishes the scene and the
     executed path for it), and the demo node that runs PTP (around the box) -> LIN -> CIRC -> PTP to the
     program's start -> the blended sequence (config/programs/rectangle_circ.yaml) -> PTP home.
     Nothing renders while the robot moves: scripts/demo_report draws the snapshots after the run.
     The demo node is required: when it has run every motion the launch shuts down (rosbag gets SIGINT
     and closes the bag).
       roslaunch industrial_motion demo.launch results_dir:=/tmp/run [hardware:=sim|ethercat] [rviz:=true]
     `make demo` (scripts/demo_run) picks the hardware, the results directory and a private master
     port, then writes the plots and report.md / report.html (scripts/demo_report). -->
<launch>
  <arg name="hardware" default="sim"/>
  <arg name="results_dir"/>
  <arg name="rviz" default="false"/>
  <arg name="record" default="true"/>
  <arg name="tcp_speed" default="0.10"/>          <!-- m/s, LIN, CIRC and the sequence's LIN / CIRC -->
  <arg name="program_file" default="$(find industrial_motion)/config/programs/rectangle_circ.yaml"/>  <!-- the blended sequence; "" for none -->
  <arg name="scene_file" default="$(find industrial_motion)/config/scene.yaml"/>
  <!-- hardware:=ethercat: the master's NIC and (ethercat_virtual:=true) the veth peer the virtual drives
       use; the launch creates and removes the pair. For real drives: ethercat_virtual:=false
       ethercat_interface:=<your NIC> (see README "EtherCAT master"). -->
  <arg name="ethercat_virtual" default="true"/>
  <arg name="ethercat_interface" default="demoecm"/>
  <arg name="ethercat_drives_interface" default="demoecs"/>

  <include file="$(find industrial_motion)/launch/bringup.launch">
    <arg name="hardware" value="$(arg hardware)"/>
    <arg name="scene_file" value="$(arg scene_file)"/>
    <arg name="ethercat_virtual" value="$(arg ethercat_virtual)"/>
    <arg name="ethercat_interface" value="$(arg ethercat_interface)"/>
    <arg name="ethercat_drives_interface" value="$(arg ethercat_drives_interface)"/>
  </include>

  <!-- set (hardware/setpoints: the 1 kHz chunks) and actual (joint_states) values, bus status, every measured
       bus cycle period (hardware/cycle_periods), controller state -->
  <!-- results_dir is made first (rosbag cannot open its bag in a directory that does not exist) -->
  <node if="$(arg record)" pkg="rosbag" type="record" name="demo_record" output="log"
        launch-prefix="bash -c 'mkdir -p &quot;$(arg results_dir)&quot; &amp;&amp; exec &quot;$0&quot; &quot;$@&quot;'"
        args="--tcpnodelay -O $(arg results_dir)/demo.bag joint_states hardware/setpoints hardware/status hardware/cycle_periods trajectory_server/state"/>

  <node if="$(arg rviz)" pkg="industrial_motion" type="snapshot" name="snapshot" output="log">
    <param name="output_dir" value="$(arg results_dir)/snapshots"/>
    <param name="scene" value="$(arg scene_file)"/>
    <param name="width" value="800"/>
    <param name="height" value="600"/>
    <rosparam param="eye">[1.45, -0.55, 1.05]</rosparam>
    <rosparam param="target">[0.33, 0.0, 0.30]</rosparam>
  </node>

  <include if="$(arg rviz)" file="$(find industrial_motion)/launch/rviz.launch"/>

  <node pkg="industrial_motion" type="demo" name="demo" output="screen" required="true">
    <param name="results_dir" value="$(arg results_dir)"/>
    <param name="scene_file" value="$(arg scene_file)"/>
    <param name="tcp_speed" value="$(arg tcp_speed)"/>
    <param name="program_file" value="$(arg program_file)"/>
  </node>
</launch>
