<!--
  posa model: walker2d (planar biped).

  Reproduces the physical figures of the Gymnasium v4 Walker2d benchmark model:
    nq 9, nv 9, nu 6; total body mass 23.68 kg (capsules, density 1000,
    mass from geometry); motor gears 100 x 6, control range [-1, 1];
    timestep 0.002 s with RK4 (env frame skip 4).
  Generalized coordinates, in order: rootx, rootz, rooty (planar root),
  right leg thigh_joint, leg_joint, foot_joint, then the left leg
  thigh_left_joint, leg_left_joint, foot_left_joint.
  Hip and knee range [-150, 0] deg, ankle [-45, 45] deg; actuated joints
  have armature 0.01 and damping 0.1. Body geoms do not collide with each
  other (conaffinity 0), only with the floor; the left foot has friction 1.9,
  the other body geoms 0.9.
  Coordinates below are local (relative to the parent body frame).
-->
<mujoco model="walker2d">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>

  <default>
    <joint limited="true" armature="0.01" damping="0.1"/>
    <geom material="self" contype="1" conaffinity="0" condim="3" density="1000" friction="0.9 0.1 0.1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="100"/>
    <default class="root">
      <joint limited="false" armature="0" damping="0" stiffness="0"/>
    </default>
  </default>

  <!-- Visual only, for posa record: a sky, a checked floor, colours and the
       headlight. None of it is in mjData (cameras and lights would be, and
       checkpoints save mjData whole), so the dynamics and saved states are
       as they were. The camera that tracks the torso is posa's own. -->
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1"/>
    <quality offsamples="0"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.45 0.6 0.75" rgb2="0.05 0.05 0.1"
             width="256" height="256"/>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.35 0.42 0.5" rgb2="0.22 0.27 0.33"
             width="256" height="256" mark="edge" markrgb="0.4 0.45 0.5"/>
    <material name="floor" texture="checker" texrepeat="40 40"/>
    <material name="self" rgba="0.85 0.6 0.35 1"/>
  </asset>

  <worldbody>
    <geom name="floor" material="floor" type="plane" size="40 40 40" conaffinity="1" friction="0.7 0.1 0.1"/>

    <body name="torso" pos="0 0 1.25">
      <joint name="rootx" class="root" type="slide" axis="1 0 0" pos="0 0 -1.25"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1" pos="0 0 -1.25" ref="1.25"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0" pos="0 0 0"/>
      <geom name="torso_geom" type="capsule" size="0.05" fromto="0 0 0.2  0 0 -0.2"/>

      <!-- right leg -->
      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" type="hinge" axis="0 -1 0" pos="0 0 0" range="-150 0"/>
        <geom name="thigh_geom" type="capsule" size="0.05" fromto="0 0 0  0 0 -0.45"/>
        <body name="leg" pos="0 0 -0.7">
          <joint name="leg_joint" type="hinge" axis="0 -1 0" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_geom" type="capsule" size="0.04" fromto="0 0 0.25  0 0 -0.25"/>
          <body name="foot" pos="0.2 0 -0.35">
            <joint name="foot_joint" type="hinge" axis="0 -1 0" pos="-0.2 0 0.1" range="-45 45"/>
            <geom name="foot_geom" type="capsule" size="0.06" fromto="-0.2 0 0.1  0 0 0.1"/>
          </body>
        </body>
      </body>

      <!-- left leg: same geometry, grippier foot -->
      <body name="thigh_left" pos="0 0 -0.2">
        <joint name="thigh_left_joint" type="hinge" axis="0 -1 0" pos="0 0 0" range="-150 0"/>
        <geom name="thigh_left_geom" type="capsule" size="0.05" fromto="0 0 0  0 0 -0.45"/>
        <body name="leg_left" pos="0 0 -0.7">
          <joint name="leg_left_joint" type="hinge" axis="0 -1 0" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_left_geom" type="capsule" size="0.04" fromto="0 0 0.25  0 0 -0.25"/>
          <body name="foot_left" pos="0.2 0 -0.35">
            <joint name="foot_left_joint" type="hinge" axis="0 -1 0" pos="-0.2 0 0.1" range="-45 45"/>
            <geom name="foot_left_geom" type="capsule" size="0.06" fromto="-0.2 0 0.1  0 0 0.1"
                  friction="1.9 0.1 0.1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="thigh" joint="thigh_joint"/>
    <motor name="leg" joint="leg_joint"/>
    <motor name="foot" joint="foot_joint"/>
    <motor name="thigh_left" joint="thigh_left_joint"/>
    <motor name="leg_left" joint="leg_left_joint"/>
    <motor name="foot_left" joint="foot_left_joint"/>
  </actuator>
</mujoco>
