<!--
  AEROBULL: H-shaped coaxial octocopter with tilting back rotors, a shifting-mass
  plate and a rigid alignment frame, in front of a vertical wall.

  Numbers here are the defaults of aerobull_jax.params.Params. The variant builder
  (aerobull_jax/model.py) writes the geometry and masses from Params into this
  spec on every build, and tests/test_model.py checks that the defaults agree.

  Body frame: x_B toward the wall, z_B up, origin at the centre of geometry O_B.
  Rotor numbering (the seed's Fig. 4 is blank; this follows its text): front
  rotors 1, 2, 6, 7 are fixed, back rotors 3, 4, 5, 8 tilt together about y_B.
    top layer:    1 front-right CCW, 2 front-left CW, 3 back-left CCW, 4 back-right CW
    bottom layer: 6 under 1 (CW),   7 under 2 (CCW), 8 under 3 (CW),  5 under 4 (CCW)
  so the coaxial pairs (1,6) (2,7) (3,8) (4,5) spin in opposite directions.
  Each rotor is a site actuator: ctrl is its thrust in N along the site's z
  axis, and gear[5] = -sigma k_tau is the reaction drag torque about it
  (sigma = +1 for CCW).

  Contacts are explicit pairs only (every geom has contype = conaffinity = 0):
  frame tip against the wall, arm end effector against the wall, and four feet
  against the floor. The builder drops the foot pairs unless asked for them
  (model.build(floor_contacts=True)): the tasks fly, and MJX pays for every pair
  on every step.

  The friction cone is elliptic with impratio 10 (MuJoCo's advice for contacts that
  must not creep: the friction rows are solved 10x stiffer than the normal one). The
  pyramidal cone with impratio 1 let a stuck tip creep about 0.5 mm/s per N of
  tangential load, and the studies ask exactly whether friction holds
  (experiments/results/cone_compare.md).

  eulerdamp is off: the only joint damping is the arm's 0.001 N m s/rad, which
  explicit Euler integrates stably at dt = 2 ms, and the implicit form costs an
  extra factorization of the mass matrix on every step.
-->
<mujoco model="aerobull">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="Euler" cone="elliptic" impratio="10" solver="Newton"
          iterations="20" ls_iterations="10" tolerance="1e-8">
    <flag eulerdamp="disable"/>
  </option>
  <size memory="1M"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/>
    <quality shadowsize="2048"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".55 .6 .65" rgb2=".45 .5 .55" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
    <material name="wall" rgba=".75 .72 .66 1"/>
    <material name="carbon" rgba=".15 .15 .17 1"/>
    <material name="plate" rgba=".85 .45 .1 1"/>
    <material name="prop" rgba=".3 .6 .9 .45"/>
    <material name="tip" rgba=".9 .1 .1 1"/>
  </asset>

  <default>
    <geom contype="0" conaffinity="0" material="carbon"/>
    <site size="0.008" rgba="1 1 1 0.5" group="3"/>
    <default class="prop">
      <geom type="cylinder" size="0.06 0.002" material="prop"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 -1 3" dir="0 0.3 -1" directional="true"/>
    <light name="fill" pos="-1 -1 2" dir="1 0.5 -0.4" directional="true" diffuse="0.5 0.5 0.5"/>
    <camera name="side" pos="0.62 -1.05 1.22" xyaxes="1 0 0 0 0.25 1" fovy="40"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="grid"/>
    <geom name="wall" type="plane" pos="1.0 0 1.0" zaxis="-1 0 0" size="1.2 1.5 0.05" material="wall"/>

    <body name="base" pos="0 0 1.0">
      <freejoint name="root"/>
      <!-- ipos balances the tilt frame so that the CoM sits at O_B when l = 0. -->
      <inertial pos="0.007524752475 0 -0.004950495050" mass="2.02" diaginertia="0.025 0.02 0.04"/>
      <geom name="hull" type="box" size="0.05 0.06 0.02"/>
      <geom name="rail_left" type="capsule" fromto="-0.076 0.15 0.05 0.076 0.15 0.05" size="0.006"/>
      <geom name="rail_right" type="capsule" fromto="-0.076 -0.15 0.05 0.076 -0.15 0.05" size="0.006"/>
      <geom name="cross" type="capsule" fromto="0.076 -0.15 0.05 0.076 0.15 0.05" size="0.006"/>
      <geom name="spine" type="capsule" fromto="-0.076 0 0.05 0.076 0 0.05" size="0.006"/>
      <!-- alignment frame: from the front rotor line to the tip, at the rotor height h_r -->
      <geom name="frame" type="capsule" fromto="0.076 0 0.05 0.364 0 0.05" size="0.006"/>
      <geom name="tip" type="sphere" pos="0.364 0 0.05" size="0.012" material="tip"/>
      <site name="tip" pos="0.376 0 0.05"/>
      <!-- front rotors, fixed, axes along +z_B -->
      <site name="rotor1" pos="0.076 -0.15 0.065"/>
      <site name="rotor6" pos="0.076 -0.15 0.035"/>
      <site name="rotor2" pos="0.076 0.15 0.065"/>
      <site name="rotor7" pos="0.076 0.15 0.035"/>
      <geom name="prop1" class="prop" pos="0.076 -0.15 0.065"/>
      <geom name="prop6" class="prop" pos="0.076 -0.15 0.035"/>
      <geom name="prop2" class="prop" pos="0.076 0.15 0.065"/>
      <geom name="prop7" class="prop" pos="0.076 0.15 0.035"/>
      <!-- landing feet -->
      <geom name="leg1" type="capsule" fromto="0.06 0.08 -0.02 0.06 0.08 -0.09" size="0.004"/>
      <geom name="leg2" type="capsule" fromto="0.06 -0.08 -0.02 0.06 -0.08 -0.09" size="0.004"/>
      <geom name="leg3" type="capsule" fromto="-0.06 0.08 -0.02 -0.06 0.08 -0.09" size="0.004"/>
      <geom name="leg4" type="capsule" fromto="-0.06 -0.08 -0.02 -0.06 -0.08 -0.09" size="0.004"/>
      <geom name="foot1" type="sphere" pos="0.06 0.08 -0.1" size="0.01"/>
      <geom name="foot2" type="sphere" pos="0.06 -0.08 -0.1" size="0.01"/>
      <geom name="foot3" type="sphere" pos="-0.06 0.08 -0.1" size="0.01"/>
      <geom name="foot4" type="sphere" pos="-0.06 -0.08 -0.1" size="0.01"/>

      <!-- back rotors 3, 4, 5, 8 on one frame, tilting together about y_B by alpha; the
           servo's range is the seed's [-90, 90] deg, the stops are 2 deg beyond it -->
      <body name="tilt_frame" pos="-0.076 0 0.05">
        <joint name="tilt" type="hinge" axis="0 1 0" range="-1.6057029118 1.6057029118" armature="0.001"/>
        <inertial pos="0 0 0" mass="0.2" diaginertia="0.0015 0.0001 0.0015"/>
        <geom name="tilt_bar" type="capsule" fromto="0 -0.15 0 0 0.15 0" size="0.006"/>
        <site name="rotor3" pos="0 0.15 0.015"/>
        <site name="rotor8" pos="0 0.15 -0.015"/>
        <site name="rotor4" pos="0 -0.15 0.015"/>
        <site name="rotor5" pos="0 -0.15 -0.015"/>
        <geom name="prop3" class="prop" pos="0 0.15 0.015"/>
        <geom name="prop8" class="prop" pos="0 0.15 -0.015"/>
        <geom name="prop4" class="prop" pos="0 -0.15 0.015"/>
        <geom name="prop5" class="prop" pos="0 -0.15 -0.015"/>
      </body>

      <!-- shifting-mass plate on a slide along x_B. m_S counts the plate, the arm and
           its tool (seed: the arm is on the plate). The plate body's ipos puts the CoM
           of plate + stowed arm at x_B = l, so d = (m_S/m) l holds (seed eq. (4)). -->
      <body name="plate" pos="0 0 0">
        <joint name="plate" type="slide" axis="1 0 0" range="0 0.316" armature="0.1"/>
        <inertial pos="-0.002246644283 0 0" mass="0.78" diaginertia="0.000676 0.000962 0.001586"/>
        <geom name="plate" type="box" size="0.06 0.05 0.01" material="plate"/>
        <site name="arm_mount" pos="0 0 0.1"/>
        <!-- 2-DoF arm in the x_B-z_B plane (seed Fig. 10a). Both hinges turn about +y_B,
             so a positive angle turns the link from +x_B toward -z_B. -->
        <body name="arm_link1" pos="0 0 0.1">
          <joint name="arm_q1" type="hinge" axis="0 1 0" range="-3.1 3.1" armature="0.0001" damping="0.001"/>
          <inertial pos="0.025 0 0" mass="0.02" diaginertia="1e-6 4.266666667e-6 4.266666667e-6"/>
          <geom name="arm_link1" type="capsule" fromto="0 0 0 0.05 0 0" size="0.005" material="plate"/>
          <body name="arm_link2" pos="0.05 0 0">
            <joint name="arm_q2" type="hinge" axis="0 1 0" range="-3.1 3.1" armature="0.0001" damping="0.001"/>
            <inertial pos="0.025 0 0" mass="0.02" diaginertia="1e-6 4.266666667e-6 4.266666667e-6"/>
            <geom name="arm_link2" type="capsule" fromto="0 0 0 0.05 0 0" size="0.005" material="plate"/>
            <body name="tool" pos="0.05 0 0">
              <inertial pos="0 0 0" mass="0.08" diaginertia="1e-5 1e-5 1e-5"/>
              <geom name="ee" type="sphere" size="0.01" material="tip"/>
              <site name="ee" pos="0 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <pair name="tip_wall" geom1="tip" geom2="wall" condim="3" friction="0.5 0.5 0.005 0.0001 0.0001"/>
    <pair name="ee_wall" geom1="ee" geom2="wall" condim="3" friction="0.5 0.5 0.005 0.0001 0.0001"/>
    <pair name="foot1_floor" geom1="foot1" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair name="foot2_floor" geom1="foot2" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair name="foot3_floor" geom1="foot3" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
    <pair name="foot4_floor" geom1="foot4" geom2="floor" condim="3" friction="1 1 0.005 0.0001 0.0001"/>
  </contact>

  <actuator>
    <!-- thrust in N; gear[5] = -sigma k_tau, sigma = +1 for a CCW rotor; the thrust follows
         ctrl through a first-order lag of 30 ms (filterexact), the tilt servo is limited to
         2 N m and the plate drive to 40 N (Params.motor_tau, servo_tau_max, plate_f_max) -->
    <general name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor2" site="rotor2" gear="0 0 1 0 0 0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor4" site="rotor4" gear="0 0 1 0 0 0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor5" site="rotor5" gear="0 0 1 0 0 -0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor6" site="rotor6" gear="0 0 1 0 0 0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor7" site="rotor7" gear="0 0 1 0 0 -0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <general name="rotor8" site="rotor8" gear="0 0 1 0 0 0.016" ctrlrange="0 10" dyntype="filterexact" dynprm="0.03"/>
    <position name="tilt" joint="tilt" kp="2" kv="0.08" ctrlrange="-1.5707963268 1.5707963268" forcerange="-2 2"/>
    <position name="plate" joint="plate" kp="4000" kv="120" ctrlrange="0 0.316" forcerange="-40 40"/>
    <!-- arm joint torques in N m, limited like small servos -->
    <motor name="arm_q1" joint="arm_q1" ctrlrange="-1.5 1.5"/>
    <motor name="arm_q2" joint="arm_q2" ctrlrange="-1.5 1.5"/>
  </actuator>
</mujoco>
