<!-- ros2 launch gear_rig rig.launch.xml namespace:=rig2 config:=config/scenarios/healthy.yaml
     Simulator and analyser of one rig (no recorder: use rig.launch.py record:=BAG, or
     ros2 run gear_sim recorder -o BAG with the same namespace). Parameters as in
     gear_rig.bringup.rig_nodes and config/rig_nodes.yaml. -->
<launch>
  <arg name="config" default="config/scenarios/index_error_gear1.yaml"/>
  <arg name="namespace" default=""/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="duration_s" default="0.0"/>
  <arg name="window_revolutions" default="8"/>
  <arg name="vibration_window_revolutions" default="8"/>
  <group>
    <push-ros-namespace namespace="$(var namespace)"/>
    <node pkg="gear_analysis" exec="analyzer" name="gear_analyzer" output="screen">
      <env name="OPENBLAS_NUM_THREADS" value="1"/>  <!-- gear_rig.bringup.NODE_ENVIRONMENT -->
      <param name="window_revolutions" value="$(var window_revolutions)"/>
      <param name="vibration_window_revolutions" value="$(var vibration_window_revolutions)"/>
    </node>
    <node pkg="gear_sim" exec="simulator" name="gear_simulator" output="screen">
      <env name="OPENBLAS_NUM_THREADS" value="1"/>
      <param name="config_file" value="$(var config)"/>
      <param name="real_time_factor" value="$(var real_time_factor)"/>
      <param name="duration_s" value="$(var duration_s)"/>
    </node>
  </group>
</launch>
