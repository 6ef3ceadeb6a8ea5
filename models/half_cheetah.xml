<!--
  posa model: half_cheetah (planar two-legged runner).

  Reproduces the physical figures of the Gymnasium v4 HalfCheetah benchmark
  model:
    nq 9, nv 9, nu 6; total body mass 14.0 kg (mass from geometry, rescaled
    to a 14 kg total); motor gears 120 90 60 120 60 30 (bthigh bshin bfoot
    fthigh fshin ffoot), control range [-1, 1];
    timestep 0.01 s, Euler integrator (env frame skip 5), gravity -9.81.
  Generalized coordinates, in order: rootx, rootz, rooty (planar root),
  bthigh, bshin, bfoot, fthigh, fshin, ffoot.
  Leg joints are springs: stiffness 240 180 120 180 120 60 and damping
  6 4.5 3 4.5 3 1.5 (same order), armature 0.1, soft limits
  (solimplimit 0 0.8 0.03). Body geoms collide only with the floor
  (conaffinity 0), friction 0.4.
  Angles are in radians; coordinates local to the parent body.
-->
<mujoco model="half_cheetah">
  <compiler angle="radian" inertiafromgeom="true" settotalmass="14"/>
  <option timestep="0.01" gravity="0 0 -9.81"/>

  <default>
    <joint limited="true" armature="0.1" damping="0.01" stiffness="8"
           solreflimit="0.02 1" solimplimit="0 0.8 0.03"/>
    <geom material="self" type="capsule" contype="1" conaffinity="0" condim="3" friction="0.4 0.1 0.1"
          solref="0.02 1" solimp="0 0.8 0.01"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
    <default class="root">
      <joint limited="false" armature="0" damping="0" stiffness="0"/>
    </default>
    <default class="leg">
      <joint type="hinge" axis="0 1 0" pos="0 0 0"/>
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
    <geom name="floor" material="floor" type="plane" size="40 40 40" conaffinity="1"/>

    <body name="torso" pos="0 0 0.7">
      <joint name="rootx" class="root" type="slide" axis="1 0 0" pos="0 0 0"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1" pos="0 0 0"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0" pos="0 0 0"/>
      <geom name="torso" size="0.046" fromto="-0.5 0 0  0.5 0 0"/>
      <geom name="head" size="0.046 0.15" pos="0.6 0 0.1" axisangle="0 1 0 0.87"/>

      <!-- back leg -->
      <body name="bthigh" pos="-0.5 0 0">
        <joint name="bthigh" class="leg" range="-0.52 1.05" stiffness="240" damping="6"/>
        <geom name="bthigh" size="0.046 0.145" pos="0.1 0 -0.13" axisangle="0 1 0 -3.8"/>
        <body name="bshin" pos="0.16 0 -0.25">
          <joint name="bshin" class="leg" range="-0.785 0.785" stiffness="180" damping="4.5"/>
          <geom name="bshin" size="0.046 0.15" pos="-0.14 0 -0.07" axisangle="0 1 0 -2.03"/>
          <body name="bfoot" pos="-0.28 0 -0.14">
            <joint name="bfoot" class="leg" range="-0.4 0.785" stiffness="120" damping="3"/>
            <geom name="bfoot" size="0.046 0.094" pos="0.03 0 -0.097" axisangle="0 1 0 -0.27"/>
          </body>
        </body>
      </body>

      <!-- front leg -->
      <body name="fthigh" pos="0.5 0 0">
        <joint name="fthigh" class="leg" range="-1 0.7" stiffness="180" damping="4.5"/>
        <geom name="fthigh" size="0.046 0.133" pos="-0.07 0 -0.12" axisangle="0 1 0 0.52"/>
        <body name="fshin" pos="-0.14 0 -0.24">
          <joint name="fshin" class="leg" range="-1.2 0.87" stiffness="120" damping="3"/>
          <geom name="fshin" size="0.046 0.106" pos="0.065 0 -0.09" axisangle="0 1 0 -0.6"/>
          <body name="ffoot" pos="0.13 0 -0.18">
            <joint name="ffoot" class="leg" range="-0.5 0.5" stiffness="60" damping="1.5"/>
            <geom name="ffoot" size="0.046 0.07" pos="0.045 0 -0.07" axisangle="0 1 0 -0.6"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120"/>
    <motor name="bshin" joint="bshin" gear="90"/>
    <motor name="bfoot" joint="bfoot" gear="60"/>
    <motor name="fthigh" joint="fthigh" gear="120"/>
    <motor name="fshin" joint="fshin" gear="60"/>
    <motor name="ffoot" joint="ffoot" gear="30"/>
  </actuator>
</mujoco>
