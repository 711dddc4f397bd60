<!--
  ARMAR-6-like underactuated five-finger hand (right hand), written for affordgrasp.

  Modelled on the published description of the ARMAR-6 hand, not on its CAD: human size
  (palm 9 cm wide and 10 cm long, fingers 8-10 cm), four two-phalanx fingers driven by one
  actuator through one tendon, an opposed two-phalanx thumb driven by a second actuator.
  The tendon sums the joint angles, so a blocked finger leaves the others free to close
  (the adaptive behaviour of a whiffletree-driven hand).

  Frame of the root body `hand` (the wrist flange):
    origin  centre of the flange, where the hand meets the arm;
    +z      from the wrist towards the fingertips;
    +x      palm normal, the side the fingers close towards;
    +y      towards the index finger (the thumb sits on the +y half of the palm).
  The left hand is this model mirrored through the x-z plane (done in Python).

  Site `tcp`, the grasp centre: the centre of a 5 cm cylinder held in a closed power grasp.
    z  approach direction, out of the palm;
    x  closing direction, from the thumb towards the fingers;
    y  along the palm's width (the axis of a cylinder held in a power grasp).
  Site `ft`: the wrist force-torque sensor (sensors `ft_force`, `ft_torque`), reading the
  force and torque the arm exerts on the hand, in the site's frame (aligned with `hand`).

  Actuators (ctrl 0 = open, 1 = closed): `fingers` (the four fingers) and `thumb`.
  Sensors `fingers_closure`, `thumb_closure`: tendon length, 0 = open, 1 = at the closed limit.

  Collision geoms (group 3) collide with the world only (contype 2, conaffinity 1): the hand
  never collides with itself or the robot. Visual geoms are group 2 and collide with nothing.
