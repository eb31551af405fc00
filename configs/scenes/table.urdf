<?xml version="1.0"?>
<!-- A table (a top and four legs) and a lamp on a stand, as collision primitives, and a rock on the table (a mesh,
     its convex hull the obstacle), for obstacles_from:
     (configs/panda_table_scene.yaml). The root is the floor under the table's centre. -->
<robot name="table_scene">
  <link name="floor_origin"/>
  <link name="top">
    <collision><origin xyz="0 0 0.38" rpy="0 0 0"/><geometry><box size="0.6 0.9 0.04"/></geometry></collision>
  </link>
  <link name="legs">
    <collision><origin xyz="0.26 0.41 0.18" rpy="0 0 0"/><geometry><cylinder radius="0.02" length="0.36"/></geometry></collision>
    <collision><origin xyz="0.26 -0.41 0.18" rpy="0 0 0"/><geometry><cylinder radius="0.02" length="0.36"/></geometry></collision>
    <collision><origin xyz="-0.26 0.41 0.18" rpy="0 0 0"/><geometry><cylinder radius="0.02" length="0.36"/></geometry></collision>
    <collision><origin xyz="-0.26 -0.41 0.18" rpy="0 0 0"/><geometry><cylinder radius="0.02" length="0.36"/></geometry></collision>
  </link>
  <link name="lamp">
    <collision><origin xyz="-0.05 0.25 0.75" rpy="0 0 0"/><geometry><sphere radius="0.06"/></geometry></collision>
    <collision><origin xyz="-0.05 0.25 0.565" rpy="0 0 0"/><geometry><cylinder radius="0.012" length="0.33"/></geometry></collision>
  </link>
  <link name="rock">
    <collision><origin xyz="0.12 -0.22 0.45" rpy="0 0 0.6"/><geometry><mesh filename="meshes/rock.stl"/></geometry></collision>
  </link>
  <joint name="top_fixed" type="fixed"><parent link="floor_origin"/><child link="top"/></joint>
  <joint name="legs_fixed" type="fixed"><parent link="floor_origin"/><child link="legs"/></joint>
  <joint name="lamp_fixed" type="fixed"><parent link="floor_origin"/><child link="lamp"/></joint>
  <joint name="rock_fixed" type="fixed"><parent link="floor_origin"/><child link="rock"/></joint>
</robot>
