<!-- Wheeled snake robot: nine modules (module 1 = head) joined by eight yaw joints, pan-mounted camera.
     Built head -> tail as nested bodies. Every number and its reason: docs/sim_model.md. -->
<mujoco model="snake">
  <compiler angle="radian" autolimits="true"/>
  <!-- 10 ms step (two per 50 Hz servo command), implicitfast: the servo loops (kp 16 on >= 0.004 kg·m², i.e.
       omega·dt ~ 0.6) and the default 0.02 s contact time constant (>= 2·dt) are stable at it, and a 5 ms step
       changed the 8 s gait outcome by < 2 % at twice the cost. Newton converges in 2-4 iterations here; the
       caps bound the worst step. -->
  <option timestep="0.01" integrator="implicitfast" solver="Newton" iterations="6" ls_iterations="6"
          tolerance="1e-6" cone="pyramidal"/>
  <size memory="1M"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0"/>
  </visual>

  <default>
    <!-- No geom collides by type/affinity: the only contacts are the explicit axle-floor pairs below. -->
    <geom contype="0" conaffinity="0" density="0"/>
    <default class="body">
      <geom type="box" size="0.045 0.032 0.022" pos="0 0 0.022" rgba="0.85 0.55 0.15 1"/>
    </default>
    <default class="axle">
      <!-- The wheel pair as one lateral capsule: its two end spheres touch the floor where the wheels do.
           MuJoCo aligns a capsule-plane contact frame with the capsule axis, so the pair's anisotropic
           friction is 1.0 sideways (the wheels do not slip) and 0.02 along the module (free rolling plus
           rolling resistance), without wheel joints. -->
      <geom type="capsule" fromto="0 -0.045 0 0 0.045 0" size="0.025" group="3" rgba="0.1 0.1 0.1 0.3"/>
    </default>
    <default class="wheel">
      <geom type="cylinder" size="0.025 0.006" euler="1.5708 0 0" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="yaw">
      <!-- Positive angle = head side points left of the module behind: the child rotates about -z.
           damping 0.21 N·m·s/rad = 1.6 N·m / 7.5 rad/s: with the torque cap below the joint slews at most at
           the rated 0.14 s/60 deg (a DC motor's torque-speed line). armature: reflected gear inertia. -->
      <joint type="hinge" axis="0 0 -1" range="-1.2 1.2" damping="0.21" armature="0.002"/>
    </default>
    <default class="servo">
      <!-- HS-5585MH: stiff position loop saturating at the 1.6 N·m stall torque. -->
      <position kp="16" forcerange="-1.6 1.6" ctrlrange="-1.2 1.2"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.55 0.55 0.55"
             rgb2="0.45 0.45 0.45"/>
    <material name="floor" texture="grid" texrepeat="20 20"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7" ambient="0.35 0.35 0.35"
           castshadow="false"/>
    <geom name="floor" type="plane" size="20 20 0.1" material="floor"/>

    <!-- Module 1 (head). A module's frame origin is its wheel-axle centre, one wheel radius above the floor;
         joints sit 0.06 m ahead of and behind it (module length 0.12 m). Module mass 0.416 kg each:
         body 0.376 + wheels 2 x 0.02; the head's body is 0.196 so that with the AX-12A (0.1) and the camera
         (0.08) it is 0.416 too. These are robot.module_length_m and module_mass_kg of the shipped configs;
         sim_harness.model.build_model(robot=cfg.robot) sets the spacing and body masses from the config. -->
    <body name="m1" pos="0 0 0.025">
      <freejoint name="root"/>
      <geom name="m1_body" class="body" mass="0.196"/>
      <geom name="m1_axle" class="axle"/>
      <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <!-- The pan axis stands on the wheel axle, so the head point (site "head", the robot's position)
           lies between the head's wheel contacts and does not sweep sideways when the head yaws. -->
      <geom name="ax12" type="box" size="0.016 0.025 0.019" pos="0 0 0.063" mass="0.1" rgba="0.2 0.2 0.2 1"/>
      <site name="head" pos="0 0 0.082" size="0.008" rgba="1 0 0 1"/>
      <body name="pan" pos="0 0 0.082">
        <!-- AX-12A: +z so a positive pan turns the camera counter-clockwise (camera yaw = head yaw + pan).
             1.5 N·m stall; damping 0.25 = 1.5 N·m / 6 rad/s no-load speed. -->
        <joint name="pan" type="hinge" axis="0 0 1" range="-2.443 2.443" damping="0.25" armature="0.003"/>
        <geom name="cam_body" type="box" size="0.0125 0.045 0.0125" pos="0.0175 0 0.013" mass="0.08"
              rgba="0.3 0.3 0.35 1"/>
        <!-- Looks along pan +x (a MuJoCo camera looks along its -z), image up = world up; 0.03 m ahead of the pan
             axis and 0.12 m above the floor (robot.yaml camera_ahead_of_pan_axis_m, camera_height_m).
             fovy 42.64 deg = the nominal D435i 640x480 intrinsics (fy 615 px): the colour stream's ~42 deg
             vertical FOV, which its 4:3 modes keep. -->
        <camera name="head_cam" pos="0.03 0 0.013" xyaxes="0 -1 0 0 0 1" fovy="42.642" resolution="640 480"/>
        <!-- The D435i's IMU (a BMI055) in librealsense's axes for it: x right, y down, z forward along the
             optical axis. Its gyro (sensor "head_gyro") reads the camera's true angular velocity; the camera twin
             samples it at the gyro's rate and adds the BMI055's noise and bias (sim_harness/twins/gyro.py). -->
        <site name="imu" pos="0.03 0 0.013" xyaxes="0 -1 0 0 0 -1" size="0.004" group="5"/>
      </body>
      <body name="m2" pos="-0.12 0 0">
        <joint name="j1" class="yaw" pos="0.06 0 0"/>
        <geom name="m2_body" class="body" mass="0.376"/>
        <geom name="m2_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m3" pos="-0.12 0 0">
        <joint name="j2" class="yaw" pos="0.06 0 0"/>
        <geom name="m3_body" class="body" mass="0.376"/>
        <geom name="m3_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m4" pos="-0.12 0 0">
        <joint name="j3" class="yaw" pos="0.06 0 0"/>
        <geom name="m4_body" class="body" mass="0.376"/>
        <geom name="m4_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m5" pos="-0.12 0 0">
        <joint name="j4" class="yaw" pos="0.06 0 0"/>
        <geom name="m5_body" class="body" mass="0.376"/>
        <geom name="m5_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m6" pos="-0.12 0 0">
        <joint name="j5" class="yaw" pos="0.06 0 0"/>
        <geom name="m6_body" class="body" mass="0.376"/>
        <geom name="m6_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m7" pos="-0.12 0 0">
        <joint name="j6" class="yaw" pos="0.06 0 0"/>
        <geom name="m7_body" class="body" mass="0.376"/>
        <geom name="m7_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m8" pos="-0.12 0 0">
        <joint name="j7" class="yaw" pos="0.06 0 0"/>
        <geom name="m8_body" class="body" mass="0.376"/>
        <geom name="m8_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      <body name="m9" pos="-0.12 0 0">
        <joint name="j8" class="yaw" pos="0.06 0 0"/>
        <geom name="m9_body" class="body" mass="0.376"/>
        <geom name="m9_axle" class="axle"/>
        <geom class="wheel" pos="0 0.045 0" mass="0.02"/><geom class="wheel" pos="0 -0.045 0" mass="0.02"/>
      </body></body></body></body></body></body></body></body>
    </body>
  </worldbody>

  <contact>
    <pair geom1="floor" geom2="m1_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m2_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m3_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m4_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m5_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m6_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m7_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m8_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
    <pair geom1="floor" geom2="m9_axle" condim="3" friction="1.0 0.02 0.005 0.0001 0.0001"/>
  </contact>

  <actuator>
    <position name="j1" joint="j1" class="servo"/>
    <position name="j2" joint="j2" class="servo"/>
    <position name="j3" joint="j3" class="servo"/>
    <position name="j4" joint="j4" class="servo"/>
    <position name="j5" joint="j5" class="servo"/>
    <position name="j6" joint="j6" class="servo"/>
    <position name="j7" joint="j7" class="servo"/>
    <position name="j8" joint="j8" class="servo"/>
    <position name="pan" joint="pan" kp="8" forcerange="-1.5 1.5" ctrlrange="-2.443 2.443"/>
  </actuator>
  <sensor>
    <gyro name="head_gyro" site="imu"/>
  </sensor>
</mujoco>
