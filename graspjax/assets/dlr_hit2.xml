<mujoco model="dlr_hit2">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81" />
  <default>
    <geom condim="4" friction="0.8 0.02 0.0001" solref="0.004 1" rgba="0.75 0.75 0.78 1" />
    <joint damping="0.05" armature="0.001" />
    <site rgba="1 0.2 0.2 1" size="0.002" />
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.2 0.3 0.4" rgb2="0.1 0.15 0.2" />
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1" />
  </asset>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true" />
    <geom name="floor" type="plane" size="1 1 0.05" pos="0 0 -0.3" material="grid" contype="0" conaffinity="0" />
    <body name="wrist" pos="0 0 0">
      <inertial pos="-0.005 0.0 0.0525" mass="1.0267" diaginertia="0.0017988639583333334 0.0010801739583333333 0.000992476666666667" />
      <joint name="wrist_x" type="slide" axis="1.0 0.0 0.0" damping="0" />
      <joint name="wrist_y" type="slide" axis="0.0 1.0 0.0" damping="0" />
      <joint name="wrist_z" type="slide" axis="0.0 0.0 1.0" damping="0" />
      <joint name="wrist_rz" type="hinge" axis="0.0 0.0 1.0" damping="0" />
      <joint name="wrist_ry" type="hinge" axis="0.0 1.0 0.0" damping="0" />
      <joint name="wrist_rx" type="hinge" axis="1.0 0.0 0.0" damping="0" />
      <geom name="palm" type="box" pos="-0.005 0.0 0.0525" size="0.02 0.05 0.0525" />
      <site name="wrist" pos="0 0 0" size="0.004" />
      <geom name="thumb_mount" type="capsule" size="0.01" fromto="0.015 0.044544547999999996 0.080044647 0.062569057 0.044544547999999996 0.080044647" />
      <geom name="index_mount" type="capsule" size="0.01" fromto="-0.002529881 0.036800135 0.105 -0.002529881 0.036800135 0.10874354500000001" />
      <geom name="middle_mount" type="capsule" size="0.01" fromto="-0.0037 0.01 0.105 -0.0037 0.01 0.119043545" />
      <geom name="ring_mount" type="capsule" size="0.01" fromto="-0.002529881 -0.016800135 0.105 -0.002529881 -0.016800135 0.11404354500000001" />
      <body name="thumb_knuckle" pos="0.062569057 0.044544547999999996 0.080044647" quat="0.8215030181789527 0.19914381012420657 -0.48190537617200546 0.2307417223403763">
        <joint name="thumb_q0" type="hinge" axis="0 0 1" range="-0.2617993877991494 0.2617993877991494" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7" />
        <body name="thumb_proximal" pos="0.0 -0.0 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="thumb_q1" type="hinge" axis="0 0 1" range="0.08726646259971647 1.4835298641951802" />
          <inertial pos="0.0275 0.0 0.0" mass="0.04437" diaginertia="2.2185e-06 1.2294187499999999e-05 1.2294187499999999e-05" quat="1.0 0.0 0.0 0.0" />
          <geom name="thumb_proximal" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.055 0.0 0.0" />
          <body name="thumb_medial" pos="0.055 -0.0 0.0" quat="1.0 0.0 0.0 0.0">
            <joint name="thumb_q2" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
            <inertial pos="0.0125 0.0 0.0" mass="0.02711" diaginertia="1.3555e-06 2.089729166666667e-06 2.089729166666667e-06" quat="1.0 0.0 0.0 0.0" />
            <geom name="thumb_medial" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.025 0.0 0.0" />
            <body name="thumb_distal" pos="0.025 -0.0 0.0" quat="0.7071067811865476 0.0 0.0 -0.7071067811865475">
              <joint name="thumb_q3" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
              <inertial pos="0.0 0.0125 7.654042494670958e-19" mass="0.01818" diaginertia="5.8176e-07 1.2377550000000003e-06 1.2377550000000003e-06" quat="0.7071067811865476 2.1648901405887332e-17 -2.1648901405887332e-17 0.7071067811865475" />
              <geom name="thumb_distal" type="capsule" size="0.008" fromto="0.0 0.0 0.0 0.0 0.017 1.0409497792752502e-18" />
              <site name="thumb_tip" pos="0.0 0.025 1.5308084989341916e-18" quat="4.3297802811774664e-17 -4.3297802811774664e-17 0.7071067811865475 0.7071067811865476" />
            </body>
          </body>
        </body>
      </body>
      <body name="index_knuckle" pos="-0.002529881 0.036800135 0.10874354500000001" quat="0.03084364582309509 0.7064337686664898 -0.03084364582309509 0.7064337686664897">
        <joint name="index_q0" type="hinge" axis="0 0 1" range="-0.2617993877991494 0.2617993877991494" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7" />
        <body name="index_proximal" pos="0.0 -0.0 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="index_q1" type="hinge" axis="0 0 1" range="0.08726646259971647 1.4835298641951802" />
          <inertial pos="0.0275 0.0 0.0" mass="0.04437" diaginertia="2.2185e-06 1.2294187499999999e-05 1.2294187499999999e-05" quat="1.0 0.0 0.0 0.0" />
          <geom name="index_proximal" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.055 0.0 0.0" />
          <body name="index_medial" pos="0.055 -0.0 0.0" quat="1.0 0.0 0.0 0.0">
            <joint name="index_q2" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
            <inertial pos="0.0125 0.0 0.0" mass="0.02711" diaginertia="1.3555e-06 2.089729166666667e-06 2.089729166666667e-06" quat="1.0 0.0 0.0 0.0" />
            <geom name="index_medial" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.025 0.0 0.0" />
            <body name="index_distal" pos="0.025 -0.0 0.0" quat="0.7071067811865476 0.0 0.0 -0.7071067811865475">
              <joint name="index_q3" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
              <inertial pos="0.0 0.0125 7.654042494670958e-19" mass="0.01818" diaginertia="5.8176e-07 1.2377550000000003e-06 1.2377550000000003e-06" quat="0.7071067811865476 2.1648901405887332e-17 -2.1648901405887332e-17 0.7071067811865475" />
              <geom name="index_distal" type="capsule" size="0.008" fromto="0.0 0.0 0.0 0.0 0.017 1.0409497792752502e-18" />
              <site name="index_tip" pos="0.0 0.025 1.5308084989341916e-18" quat="4.3297802811774664e-17 -4.3297802811774664e-17 0.7071067811865475 0.7071067811865476" />
            </body>
          </body>
        </body>
      </body>
      <body name="middle_knuckle" pos="-0.0037 0.01 0.119043545" quat="0.0 0.7071067811865475 0.0 0.7071067811865476">
        <joint name="middle_q0" type="hinge" axis="0 0 1" range="-0.2617993877991494 0.2617993877991494" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7" />
        <body name="middle_proximal" pos="0.0 -0.0 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="middle_q1" type="hinge" axis="0 0 1" range="0.08726646259971647 1.4835298641951802" />
          <inertial pos="0.0275 0.0 0.0" mass="0.04437" diaginertia="2.2185e-06 1.2294187499999999e-05 1.2294187499999999e-05" quat="1.0 0.0 0.0 0.0" />
          <geom name="middle_proximal" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.055 0.0 0.0" />
          <body name="middle_medial" pos="0.055 -0.0 0.0" quat="1.0 0.0 0.0 0.0">
            <joint name="middle_q2" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
            <inertial pos="0.0125 0.0 0.0" mass="0.02711" diaginertia="1.3555e-06 2.089729166666667e-06 2.089729166666667e-06" quat="1.0 0.0 0.0 0.0" />
            <geom name="middle_medial" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.025 0.0 0.0" />
            <body name="middle_distal" pos="0.025 -0.0 0.0" quat="0.7071067811865476 0.0 0.0 -0.7071067811865475">
              <joint name="middle_q3" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
              <inertial pos="0.0 0.0125 7.654042494670958e-19" mass="0.01818" diaginertia="5.8176e-07 1.2377550000000003e-06 1.2377550000000003e-06" quat="0.7071067811865476 2.1648901405887332e-17 -2.1648901405887332e-17 0.7071067811865475" />
              <geom name="middle_distal" type="capsule" size="0.008" fromto="0.0 0.0 0.0 0.0 0.017 1.0409497792752502e-18" />
              <site name="middle_tip" pos="0.0 0.025 1.5308084989341916e-18" quat="4.3297802811774664e-17 -4.3297802811774664e-17 0.7071067811865475 0.7071067811865476" />
            </body>
          </body>
        </body>
      </body>
      <body name="ring_knuckle" pos="-0.002529881 -0.016800135 0.11404354500000001" quat="-0.03084364582309509 0.7064337686664898 0.03084364582309509 0.7064337686664897">
        <joint name="ring_q0" type="hinge" axis="0 0 1" range="-0.2617993877991494 0.2617993877991494" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7" />
        <body name="ring_proximal" pos="0.0 -0.0 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="ring_q1" type="hinge" axis="0 0 1" range="0.08726646259971647 1.4835298641951802" />
          <inertial pos="0.0275 0.0 0.0" mass="0.04437" diaginertia="2.2185e-06 1.2294187499999999e-05 1.2294187499999999e-05" quat="1.0 0.0 0.0 0.0" />
          <geom name="ring_proximal" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.055 0.0 0.0" />
          <body name="ring_medial" pos="0.055 -0.0 0.0" quat="1.0 0.0 0.0 0.0">
            <joint name="ring_q2" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
            <inertial pos="0.0125 0.0 0.0" mass="0.02711" diaginertia="1.3555e-06 2.089729166666667e-06 2.089729166666667e-06" quat="1.0 0.0 0.0 0.0" />
            <geom name="ring_medial" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.025 0.0 0.0" />
            <body name="ring_distal" pos="0.025 -0.0 0.0" quat="0.7071067811865476 0.0 0.0 -0.7071067811865475">
              <joint name="ring_q3" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
              <inertial pos="0.0 0.0125 7.654042494670958e-19" mass="0.01818" diaginertia="5.8176e-07 1.2377550000000003e-06 1.2377550000000003e-06" quat="0.7071067811865476 2.1648901405887332e-17 -2.1648901405887332e-17 0.7071067811865475" />
              <geom name="ring_distal" type="capsule" size="0.008" fromto="0.0 0.0 0.0 0.0 0.017 1.0409497792752502e-18" />
              <site name="ring_tip" pos="0.0 0.025 1.5308084989341916e-18" quat="4.3297802811774664e-17 -4.3297802811774664e-17 0.7071067811865475 0.7071067811865476" />
            </body>
          </body>
        </body>
      </body>
      <body name="pinky_knuckle" pos="0.000971571 -0.043396305999999996 0.09504354500000001" quat="-0.061628339985342034 0.7044160331158362 0.061628339985342034 0.7044160331158364">
        <joint name="pinky_q0" type="hinge" axis="0 0 1" range="-0.2617993877991494 0.2617993877991494" />
        <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7" />
        <body name="pinky_proximal" pos="0.0 -0.0 0.0" quat="0.7071067811865476 0.7071067811865475 0.0 0.0">
          <joint name="pinky_q1" type="hinge" axis="0 0 1" range="0.08726646259971647 1.4835298641951802" />
          <inertial pos="0.0275 0.0 0.0" mass="0.04437" diaginertia="2.2185e-06 1.2294187499999999e-05 1.2294187499999999e-05" quat="1.0 0.0 0.0 0.0" />
          <geom name="pinky_proximal" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.055 0.0 0.0" />
          <body name="pinky_medial" pos="0.055 -0.0 0.0" quat="1.0 0.0 0.0 0.0">
            <joint name="pinky_q2" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
            <inertial pos="0.0125 0.0 0.0" mass="0.02711" diaginertia="1.3555e-06 2.089729166666667e-06 2.089729166666667e-06" quat="1.0 0.0 0.0 0.0" />
            <geom name="pinky_medial" type="capsule" size="0.01" fromto="0.0 0.0 0.0 0.025 0.0 0.0" />
            <body name="pinky_distal" pos="0.025 -0.0 0.0" quat="0.7071067811865476 0.0 0.0 -0.7071067811865475">
              <joint name="pinky_q3" type="hinge" axis="0 0 1" range="0.08726646259971647 1.1344640137963142" />
              <inertial pos="0.0 0.0125 7.654042494670958e-19" mass="0.01818" diaginertia="5.8176e-07 1.2377550000000003e-06 1.2377550000000003e-06" quat="0.7071067811865476 2.1648901405887332e-17 -2.1648901405887332e-17 0.7071067811865475" />
              <geom name="pinky_distal" type="capsule" size="0.008" fromto="0.0 0.0 0.0 0.0 0.017 1.0409497792752502e-18" />
              <site name="pinky_tip" pos="0.0 0.025 1.5308084989341916e-18" quat="4.3297802811774664e-17 -4.3297802811774664e-17 0.7071067811865475 0.7071067811865476" />
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="wrist" body2="thumb_proximal" />
    <exclude body1="wrist" body2="index_proximal" />
    <exclude body1="wrist" body2="middle_proximal" />
    <exclude body1="wrist" body2="ring_proximal" />
    <exclude body1="wrist" body2="pinky_proximal" />
  </contact>
  <equality>
    <joint name="thumb_coupling" joint1="thumb_q3" joint2="thumb_q2" polycoef="0 1 0 0 0" />
    <joint name="index_coupling" joint1="index_q3" joint2="index_q2" polycoef="0 1 0 0 0" />
    <joint name="middle_coupling" joint1="middle_q3" joint2="middle_q2" polycoef="0 1 0 0 0" />
    <joint name="ring_coupling" joint1="ring_q3" joint2="ring_q2" polycoef="0 1 0 0 0" />
    <joint name="pinky_coupling" joint1="pinky_q3" joint2="pinky_q2" polycoef="0 1 0 0 0" />
  </equality>
  <actuator>
    <position name="thumb_q0_servo" joint="thumb_q0" kp="2.0" ctrlrange="-0.2617993877991494 0.2617993877991494" />
    <position name="thumb_q1_servo" joint="thumb_q1" kp="2.0" ctrlrange="0.08726646259971647 1.4835298641951802" />
    <position name="thumb_q2_servo" joint="thumb_q2" kp="2.0" ctrlrange="0.08726646259971647 1.1344640137963142" />
    <position name="index_q0_servo" joint="index_q0" kp="2.0" ctrlrange="-0.2617993877991494 0.2617993877991494" />
    <position name="index_q1_servo" joint="index_q1" kp="2.0" ctrlrange="0.08726646259971647 1.4835298641951802" />
    <position name="index_q2_servo" joint="index_q2" kp="2.0" ctrlrange="0.08726646259971647 1.1344640137963142" />
    <position name="middle_q0_servo" joint="middle_q0" kp="2.0" ctrlrange="-0.2617993877991494 0.2617993877991494" />
    <position name="middle_q1_servo" joint="middle_q1" kp="2.0" ctrlrange="0.08726646259971647 1.4835298641951802" />
    <position name="middle_q2_servo" joint="middle_q2" kp="2.0" ctrlrange="0.08726646259971647 1.1344640137963142" />
    <position name="ring_q0_servo" joint="ring_q0" kp="2.0" ctrlrange="-0.2617993877991494 0.2617993877991494" />
    <position name="ring_q1_servo" joint="ring_q1" kp="2.0" ctrlrange="0.08726646259971647 1.4835298641951802" />
    <position name="ring_q2_servo" joint="ring_q2" kp="2.0" ctrlrange="0.08726646259971647 1.1344640137963142" />
    <position name="pinky_q0_servo" joint="pinky_q0" kp="2.0" ctrlrange="-0.2617993877991494 0.2617993877991494" />
    <position name="pinky_q1_servo" joint="pinky_q1" kp="2.0" ctrlrange="0.08726646259971647 1.4835298641951802" />
    <position name="pinky_q2_servo" joint="pinky_q2" kp="2.0" ctrlrange="0.08726646259971647 1.1344640137963142" />
  </actuator>
</mujoco>