-->
<mujoco model="armar6_hand">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="hand">
      <geom contype="2" conaffinity="1" group="3" condim="4" friction="1.2 0.005 0.0001"
            solref="0.008 1" solimp="0.95 0.99 0.001 0.5 2" margin="0.001" rgba="0.6 0.3 0.3 0.5"/>
      <joint type="hinge" axis="0 1 0" damping="0.08" armature="0.002"
             limited="true" solreflimit="0.008 1"/>
      <site group="4" rgba="1 0.5 0 1"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" mass="0" rgba="0.72 0.72 0.74 1"/>
        <default class="visual_dark">
          <geom rgba="0.25 0.25 0.26 1"/>
        </default>
      </default>
      <default class="proximal">
        <joint range="0 1.6" stiffness="0.01"/>
      </default>
      <default class="distal">
        <joint range="0 1.6" stiffness="0.02"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="hand" childclass="hand">
      <site name="ft" pos="0 0 0" size="0.01"/>
      <site name="tcp" pos="0.05 0 0.085" quat="0 0.70710678 0 0.70710678" size="0.006"/>
      <!-- Flange with the force-torque sensor, then the palm (its front face is x = 0.018). -->
      <geom name="flange" type="cylinder" size="0.04 0.015" pos="0 0 0.015" mass="0.25"/>
      <geom name="palm" type="box" size="0.018 0.045 0.05" pos="0 0 0.08" mass="0.45"/>
      <geom name="palm_pad" type="box" size="0.004 0.042 0.045" pos="0.018 0 0.083" mass="0.02"/>
      <geom class="visual_dark" type="cylinder" size="0.04 0.015" pos="0 0 0.015"/>
      <geom class="visual_dark" type="box" size="0.018 0.045 0.05" pos="0 0 0.08"/>
      <geom class="visual" type="box" size="0.004 0.042 0.045" pos="0.018 0 0.083"/>

      <!-- Fingers: proximal joints on the palm's distal edge, closing towards +x. -->
      <body name="index_proximal" pos="0.006 0.0315 0.13">
        <joint name="index_proximal" class="proximal"/>
        <geom name="index_proximal" type="capsule" fromto="0 0 0 0 0 0.048" size="0.0095" mass="0.025"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.048" size="0.0095"/>
        <body name="index_distal" pos="0 0 0.048">
          <joint name="index_distal" class="distal"/>
          <geom name="index_distal" type="capsule" fromto="0 0 0 0 0 0.036" size="0.0085" mass="0.015"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.036" size="0.0085"/>
        </body>
      </body>
      <body name="middle_proximal" pos="0.006 0.0105 0.13">
        <joint name="middle_proximal" class="proximal"/>
        <geom name="middle_proximal" type="capsule" fromto="0 0 0 0 0 0.052" size="0.0095" mass="0.025"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.052" size="0.0095"/>
        <body name="middle_distal" pos="0 0 0.052">
          <joint name="middle_distal" class="distal"/>
          <geom name="middle_distal" type="capsule" fromto="0 0 0 0 0 0.038" size="0.0085" mass="0.015"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.038" size="0.0085"/>
        </body>
      </body>
      <body name="ring_proximal" pos="0.006 -0.0105 0.13">
        <joint name="ring_proximal" class="proximal"/>
        <geom name="ring_proximal" type="capsule" fromto="0 0 0 0 0 0.05" size="0.0095" mass="0.025"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.05" size="0.0095"/>
        <body name="ring_distal" pos="0 0 0.05">
          <joint name="ring_distal" class="distal"/>
          <geom name="ring_distal" type="capsule" fromto="0 0 0 0 0 0.036" size="0.0085" mass="0.015"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.036" size="0.0085"/>
        </body>
      </body>
      <body name="pinky_proximal" pos="0.006 -0.0315 0.13">
        <joint name="pinky_proximal" class="proximal"/>
        <geom name="pinky_proximal" type="capsule" fromto="0 0 0 0 0 0.042" size="0.0095" mass="0.02"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.042" size="0.0095"/>
        <body name="pinky_distal" pos="0 0 0.042">
          <joint name="pinky_distal" class="distal"/>
          <geom name="pinky_distal" type="capsule" fromto="0 0 0 0 0 0.03" size="0.0085" mass="0.012"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.03" size="0.0085"/>
        </body>
      </body>

      <!-- Thumb: base on the palm near the wrist, opposed to the fingers. Its local z runs
           along the phalanx; at q = 0 it lies back along the palm (open), and it closes
           about its local y towards the fingers. -->
      <body name="thumb_proximal" pos="0.03 0.015 0.055" xyaxes="0.9854 0 0.1700 0 -1 0">
        <joint name="thumb_proximal" range="0 2.2" stiffness="0.01"/>
        <geom name="thumb_proximal" type="capsule" fromto="0 0 0 0 0 0.042" size="0.011" mass="0.035"/>
        <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.042" size="0.011"/>
        <body name="thumb_distal" pos="0 0 0.042">
          <joint name="thumb_distal" range="0 1.4" stiffness="0.02"/>
          <geom name="thumb_distal" type="capsule" fromto="0 0 0 0 0 0.032" size="0.0095" mass="0.018"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.032" size="0.0095"/>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- Coefficients are 1 / (sum of the joint ranges): length 0 = open, 1 = closed. -->
    <fixed name="fingers" limited="false">
      <joint joint="index_proximal" coef="0.078125"/>
      <joint joint="index_distal" coef="0.078125"/>
      <joint joint="middle_proximal" coef="0.078125"/>
      <joint joint="middle_distal" coef="0.078125"/>
      <joint joint="ring_proximal" coef="0.078125"/>
      <joint joint="ring_distal" coef="0.078125"/>
      <joint joint="pinky_proximal" coef="0.078125"/>
      <joint joint="pinky_distal" coef="0.078125"/>
    </fixed>
    <fixed name="thumb" limited="false">
      <joint joint="thumb_proximal" coef="0.2777778"/>
      <joint joint="thumb_distal" coef="0.2777778"/>
    </fixed>
  </tendon>

  <actuator>
    <!-- Stiff servos with a force limit: past contact they squeeze with a nearly constant
         force, whatever the object's size. Tendon force F gives coef * F on every joint. -->
    <position name="fingers" tendon="fingers" ctrlrange="0 1" kp="80" kv="4" forcerange="-8 8"/>
    <position name="thumb" tendon="thumb" ctrlrange="0 1" kp="30" kv="1.5" forcerange="-3 3"/>
  </actuator>

  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
    <tendonpos name="fingers_closure" tendon="fingers"/>
    <tendonpos name="thumb_closure" tendon="thumb"/>
  </sensor>
</mujoco>
