<?xml version="1.0"?>
<!--
  The simulated base (mecanum_sim) and the driver (mecanum_driver) on it: cmd_vel in,
  odom, /tf and ground_truth out, as on a robot.
    ros2 launch mecanum_base sim.launch.xml namespace:=robot1 real_time_factor:=2.0
  Time: with use_sim_time:=true (the default) the sim owns the time: it publishes /clock,
  running at real_time_factor, and follows no clock itself; the driver follows /clock, and so
  must every node you add (use_sim_time:=true, as with any simulator). With
  use_sim_time:=false both run on the wall clock and real_time_factor has no effect.
  Needs a ROS 2 install (the launch and launch_ros packages); see docs/launch.md.
-->
<launch>
  <arg name="namespace" default=""
       description="ROS namespace of both nodes and their topics; also the tf frame prefix"/>
  <arg name="use_sim_time" default="true"
       description="true: the sim publishes /clock and the driver follows it; false: wall clock"/>
  <arg name="real_time_factor" default="1.0"
       description="simulated seconds per wall second with use_sim_time; 0: as fast as it can"/>
  <arg name="params_file" default="$(find-pkg-share mecanum_base)/config/mecanum_base.yaml"
       description="parameter file of both nodes"/>
  <arg name="calibration_file" default=""
       description="the driver's calibration (the file mecanum_calibrate writes), loaded after params_file; empty: none"/>
  <arg name="tf_frame_prefix" default="$(var namespace)"
       description="frame namespace of odom and base_link: robot1 gives robot1/odom"/>

  <arg name="follow" default="false"
       description="true: also start mecanum_follow (a nav_msgs/Path on path, cmd_vel out)"/>
  <arg name="pose_topic" default="odom"
       description="the follower's pose source: odom, ground_truth (sim) or a motion capture"/>
  <node pkg="mecanum_base" exec="mecanum_sim" name="mecanum_sim"
        namespace="$(var namespace)" output="screen">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="false"/>
    <param name="publish_clock" value="$(var use_sim_time)"/>
    <param name="real_time_factor" value="$(var real_time_factor)"/>
    <!-- The trailing '/': see driver.launch.xml. -->
    <param name="tf_frame_prefix" value="$(var tf_frame_prefix)/"/>
  </node>

  <node pkg="mecanum_base" exec="mecanum_driver" name="mecanum_driver"
        namespace="$(var namespace)" output="screen">
    <param from="$(var params_file)"/>
    <!-- The calibration after the main file, so its values win; without one, the main file
         again (the same values): launch has no condition on a <param>. ('_' before both
         sides: launch's parser reads an empty quoted argument '' as the text "[]".) -->
    <param from="$(if $(equals '_$(var calibration_file)' '_') $(var params_file) $(var calibration_file))"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <param name="tf_frame_prefix" value="$(var tf_frame_prefix)/"/>
  </node>

  <node pkg="mecanum_base" exec="mecanum_follow" name="mecanum_follow"
        namespace="$(var namespace)" output="screen" if="$(var follow)">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <param name="pose_topic" value="$(var pose_topic)"/>
  </node>
</launch>
