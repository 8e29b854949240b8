<!--
Barrett WAM, 7 cable-driven, torque-controlled revolute joints (the robot of the report's
Sec. 1.3), for the `compliant` package. Written by hand for this project from published figures;
no file of another project was copied.

Provenance (what comes from where):
- Kinematics: Barrett's Denavit-Hartenberg description of the 7-DOF WAM (WAM User's Guide and
  WAM Inertial Specifications AC-02): shoulder (J1/J2 axes) 0.346 m above the base,
  a3 = 0.045 m, d3 = 0.55 m, a4 = -0.045 m, d5 = 0.3 m, d7 = 0.06 m, twists
  (-pi/2, pi/2, -pi/2, pi/2, -pi/2, pi/2, 0). At q = 0 the arm points straight up; the axes are
  z, y, z, y, z, y, z of the base, the elbow axis 0.045 m in front of the arm's line.
- Link masses 10.768, 3.875, 1.802, 2.400, 0.124, 0.418, 0.069 kg (links 1..7, link 4 with the
  wrist motors): Barrett's WAM Inertial Specifications AC-02, as quoted by many public models.
- Armature (the drives' rotor inertia reflected at the joint output) 0.2052, 0.0944, 0.0944,
  0.0346, 0.00158, 0.00164, 0.000318 kg m^2, and the drive ratios 42, 28.25, 28.25, 18, 9.48,
  9.48, 14.93 used below: Barrett's published drive inertias ("Total Reflected Inertia at
  Output").
- Torque limits: the motors' maximum continuous torque (1.49 N m for J1-J4, 0.356 for J5-J6,
  0.091 for J7, Barrett's motor specification) times the drive ratio: 62.6, 42.1, 42.1, 26.8,
  3.37, 3.37, 1.36 N m. The J2/J3 cable differential, which shares two motors between the two
  joints, is not modelled: each joint gets its own limit.
- Viscous joint damping 1.27, 0.575, 0.575, 0.234, 0.0077, 0.0077, 0.0027 N m s/rad: the motors'
  published viscous friction (7.549e-5, 8.899e-6, 1.259e-6 N m/rpm) reflected through the drive
  ratio squared.
- Joint limits +-2.6, +-2.0, +-2.8, -0.9..3.1, -4.76..1.24, +-1.57, +-3.0 rad: the ranges quoted
  for the 7-DOF WAM by Barrett's documentation and public models (not re-checked against a
  particular unit's calibration).
- APPROXIMATED (not from the specification): centres of mass on the links' axes (link 1 0.12 m
  below the shoulder, inside the base tower; the others at the middle of their segment) and
  diagonal inertias of uniform solid cylinders or spheres of the link's mass. Barrett publishes
  full tensors in frames that this file does not reproduce.
- Not modelled: the cable differential, Coulomb friction, cable elasticity, a hand.

