<!--
  Test model: posa's models/hopper.xml with a longer thigh, for the
  xml_file option's tests (tests/test_locomotion_options.cpp).

  Changed from models/hopper.xml, everything else as there:
    - thigh 0.55 m instead of 0.45 m: thigh_geom runs from 0 to -0.55 and
      the leg body sits at -0.8 (so the knee, leg_joint at +0.25 in the leg
      frame, stays at the thigh's lower end);
    - the torso starts 0.1 m higher (torso pos z and rootz ref 1.35, the
      slide joints' pos -1.35), so the foot starts where it did, just above
      the floor.
  Same generalized coordinates (nq 6, nv 6, nu 3); the thigh is heavier.
-->
<mujoco model="hopper_long_thigh">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>

  <default>
    <joint limited="true" armature="1" damping="1"/>
    <geom contype="1" conaffinity="1" condim="1" margin="0.001"
          solref="0.02 1" solimp="0.8 0.8 0.01" friction="0.9 0.005 0.0001"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="200"/>
    <!-- planar root: unlimited, no armature/damping -->
    <default class="root">
      <joint limited="false" armature="0" damping="0" stiffness="0"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="20 20 0.125" condim="3" friction="1 0.005 0.0001"/>

    <body name="torso" pos="0 0 1.35">
      <joint name="rootx" class="root" type="slide" axis="1 0 0" pos="0 0 -1.35"/>
      <joint name="rootz" class="root" type="slide" axis="0 0 1" pos="0 0 -1.35" ref="1.35"/>
      <joint name="rooty" class="root" type="hinge" axis="0 1 0" pos="0 0 0"/>
      <geom name="torso_geom" type="capsule" size="0.05" fromto="0 0 0.2  0 0 -0.2"/>

      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" type="hinge" axis="0 -1 0" pos="0 0 0" range="-150 0"/>
        <geom name="thigh_geom" type="capsule" size="0.05" fromto="0 0 0  0 0 -0.55"/>

        <body name="leg" pos="0 0 -0.8">
          <joint name="leg_joint" type="hinge" axis="0 -1 0" pos="0 0 0.25" range="-150 0"/>
          <geom name="leg_geom" type="capsule" size="0.04" fromto="0 0 0.25  0 0 -0.25"/>

          <body name="foot" pos="0.13 0 -0.35">
            <joint name="foot_joint" type="hinge" axis="0 -1 0" pos="-0.13 0 0.1" range="-45 45"/>
            <geom name="foot_geom" type="capsule" size="0.06" fromto="-0.26 0 0.1  0.13 0 0.1"
                  friction="2 0.005 0.0001"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="thigh" joint="thigh_joint"/>
    <motor name="leg" joint="leg_joint"/>
    <motor name="foot" joint="foot_joint"/>
  </actuator>
</mujoco>
