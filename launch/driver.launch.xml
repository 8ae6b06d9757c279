<?xml version="1.0"?>
<!--
  mecanum_driver alone, for a robot whose ESCs take wheel_commands and give wheel_states.
    ros2 launch mecanum_base driver.launch.xml namespace:=robot1 params_file:=/path/robot1.yaml \
      calibration_file:=/path/robot1_calibration.yaml
  Needs a ROS 2 install (the launch and launch_ros packages); see docs/launch.md.
-->
<launch>
  <arg name="namespace" default=""
       description="ROS namespace of the node and its topics; also the tf frame prefix"/>
  <arg name="use_sim_time" default="false"
       description="true: follow /clock (the robot is a simulator that publishes it)"/>
  <arg name="params_file" default="$(find-pkg-share mecanum_base)/config/mecanum_base.yaml"
       description="parameter file of the driver (one file serves both nodes)"/>
  <arg name="calibration_file" default=""
       description="the driver's calibration (the file mecanum_calibrate writes), loaded after params_file; empty: none"/>
  <arg name="tf_frame_prefix" default="$(var namespace)"
       description="frame namespace of odom and base_link: robot1 gives robot1/odom"/>

  <arg name="follow" default="false"
       description="true: also start mecanum_follow (a nav_msgs/Path on path, cmd_vel out)"/>
  <arg name="pose_topic" default="odom"
       description="the follower's pose source: odom, ground_truth (sim) or a motion capture"/>
  <node pkg="mecanum_base" exec="mecanum_driver" name="mecanum_driver"
        namespace="$(var namespace)" output="screen">
    <param from="$(var params_file)"/>
    <!-- The calibration after the main file, so its values win; without one, the main file
         again (the same values): launch has no condition on a <param>. ('_' before both
         sides: launch's parser reads an empty quoted argument '' as the text "[]".) -->
    <param from="$(if $(equals '_$(var calibration_file)' '_') $(var params_file) $(var calibration_file))"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <!-- The trailing '/' keeps the value a string when the prefix is empty (launch reads a
         value as YAML and refuses an empty one); the node reads '/' as no prefix. -->
    <param name="tf_frame_prefix" value="$(var tf_frame_prefix)/"/>
  </node>

  <node pkg="mecanum_base" exec="mecanum_follow" name="mecanum_follow"
        namespace="$(var namespace)" output="screen" if="$(var follow)">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)"/>
    <param name="pose_topic" value="$(var pose_topic)"/>
  </node>
</launch>
