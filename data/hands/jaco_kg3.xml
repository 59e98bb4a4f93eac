<!--
  Kinova Jaco three-finger hand (KG-3 gripper of the Jaco arm), written for
  mrjax from published dimensions (Kinova Jaco specification and the
  finger-link offsets of Kinova's public kinematic description, used here as
  facts): three identical underactuated fingers, each a proximal phalanx
  (joint to middle joint 44 mm) and a distal phalanx (44 mm to the tip incl.
  the rounded end), one actuator per finger.  The thumb sits alone on one
  side, the two other fingers side by side on the opposite side, about 50 mm
  apart; open fingers flare 0.35 rad outward.  Proximal range 0..1.51 rad;
  distal (passive, spring-held straight) 0..1.2 rad.
  Underactuation (modelled kinematically in mrjax.sim._close): the distal
  phalanx stays straight while the proximal one closes, and curls once the
  proximal phalanx stops on the object or at its limit.
  Finger widths ~20 mm -> capsule radii 10 mm (proximal) / 9 mm (distal).

  Palm frame (body "palm"): origin at the centre of the palm surface,
  +z = approach axis, +y = towards the thumb.  Friction 1.0 (Ch. 5.1).
  Hand geoms: contype 1 / conaffinity 0 (collide with the object only).
-->
<mujoco model="jaco_kg3">
  <compiler angle="radian"/>
  <option timestep="0.002"/>
  <default>
    <default class="hand">
      <geom contype="1" conaffinity="0" friction="1.0 0.005 0.0001" margin="0" rgba="0.2 0.2 0.22 1"/>
      <joint type="hinge" damping="0.1" armature="0.001" limited="true"/>
    </default>
  </default>
  <worldbody>
    <body name="palm" mocap="true" childclass="hand">
      <geom name="palm" type="box" size="0.04 0.04 0.03" pos="0 0 -0.03" rgba="0.15 0.15 0.17 1"/>
      <!-- finger 1 and 2: at x = -/+ 25 mm on the -y side, closing towards +y -->
      <body name="f1_base" pos="-0.025 -0.03 0.01" euler="0 0 -1.57079633">
        <body name="f1_flare" euler="0 0.35 0">
          <body name="f1_prox">
            <joint name="f1_prox" axis="0 -1 0" range="0 1.51"/>
            <geom name="f1_prox" type="capsule" fromto="0 0 0 0 0 0.044" size="0.01"/>
            <body name="f1_dist" pos="0 0 0.044">
              <joint name="f1_dist" axis="0 -1 0" range="0 1.2"/>
              <geom name="f1_dist" type="capsule" fromto="0 0 0 0 0 0.031" size="0.009"/>
            </body>
          </body>
        </body>
      </body>
      <body name="f2_base" pos="0.025 -0.03 0.01" euler="0 0 -1.57079633">
        <body name="f2_flare" euler="0 0.35 0">
          <body name="f2_prox">
            <joint name="f2_prox" axis="0 -1 0" range="0 1.51"/>
            <geom name="f2_prox" type="capsule" fromto="0 0 0 0 0 0.044" size="0.01"/>
            <body name="f2_dist" pos="0 0 0.044">
              <joint name="f2_dist" axis="0 -1 0" range="0 1.2"/>
              <geom name="f2_dist" type="capsule" fromto="0 0 0 0 0 0.031" size="0.009"/>
            </body>
          </body>
        </body>
      </body>
      <!-- finger 3 (thumb): centred on the +y side, closing towards -y -->
      <body name="f3_base" pos="0 0.03 0.01" euler="0 0 1.57079633">
        <body name="f3_flare" euler="0 0.35 0">
          <body name="f3_prox">
            <joint name="f3_prox" axis="0 -1 0" range="0 1.51"/>
            <geom name="f3_prox" type="capsule" fromto="0 0 0 0 0 0.044" size="0.01"/>
            <body name="f3_dist" pos="0 0 0.044">
              <joint name="f3_dist" axis="0 -1 0" range="0 1.2"/>
              <geom name="f3_dist" type="capsule" fromto="0 0 0 0 0 0.031" size="0.009"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