The wrist is light (J7: 3.9e-4 kg m^2 with the armature) and weak (1.36 N m): controllers need
wrist gains far below those of the LWR4+ (rotational damping of about 0.05 N m s/rad at a 1 ms
step; larger values integrate beyond the stability limit of the explicit step).
The full-pose skills' tracking law takes a rotational stiffness up to 15.6 N m/rad on this wrist
(J7's 1.36 N m at a 5 deg error; damping 2 sqrt(K_R 3.9e-4) <= 0.16 N m s/rad); the skills the
README measures on the WAM ran at it without
saturating: compliant.sim.pose_tracking.WAM_WRIST_STIFFNESS_MAX.

Frames (sites): "shoulder" (J2 axis), "elbow" (J4 axis), "wrist" (J6 axis) and "flange"
(0.06 m beyond the wrist; z out of the flange). A 1 g "tool" body is welded at the flange so
that the force/torque sensor at the flange measures the interaction between the tool and the arm.

Collision: one capsule per link (contype 1, conaffinity 0): links collide with the floor and
scene objects (conaffinity 1) but not with each other (self-collision is not modelled).

Time step 1 ms, gravity -9.81 m/s^2 along z of the base frame; the base sits at the origin.
-->
<mujoco model="barrett_wam7">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler"/>

  <default>
    <joint type="hinge" limited="true"/>
    <geom type="capsule" contype="1" conaffinity="0" condim="3" friction="0.8 0.005 0.0001"
          rgba="0.85 0.85 0.88 1"/>
    <site size="0.01" rgba="0.2 0.2 0.9 1"/>
    <motor ctrllimited="true"/>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.05" contype="0" conaffinity="1"
          rgba="0.8 0.8 0.8 1"/>

    <body name="base" pos="0 0 0">
      <geom name="base_geom" type="cylinder" size="0.1 0.1" pos="0 0 0.1"
            contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>

      <body name="link1" pos="0 0 0.346">
        <joint name="j1" axis="0 0 1" range="-2.6 2.6" damping="1.27" armature="0.2052"/>
        <inertial pos="0 0 -0.12" mass="10.768" diaginertia="0.0830 0.0830 0.0538"/>
        <geom name="link1_geom" fromto="0 0 -0.13 0 0 -0.02" size="0.1"/>

        <body name="link2" pos="0 0 0">
          <joint name="j2" axis="0 1 0" range="-2.0 2.0" damping="0.575" armature="0.0944"/>
          <inertial pos="0 0 0" mass="3.875" diaginertia="0.0124 0.0124 0.0124"/>
          <geom name="link2_geom" fromto="0 -0.07 0 0 0.07 0" size="0.08"/>
          <site name="shoulder" pos="0 0 0"/>

          <body name="link3" pos="0 0 0">
            <joint name="j3" axis="0 0 1" range="-2.8 2.8" damping="0.575" armature="0.0944"/>
            <inertial pos="0 0 0.275" mass="1.802" diaginertia="0.0465 0.0465 0.00225"/>
            <geom name="link3_geom" fromto="0 0 0.1 0 0 0.5" size="0.05"/>

            <body name="link4" pos="0.045 0 0.55">
              <joint name="j4" axis="0 1 0" range="-0.9 3.1" damping="0.234" armature="0.0346"/>
              <inertial pos="-0.045 0 0.15" mass="2.400" diaginertia="0.0192 0.0192 0.00243"/>
              <geom name="link4_geom" fromto="-0.045 0 0.06 -0.045 0 0.24" size="0.045"/>
              <site name="elbow" pos="0 0 0"/>

              <body name="link5" pos="-0.045 0 0.3">
                <joint name="j5" axis="0 0 1" range="-4.76 1.24" damping="0.0077"
                       armature="0.00158"/>
                <inertial pos="0 0 0" mass="0.124" diaginertia="7.9e-5 7.9e-5 7.9e-5"/>
                <geom name="link5_geom" type="sphere" size="0.04"/>

                <body name="link6" pos="0 0 0">
                  <joint name="j6" axis="0 1 0" range="-1.57 1.57" damping="0.0077"
                         armature="0.00164"/>
                  <inertial pos="0 0 0.02" mass="0.418" diaginertia="4.2e-4 4.2e-4 4.2e-4"/>
                  <site name="wrist" pos="0 0 0"/>

                  <body name="link7" pos="0 0 0">
                    <joint name="j7" axis="0 0 1" range="-3.0 3.0" damping="0.0027"
                           armature="0.000318"/>
                    <inertial pos="0 0 0.04" mass="0.069" diaginertia="3.0e-5 3.0e-5 5.5e-5"/>
                    <geom name="link7_geom" fromto="0 0 0.03 0 0 0.05" size="0.04"
                          rgba="0.3 0.3 0.3 1"/>

                    <body name="tool" pos="0 0 0.06">
                      <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
                      <geom name="tool_geom" type="sphere" size="0.02" pos="0 0 0.02"
                            rgba="0.2 0.2 0.2 1"/>
                      <site name="flange" pos="0 0 0"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="m1" joint="j1" gear="1" ctrlrange="-62.6 62.6"/>
    <motor name="m2" joint="j2" gear="1" ctrlrange="-42.1 42.1"/>
    <motor name="m3" joint="j3" gear="1" ctrlrange="-42.1 42.1"/>
    <motor name="m4" joint="j4" gear="1" ctrlrange="-26.8 26.8"/>
    <motor name="m5" joint="j5" gear="1" ctrlrange="-3.37 3.37"/>
    <motor name="m6" joint="j6" gear="1" ctrlrange="-3.37 3.37"/>
    <motor name="m7" joint="j7" gear="1" ctrlrange="-1.36 1.36"/>
  </actuator>

  <!-- "home": shoulder forward 0.6 rad, elbow bent 1.8 rad, wrist pitched 0.7 rad, so the tool
       points down (flange z along -z of the base) in front of the robot. -->
  <keyframe>
    <key name="home" qpos="0 0.6 0 1.8 0 0.741593 0"/>
  </keyframe>

  <sensor>
    <force name="flange_force" site="flange"/>
    <torque name="flange_torque" site="flange"/>
  </sensor>
</mujoco>
