<!--
  Barrett BH-282 three-finger hand, written for mrjax from the published
  kinematics of the BH8 series (Barrett Technology hand manual, "kinematics"):
    a_w = 25 mm   (palm centre to the spread pivots of fingers 1 and 2)
    A1  = 50 mm   (spread pivot to the proximal (inner) joint)
    A2  = 70 mm   (proximal link)
    A3  = 50 mm   (distal link, joint to fingertip)
    D_w = 84 mm   (wrist to palm surface; the palm box below)
  At zero proximal angle a finger lies flat in the palm plane, pointing
  outward (maximum aperture ~ 2 (A1 + A2 + A3) ~ 335 mm as published);
  closing turns it up over the palm.
  Joint ranges: spread 0..pi (shared by fingers 1 and 2, mirrored),
  proximal 0..140 deg (2.443 rad), distal 0..48 deg (0.838 rad); the distal
  link is mounted with a fixed 42 deg inward bend; in normal closing it moves
  1/3 of the proximal travel (140/3 = 46.7 deg, the distal range), and after
  the proximal link stops on contact the TorqueSwitch breakaway lets the
  distal link keep closing (modelled kinematically in mrjax.sim._close).
  Finger widths ~25 mm -> capsule radii 12 mm (proximal) / 10 mm (distal).

  Palm frame (body "palm"): origin at the centre of the palm surface,
  +z = approach axis (out of the palm, along the open fingers),
  +y = towards finger 3 (the "thumb"); fingers 1 and 2 sit at x = -/+ a_w
  on the -y side.  Friction 0.4 (dissertation Ch. 5.1).
  Hand geoms: contype 1 / conaffinity 0, so they collide with an object
  (contype 0 / conaffinity 1) but never with each other.
-->
<mujoco model="barrett_bh282">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <default class="hand">
      <geom contype="1" conaffinity="0" friction="0.4 0.005 0.0001" margin="0" rgba="0.75 0.75 0.78 1"/>
      <joint type="hinge" damping="0.1" armature="0.001" limited="true"/>
    </default>
  </default>
  <worldbody>
    <body name="palm" mocap="true" childclass="hand">
      <geom name="palm" type="box" size="0.045 0.045 0.042" pos="0 0 -0.042" rgba="0.3 0.3 0.32 1"/>
      <!-- finger 1: spread pivot at (-a_w, 0); spread rotates its knuckle -spread about +z -->
      <body name="f1_knuckle" pos="-0.025 0 0">
        <joint name="f1_spread" axis="0 0 -1" range="0 3.14159265"/>
        <body name="f1_base" euler="0 0 -1.57079633">
          <geom name="f1_knuckle" type="capsule" fromto="0.012 0 0.012 0.05 0 0.012" size="0.012"/>
          <body name="f1_prox" pos="0.05 0 0.012">
            <joint name="f1_prox" axis="0 -1 0" range="0 2.44346095"/>
            <geom name="f1_prox" type="capsule" fromto="0 0 0 0.07 0 0" size="0.012"/>
            <body name="f1_dist" pos="0.07 0 0" euler="0 -0.73303829 0">
              <joint name="f1_dist" axis="0 -1 0" range="0 0.83775804"/>
              <geom name="f1_dist" type="capsule" fromto="0 0 0 0.04 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <!-- finger 2: spread pivot at (+a_w, 0); spread rotates its knuckle +spread about +z -->
      <body name="f2_knuckle" pos="0.025 0 0">
        <joint name="f2_spread" axis="0 0 1" range="0 3.14159265"/>
        <body name="f2_base" euler="0 0 -1.57079633">
          <geom name="f2_knuckle" type="capsule" fromto="0.012 0 0.012 0.05 0 0.012" size="0.012"/>
          <body name="f2_prox" pos="0.05 0 0.012">
            <joint name="f2_prox" axis="0 -1 0" range="0 2.44346095"/>
            <geom name="f2_prox" type="capsule" fromto="0 0 0 0.07 0 0" size="0.012"/>
            <body name="f2_dist" pos="0.07 0 0" euler="0 -0.73303829 0">
              <joint name="f2_dist" axis="0 -1 0" range="0 0.83775804"/>
              <geom name="f2_dist" type="capsule" fromto="0 0 0 0.04 0 0" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
      <!-- finger 3 (thumb): fixed, knuckle towards +y -->
      <body name="f3_base" pos="0 0 0" euler="0 0 1.57079633">
        <geom name="f3_knuckle" type="capsule" fromto="0.012 0 0.012 0.05 0 0.012" size="0.012"/>
        <body name="f3_prox" pos="0.05 0 0.012">
          <joint name="f3_prox" axis="0 -1 0" range="0 2.44346095"/>
          <geom name="f3_prox" type="capsule" fromto="0 0 0 0.07 0 0" size="0.012"/>
          <body name="f3_dist" pos="0.07 0 0" euler="0 -0.73303829 0">
            <joint name="f3_dist" axis="0 -1 0" range="0 0.83775804"/>
            <geom name="f3_dist" type="capsule" fromto="0 0 0 0.04 0 0" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
