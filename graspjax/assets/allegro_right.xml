<!--
  Wonik Robotics Allegro Hand (v3), right hand: 4 fingers x 4 hinge joints = 16 actuated DOF, no couplings.
  Written for graspjax (docs/adding-a-hand.md) from the published kinematic parameters; no meshes.

  Sources (every figure below names one of them):
    [URDF]  simlabrobotics/allegro_hand_ros, allegro_hand_description/allegro_hand_description_right.urdf
            (the manufacturer's ROS description): joint origins (xyz, rpy), axes, limits, collision boxes,
            fingertip sphere radius 0.012 m and its offset from the last joint.
    [MASS]  felixduvallet/allegro-hand-ros, allegro_hand_description/allegro_hand_description_right.urdf
            (the same kinematics with <inertial> masses added): link masses.
    [MENAG] google-deepmind/mujoco_menagerie, wonik_allegro/right_hand.xml (MJCF derived from [URDF]):
            the palm-link contact exclusions, position actuators kp = 10, joint damping 1, and the
            thumb base box offset (-0.0179 0.009 0.0145), which [MASS] shares and [URDF] prints as
            (0.0091 -0.009 0.0145).
    [GJ]    graspjax's own modelling choices, not published figures (marked where used).

  Frames and names:
    * body "wrist" is graspjax's wrist frame {W} [GJ]: the URDF base_link frame moved 0.095 m down its z
      axis, i.e. the bottom face of the 0.095 m tall palm box [URDF]; z points along the fingers.
    * body "palm" is the URDF base_link (pos 0 0 0.095 in {W}); the fingers ff (first/index, URDF joints
      0-3), mf (middle, 4-7), rf (ring, 8-11) and th (thumb, 12-15) hang from it with the URDF's origins.
      Body and joint names follow [MENAG] (ffj0 = URDF joint_0.0, ..., thj3 = joint_15.0).
    * "eulerseq XYZ" makes euler="r p y" the URDF's fixed-axis roll-pitch-yaw, so the URDF's rpy values
      are written as printed.
    * tip sites ff_tip, mf_tip, rf_tip, th_tip sit at the centres of the fingertip spheres (bodies
      *_tipball, the URDF's fixed link_N_tip).

  Collision geometry [GJ, sized from URDF]: the palm and the knuckle links (URDF links 0, 4, 8, 12) are
  the URDF's collision boxes; the phalanges (URDF links 1-3, 5-7, 9-11, 13-15) are capsules of radius
  0.0098 m running from joint to joint (to the tip sphere centre for the distal links): the inscribed
  radius of the URDF's 0.0196 x 0.0275 m box cross-section [URDF], so along the boxes' wider side the
  capsules are up to 4 mm thinner than the URDF's boxes. Fingertips are spheres of radius 0.012 m
  [URDF], wider than the links as on the DLR/HIT II [GJ]: with links as wide as the tip (0.012 m, this
  file's first version), a distal link's clearance row is zero wherever the fingertip's pad touches, the
  same surface as the contact equality, and the optimizer stalled there (3 of 32 collision-free
  restarts on the 4 cm cylinder feasible, against 28 of 32 with 0.0098 m; 2026-12-25, 2-core CPU). Masses [MASS] are put
  on the collision geoms, so MuJoCo computes each link's inertia from its primitive (the published
  inertia tensors are not all positive definite, as the Drake port of the description notes).
-->
<mujoco model="allegro_right">
  <compiler angle="radian" autolimits="true" eulerseq="XYZ"/>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <default class="allegro">
      <!-- damping 1 [MENAG]; geom contact parameters as graspjax's DLR/HIT II model (graspjax/verify/mjcf.py) [GJ] -->
      <joint type="hinge" axis="0 1 0" damping="1"/>
      <geom condim="4" friction="0.8 0.02 0.0001" solref="0.004 1" rgba="0.25 0.25 0.28 1"/>
      <site size="0.002" rgba="1 0.2 0.2 1"/>
      <!-- kp = 10 N m/rad [MENAG]; the servo's ctrlrange is its joint's range -->
      <position kp="10" inheritrange="1"/>
      <default class="phalanx">
        <geom type="capsule" size="0.0098"/>
      </default>
      <default class="knuckle">
        <!-- URDF link_0.0 collision box 0.0196 x 0.0275 x 0.0164 at (0, 0, 0.0082) [URDF]; 0.0119 kg [MASS] -->
        <geom type="box" size="0.0098 0.01375 0.0082" pos="0 0 0.0082" mass="0.0119"/>
      </default>
      <default class="tipball">
        <!-- fingertip sphere radius 0.012 [URDF]; 0.0168 kg [MASS] -->
        <geom type="sphere" size="0.012" mass="0.0168" rgba="0.9 0.9 0.9 1"/>
      </default>
      <!-- joint limits [rad], URDF <limit lower upper> [URDF] -->
      <default class="abduction">
        <joint axis="0 0 1" range="-0.47 0.47"/>
      </default>
      <default class="proximal">
        <joint range="-0.196 1.61"/>
      </default>
      <default class="medial">
        <joint range="-0.174 1.709"/>
      </default>
      <default class="distal">
        <joint range="-0.227 1.618"/>
      </default>
      <default class="thumb_rotation">
        <joint axis="-1 0 0" range="0.263 1.396"/>
      </default>
      <default class="thumb_abduction">
        <joint axis="0 0 1" range="-0.105 1.163"/>
      </default>
      <default class="thumb_proximal">
        <joint range="-0.189 1.644"/>
      </default>
      <default class="thumb_distal">
        <joint range="-0.162 1.719"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="wrist" childclass="allegro">
      <site name="wrist" size="0.004"/>
      <!-- URDF base_link, 0.095 m above the wrist frame [GJ; the palm box height, URDF] -->
      <body name="palm" pos="0 0 0.095">
        <!-- palm box 0.0408 x 0.113 x 0.095 at (-0.0093, 0, -0.0475) [URDF]; 0.4154 kg [MASS] -->
        <geom name="palm" type="box" size="0.0204 0.0565 0.0475" pos="-0.0093 0 -0.0475" mass="0.4154"/>

        <!-- first finger: URDF joint_0.0 origin xyz (0 0.0435 -0.001542), rpy (-0.08726646255 0 0) [URDF] -->
        <body name="ff_base" pos="0 0.0435 -0.001542" euler="-0.08726646255 0 0">
          <joint name="ffj0" class="abduction"/>
          <geom name="ff_base" class="knuckle"/>
          <!-- joint_1.0 at z 0.0164 [URDF]; link_1.0 0.065 kg [MASS] -->
          <body name="ff_proximal" pos="0 0 0.0164">
            <joint name="ffj1" class="proximal"/>
            <geom name="ff_proximal" class="phalanx" fromto="0 0 0 0 0 0.054" mass="0.065"/>
            <!-- joint_2.0 at z 0.054 [URDF]; link_2.0 0.0355 kg [MASS] -->
            <body name="ff_medial" pos="0 0 0.054">
              <joint name="ffj2" class="medial"/>
              <geom name="ff_medial" class="phalanx" fromto="0 0 0 0 0 0.0384" mass="0.0355"/>
              <!-- joint_3.0 at z 0.0384 [URDF]; link_3.0 0.0096 kg [MASS] -->
              <body name="ff_distal" pos="0 0 0.0384">
                <joint name="ffj3" class="distal"/>
                <geom name="ff_distal" class="phalanx" fromto="0 0 0 0 0 0.0267" mass="0.0096"/>
                <!-- fixed joint_3.0_tip at z 0.0267 [URDF] -->
                <body name="ff_tipball" pos="0 0 0.0267">
                  <geom name="ff_tip" class="tipball"/>
                  <site name="ff_tip"/>
                </body>
              </body>
            </body>
          </body>
        </body>

        <!-- middle finger: URDF joint_4.0 origin xyz (0 0 0.0007), rpy (0 0 0) [URDF]; links as the first finger -->
        <body name="mf_base" pos="0 0 0.0007">
          <joint name="mfj0" class="abduction"/>
          <geom name="mf_base" class="knuckle"/>
          <body name="mf_proximal" pos="0 0 0.0164">
            <joint name="mfj1" class="proximal"/>
            <geom name="mf_proximal" class="phalanx" fromto="0 0 0 0 0 0.054" mass="0.065"/>
            <body name="mf_medial" pos="0 0 0.054">
              <joint name="mfj2" class="medial"/>
              <geom name="mf_medial" class="phalanx" fromto="0 0 0 0 0 0.0384" mass="0.0355"/>
              <body name="mf_distal" pos="0 0 0.0384">
                <joint name="mfj3" class="distal"/>
                <geom name="mf_distal" class="phalanx" fromto="0 0 0 0 0 0.0267" mass="0.0096"/>
                <body name="mf_tipball" pos="0 0 0.0267">
                  <geom name="mf_tip" class="tipball"/>
                  <site name="mf_tip"/>
                </body>
              </body>
            </body>
          </body>
        </body>

        <!-- ring finger: URDF joint_8.0 origin xyz (0 -0.0435 -0.001542), rpy (0.08726646255 0 0) [URDF] -->
        <body name="rf_base" pos="0 -0.0435 -0.001542" euler="0.08726646255 0 0">
          <joint name="rfj0" class="abduction"/>
          <geom name="rf_base" class="knuckle"/>
          <body name="rf_proximal" pos="0 0 0.0164">
            <joint name="rfj1" class="proximal"/>
            <geom name="rf_proximal" class="phalanx" fromto="0 0 0 0 0 0.054" mass="0.065"/>
            <body name="rf_medial" pos="0 0 0.054">
              <joint name="rfj2" class="medial"/>
              <geom name="rf_medial" class="phalanx" fromto="0 0 0 0 0 0.0384" mass="0.0355"/>
              <body name="rf_distal" pos="0 0 0.0384">
                <joint name="rfj3" class="distal"/>
                <geom name="rf_distal" class="phalanx" fromto="0 0 0 0 0 0.0267" mass="0.0096"/>
                <body name="rf_tipball" pos="0 0 0.0267">
                  <geom name="rf_tip" class="tipball"/>
                  <site name="rf_tip"/>
                </body>
              </body>
            </body>
          </body>
        </body>

        <!-- thumb: URDF joint_12.0 origin xyz (-0.0182 0.019333 -0.045987), rpy (0 -1.65806278845 -1.5707963259) [URDF] -->
        <body name="th_base" pos="-0.0182 0.019333 -0.045987" euler="0 -1.65806278845 -1.5707963259">
          <joint name="thj0" class="thumb_rotation"/>
          <!-- link_12.0 box 0.0358 x 0.034 x 0.0455 at (-0.0179 0.009 0.0145) [MENAG, MASS]; 0.0176 kg [MASS] -->
          <geom name="th_base" type="box" size="0.0179 0.017 0.02275" pos="-0.0179 0.009 0.0145" mass="0.0176"/>
          <!-- joint_13.0 at xyz (-0.027 0.005 0.0399) [URDF]; link_13.0 length 0.0177 to joint_14.0, 0.0119 kg [MASS] -->
          <body name="th_proximal" pos="-0.027 0.005 0.0399">
            <joint name="thj1" class="thumb_abduction"/>
            <geom name="th_proximal" class="phalanx" fromto="0 0 0 0 0 0.0177" mass="0.0119"/>
            <!-- joint_14.0 at z 0.0177 [URDF]; link_14.0 0.038 kg [MASS] -->
            <body name="th_medial" pos="0 0 0.0177">
              <joint name="thj2" class="thumb_proximal"/>
              <geom name="th_medial" class="phalanx" fromto="0 0 0 0 0 0.0514" mass="0.038"/>
              <!-- joint_15.0 at z 0.0514 [URDF]; link_15.0 0.0388 kg [MASS] -->
              <body name="th_distal" pos="0 0 0.0514">
                <joint name="thj3" class="thumb_distal"/>
                <geom name="th_distal" class="phalanx" fromto="0 0 0 0 0 0.0423" mass="0.0388"/>
                <!-- fixed joint_15.0_tip at z 0.0423 [URDF] -->
                <body name="th_tipball" pos="0 0 0.0423">
                  <geom name="th_tip" class="tipball"/>
                  <site name="th_tip"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- the knuckles and the thumb's first two links are mounted in the palm [MENAG] -->
    <exclude body1="palm" body2="ff_base"/>
    <exclude body1="palm" body2="mf_base"/>
    <exclude body1="palm" body2="rf_base"/>
    <exclude body1="palm" body2="th_base"/>
    <exclude body1="palm" body2="th_proximal"/>
  </contact>

  <actuator>
    <position name="ffa0" joint="ffj0" class="allegro"/>
    <position name="ffa1" joint="ffj1" class="allegro"/>
    <position name="ffa2" joint="ffj2" class="allegro"/>
    <position name="ffa3" joint="ffj3" class="allegro"/>
    <position name="mfa0" joint="mfj0" class="allegro"/>
    <position name="mfa1" joint="mfj1" class="allegro"/>
    <position name="mfa2" joint="mfj2" class="allegro"/>
    <position name="mfa3" joint="mfj3" class="allegro"/>
    <position name="rfa0" joint="rfj0" class="allegro"/>
    <position name="rfa1" joint="rfj1" class="allegro"/>
    <position name="rfa2" joint="rfj2" class="allegro"/>
    <position name="rfa3" joint="rfj3" class="allegro"/>
    <position name="tha0" joint="thj0" class="allegro"/>
    <position name="tha1" joint="thj1" class="allegro"/>
    <position name="tha2" joint="thj2" class="allegro"/>
    <position name="tha3" joint="thj3" class="allegro"/>
  </actuator>
</mujoco>
