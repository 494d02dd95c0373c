<!--
  The world for the fetch-and-deliver task: Pepper (pepper.xml), a floor, a table, a light
  textured box to grasp, a walking person (a mocap body moved by sim/person.py), lights and a
  third-person camera. World coordinates: z up; the robot starts near the origin facing +x.

  Figures: the box is 0.045 x 0.045 x 0.100 m, 0.06 kg (Pepper lifts at most 0.3 kg, thesis
  chapter 3); the table top is 0.70 m high so Pepper's right hand reaches a box standing on it.
  The box texture is a cube texture: sim/world.py swaps the builtin checker below for
  sim/assets/box_texture.png when that file exists.
-->
<mujoco model="pepper_scene">
  <include file="pepper.xml"/>

  <statistic center="0.6 0 0.7" extent="2.0"/>

  <visual>
    <!-- no shadow map: a 4096 map costs ~55 ms per 320x240 frame with llvmpipe, none ~3-5 ms -->
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="0.01" zfar="20"/>
    <global offwidth="640" offheight="480"/>
  </visual>

  <default>
    <default class="world">
      <!-- world objects touch each other (1 & 3) and the robot (contype 2) -->
      <geom contype="1" conaffinity="3" condim="4" friction="1.0 0.02 0.001"/>
    </default>
    <default class="person">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.55 0.6 0.65" rgb2="0.2 0.22 0.25"
             width="64" height="64"/>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.42 0.42 0.40" rgb2="0.36 0.36 0.34"
             width="256" height="256"/>
    <!-- 8 checker textures per metre, as MuJoCo maps them on an infinite plane -->
    <material name="floor" texture="floor_tex" texrepeat="8 8" texuniform="true" reflectance="0"
              specular="0.1"/>
    <!-- neutral medium grey: no hue of its own, so the box detector segments the faces by hue -->
    <material name="table_top" rgba="0.5 0.5 0.5 1" specular="0.1" shininess="0.1"/>
    <material name="table_leg" rgba="0.25 0.22 0.2 1"/>
    <texture name="box_tex" type="cube" builtin="checker" rgb1="0.9 0.1 0.1" rgb2="0.95 0.95 0.9"
             width="64" height="64" mark="edge" markrgb="0.05 0.05 0.05"/>
    <material name="box" texture="box_tex" specular="0.1" shininess="0.1"/>
    <material name="shirt" rgba="0.2 0.35 0.6 1" specular="0.05"/>
    <material name="trousers" rgba="0.15 0.15 0.2 1" specular="0.05"/>
    <material name="skin" rgba="0.85 0.68 0.55 1" specular="0.05"/>
  </asset>

  <worldbody>
    <light name="key" pos="0.5 -1.0 3.0" dir="0.1 0.3 -1" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"
           directional="false" castshadow="false"/>
    <light name="fill" pos="-1.5 1.5 2.5" dir="0.5 -0.5 -1" diffuse="0.35 0.35 0.35" specular="0 0 0"
           castshadow="false"/>
    <!-- 40 x 40 m, drawn in 0.8 m cells (twice the third size number: MuJoCo's makePlane; a
         plane collides as an infinite one whatever its size; MuJoCo draws at most 200 x 200
         cells, the per-vertex lighting wants them small). Drawing it as 8 m tiles that the
         view culling drops saved ~0.3 ms of CPU a bottom-camera frame and cost as much in
         culling: the floor's cost is its pixels, not its vertices (issue #17). An
         infinite plane is drawn as 200 x 200 cells around the camera whatever its spacing, and
         so was the 80 x 80 m floor before: 100 x 100 cells cost the bottom camera 6.5 ms a
         320x240 frame against 17 ms on a loaded 2-core machine (llvmpipe transforms every
         vertex of the plane, seen or not), with the same pixels within 1 DN where the floor was
         (issue #17). The walks stay within 9 m of the centre (sim/person.py), the sky shows
         beyond 20 m, near the horizon of the top camera -->
    <geom name="floor" class="world" type="plane" size="20 20 0.4" material="floor"/>

    <!-- table: 0.80 (x) x 1.60 (y) m top, 0.04 m thick, top surface at z = 0.70 m; legs at the
         corners (5 cm in). 1.60 m wide so that the base (0.22 m radius), standing where it grasps
         a box anywhere in WorldConfig's box ranges, keeps >= 5 cm from every leg; under the top the
         base fits (its top is 0.31 m high) -->
    <body name="table" pos="1.05 0 0">
      <geom name="table_top" class="world" type="box" size="0.4 0.8 0.02" pos="0 0 0.68"
            material="table_top"/>
      <geom name="table_leg_fl" class="world" type="box" size="0.025 0.025 0.33" pos="0.35 0.75 0.33"
            material="table_leg"/>
      <geom name="table_leg_fr" class="world" type="box" size="0.025 0.025 0.33" pos="0.35 -0.75 0.33"
            material="table_leg"/>
      <geom name="table_leg_nl" class="world" type="box" size="0.025 0.025 0.33" pos="-0.35 0.75 0.33"
            material="table_leg"/>
      <geom name="table_leg_nr" class="world" type="box" size="0.025 0.025 0.33" pos="-0.35 -0.75 0.33"
            material="table_leg"/>
      <site name="table_top" pos="0 0 0.70"/>
    </body>

    <!-- the box o: frame at its centre, axes along its edges; 0.045 x 0.045 x 0.100 m, 0.06 kg -->
    <body name="box" pos="0.75 -0.15 0.75">
      <freejoint name="box_free"/>
      <geom name="box" class="world" type="box" size="0.0225 0.0225 0.05" mass="0.06" material="box"
            friction="1.2 0.02 0.001" solref="0.004 1" solimp="0.95 0.99 0.001"/>
      <site name="box" group="5"/>
    </body>

    <!-- a person (~1.70 m) made of primitives; moved as a mocap body, frame p on the floor
         between the feet, x forward (walking direction), z up -->
    <body name="person" mocap="true" pos="3.0 1.5 0">
      <geom class="person" type="capsule" size="0.07" fromto="0 0.1 0.08 0 0.1 0.85" material="trousers"/>
      <geom class="person" type="capsule" size="0.07" fromto="0 -0.1 0.08 0 -0.1 0.85" material="trousers"/>
      <geom class="person" type="box" size="0.1 0.05 0.04" pos="0.04 0.1 0.04" material="trousers"/>
      <geom class="person" type="box" size="0.1 0.05 0.04" pos="0.04 -0.1 0.04" material="trousers"/>
      <geom class="person" type="ellipsoid" size="0.13 0.2 0.32" pos="0 0 1.18" material="shirt"/>
      <geom class="person" type="capsule" size="0.05" fromto="0 0.25 1.42 0.02 0.27 0.85" material="shirt"/>
      <geom class="person" type="capsule" size="0.05" fromto="0 -0.25 1.42 0.02 -0.27 0.85" material="shirt"/>
      <geom class="person" type="capsule" size="0.05" fromto="0 0 1.45 0 0 1.52" material="skin"/>
      <geom class="person" type="sphere" size="0.105" pos="0 0 1.595" material="skin"/>
      <site name="person" group="5"/>
    </body>

    <camera name="overview" pos="-0.5 -1.9 1.8" mode="targetbody" target="table"/>
  </worldbody>
</mujoco>
