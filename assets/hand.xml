<!-- hand-fit-env bundled hand: right hand, 26 DOF, geometric primitives only.
     World frame = depth-camera frame (x right, y down, z forward, metres).
     Hand frame: palm centre at the root body origin, fingers along -y, palm facing -z
     (towards the camera at rest). Positive flexion curls towards the palm; positive
     abduction moves a finger towards the thumb (radial). Collision is off. -->
<mujoco model="hand-fit-env hand">
  <compiler angle="degree" autolimits="true"/>
  <option gravity="0 0 0"/>
  <statistic extent="1" center="0 0 0.6"/>
  <visual>
    <global offwidth="640" offheight="480" fovy="45.25"/>
    <map znear="0.05" zfar="5"/>
    <quality shadowsize="0"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.87 0.72 0.62 1" group="1"/>
    <joint limited="true" damping="0" armature="0"/>
  </default>
  <worldbody>
    <light name="key" pos="0 -0.3 0" dir="0 0.3 1" directional="true"/>
    <camera name="depth" pos="0 0 0" xyaxes="1 0 0 0 -1 0" fovy="45.25"/>
    <body name="palm" pos="0 0 0.6">
      <joint name="global_tx" type="slide" axis="1 0 0" range="-0.3 0.3"/>
      <joint name="global_ty" type="slide" axis="0 1 0" range="-0.25 0.25"/>
      <joint name="global_tz" type="slide" axis="0 0 1" range="-0.35 0.6"/>
      <joint name="global_rx" type="hinge" axis="1 0 0" range="-180 180"/>
      <joint name="global_ry" type="hinge" axis="0 1 0" range="-180 180"/>
      <joint name="global_rz" type="hinge" axis="0 0 1" range="-180 180"/>
      <geom name="palm" type="box" size="0.040 0.047 0.012"/>
      <geom name="palm_heel" type="capsule" fromto="-0.030 0.040 0 0.030 0.040 0" size="0.013"/>
      <body name="index_proximal" pos="0.029 -0.045 0">
        <joint name="index_mcp_flex" axis="1 0 0" range="-20 90"/>
        <joint name="index_mcp_abd" axis="0 0 1" range="-15 25"/>
        <geom name="index_proximal" type="capsule" fromto="0 0 0 0 -0.04 0" size="0.0095"/>
        <body name="index_middle" pos="0 -0.04 0">
          <joint name="index_pip_flex" axis="1 0 0" range="0 110"/>
          <geom name="index_middle" type="capsule" fromto="0 0 0 0 -0.024 0" size="0.0085"/>
          <body name="index_distal" pos="0 -0.024 0">
            <joint name="index_dip_flex" axis="1 0 0" range="0 80"/>
            <geom name="index_distal" type="capsule" fromto="0 0 0 0 -0.0112 0" size="0.0078"/>
          </body>
        </body>
      </body>
      <body name="middle_proximal" pos="0.0095 -0.047 0">
        <joint name="middle_mcp_flex" axis="1 0 0" range="-20 90"/>
        <joint name="middle_mcp_abd" axis="0 0 1" range="-15 15"/>
        <geom name="middle_proximal" type="capsule" fromto="0 0 0 0 -0.045 0" size="0.01"/>
        <body name="middle_middle" pos="0 -0.045 0">
          <joint name="middle_pip_flex" axis="1 0 0" range="0 110"/>
          <geom name="middle_middle" type="capsule" fromto="0 0 0 0 -0.028 0" size="0.009"/>
          <body name="middle_distal" pos="0 -0.028 0">
            <joint name="middle_dip_flex" axis="1 0 0" range="0 80"/>
            <geom name="middle_distal" type="capsule" fromto="0 0 0 0 -0.012 0" size="0.008"/>
          </body>
        </body>
      </body>
      <body name="ring_proximal" pos="-0.0095 -0.045 0">
        <joint name="ring_mcp_flex" axis="1 0 0" range="-20 90"/>
        <joint name="ring_mcp_abd" axis="0 0 1" range="-20 10"/>
        <geom name="ring_proximal" type="capsule" fromto="0 0 0 0 -0.042 0" size="0.0095"/>
        <body name="ring_middle" pos="0 -0.042 0">
          <joint name="ring_pip_flex" axis="1 0 0" range="0 110"/>
          <geom name="ring_middle" type="capsule" fromto="0 0 0 0 -0.027 0" size="0.0085"/>
          <body name="ring_distal" pos="0 -0.027 0">
            <joint name="ring_dip_flex" axis="1 0 0" range="0 80"/>
            <geom name="ring_distal" type="capsule" fromto="0 0 0 0 -0.0112 0" size="0.0078"/>
          </body>
        </body>
      </body>
      <body name="little_proximal" pos="-0.028 -0.04 0">
        <joint name="little_mcp_flex" axis="1 0 0" range="-20 90"/>
        <joint name="little_mcp_abd" axis="0 0 1" range="-30 10"/>
        <geom name="little_proximal" type="capsule" fromto="0 0 0 0 -0.033 0" size="0.0085"/>
        <body name="little_middle" pos="0 -0.033 0">
          <joint name="little_pip_flex" axis="1 0 0" range="0 110"/>
          <geom name="little_middle" type="capsule" fromto="0 0 0 0 -0.02 0" size="0.0077"/>
          <body name="little_distal" pos="0 -0.02 0">
            <joint name="little_dip_flex" axis="1 0 0" range="0 80"/>
            <geom name="little_distal" type="capsule" fromto="0 0 0 0 -0.011 0" size="0.007"/>
          </body>
        </body>
      </body>
      <body name="thumb_metacarpal" pos="0.030 0.028 -0.006" axisangle="0 0 1 45">
        <joint name="thumb_tm_flex" axis="0 0 -1" range="-20 50"/>
        <joint name="thumb_tm_abd" axis="1 0 0" range="-10 70"/>
        <geom name="thumb_metacarpal" type="capsule" fromto="0 0 0 0 -0.045 0" size="0.0120"/>
        <body name="thumb_proximal" pos="0 -0.045 0">
          <joint name="thumb_mcp_flex" axis="0 0 -1" range="-10 60"/>
          <geom name="thumb_proximal" type="capsule" fromto="0 0 0 0 -0.032 0" size="0.0095"/>
          <body name="thumb_distal" pos="0 -0.032 0">
            <joint name="thumb_ip_flex" axis="0 0 -1" range="-15 80"/>
            <geom name="thumb_distal" type="capsule" fromto="0 0 0 0 -0.0165 0" size="0.0085"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
