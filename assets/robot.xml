<!--
  A small differential-drive robot for mjnav, in metres and kilograms.

  Frame: x forward, y left, z up; the origin is on the ground under the wheel axle.
  Footprint: a disc of radius 0.14 m (0.28 m across), which leaves a clear margin in a
  0.5 m cell. Two driven wheels (radius 0.04 m, 0.22 m apart) on hinge joints with
  velocity actuators; two frictionless casters keep it level. The chassis colour is
  set per robot by mjnav.physics.robot.RobotBuilder. The free joint is added by the
  arena when it attaches the robot.

  Velocity actuators on light wheels are stiff: keep integrator="implicitfast"
  (Euler diverges at a 5 ms step).
-->
<mujoco model="mjnav_robot">
  <compiler angle="degree" autolimits="true"/>
  <option integrator="implicitfast"/>

  <asset>
    <!-- specular 0: a top-down camera under a headlight would see a hot spot otherwise. -->
    <material name="paint" rgba="0.8 0.2 0.2 1" specular="0" shininess="0"/>
    <material name="trim" rgba="0.5 0.12 0.12 1" specular="0" shininess="0"/>
    <material name="rubber" rgba="0.12 0.12 0.12 1" specular="0" shininess="0"/>
  </asset>

  <default>
    <default class="wheel">
      <!-- The tyre touches the floor as a sphere: one contact point per wheel, where a
           cylinder against a plane gives edge contacts that chatter. -->
      <geom type="sphere" size="0.04" mass="0.15" group="3" friction="1.2 0.005 0.0001"
            contype="0" conaffinity="1" condim="3"/>
      <joint type="hinge" axis="0 1 0" damping="0.001" armature="0.0005"/>
    </default>
    <default class="tyre">
      <geom type="cylinder" size="0.04 0.012" zaxis="0 1 0" mass="0" material="rubber"
            contype="0" conaffinity="0"/>
    </default>
    <default class="caster">
      <!-- condim 1: a frictionless point contact, i.e. a free-rolling caster ball. The
           casters float 3 mm above the floor: the wheels carry the weight (traction),
           the casters only stop the chassis from pitching. -->
      <geom type="sphere" size="0.02" mass="0.02" condim="1" rgba="0.5 0.5 0.5 1"
            contype="0" conaffinity="1"/>
    </default>
  </default>

  <worldbody>
    <body name="chassis">
      <!-- The collision shape against walls and other robots (ROBOT_BIT=4, walls WALL_BIT=2). -->
      <geom name="chassis_geom" type="cylinder" size="0.14 0.03" pos="0 0 0.065" mass="2.0"
            material="paint" contype="4" conaffinity="6" condim="3" friction="0.3"/>
      <!-- A darker nose shows the heading in videos; same hue, so perception reads robot. -->
      <geom name="nose" type="box" size="0.03 0.03 0.004" pos="0.09 0 0.097" mass="0.001"
            material="trim" contype="0" conaffinity="0"/>
      <geom name="caster_front" class="caster" pos="0.1 0 0.021"/>
      <geom name="caster_back" class="caster" pos="-0.1 0 0.021"/>
      <body name="left_wheel" pos="0 0.11 0.04">
        <joint name="left_wheel_joint" class="wheel"/>
        <geom name="left_wheel_geom" class="wheel"/>
        <geom name="left_tyre" class="tyre"/>
      </body>
      <body name="right_wheel" pos="0 -0.11 0.04">
        <joint name="right_wheel_joint" class="wheel"/>
        <geom name="right_wheel_geom" class="wheel"/>
        <geom name="right_tyre" class="tyre"/>
      </body>
      <body name="camera_mount" pos="0.12 0 0.11">
        <geom name="camera_housing" type="box" size="0.01 0.02 0.01" mass="0.001"
              material="trim" contype="0" conaffinity="0"/>
        <camera name="fpv_camera" mode="fixed" xyaxes="0 -1 0 0 0 1" fovy="75"/>
      </body>
      <!-- mode="track": follows the chassis position, orientation fixed in the world frame
           (looking straight down, image up = north). Height and fovy are set by the
           builder so that the view spans exactly view x view cells on the floor. -->
      <camera name="ego_camera" mode="track" pos="0 0 7" fovy="28"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="left_motor" joint="left_wheel_joint" kv="1.0" ctrlrange="-80 80"
              forcerange="-0.7 0.7"/>
    <velocity name="right_motor" joint="right_wheel_joint" kv="1.0" ctrlrange="-80 80"
              forcerange="-0.7 0.7"/>
  </actuator>
</mujoco>
