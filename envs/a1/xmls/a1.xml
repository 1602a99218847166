<!--
  Unitree A1 for MuJoCo MJX, written for rl2ac-jax.

  Figures (masses, centres of mass, full inertia tensors, joint origins, joint ranges, foot
  sphere) are those of Unitree's A1 URDF as legged_gym ships it
  (resources/robots/a1/urdf/a1.urdf). URDF <inertia ixx iyy izz ixy ixz iyz> is written here as
  fullinertia="ixx iyy izz ixy ixz iyz"; the compiler diagonalises it (body_inertia holds the
  principal moments, body_iquat their frame). The URDF's 1 g imu_link is left out.
  Total mass: 4.713 + 4 x (0.696 + 1.013 + 0.166 + 0.06) = 12.453 kg.

  Choices made here (not in the URDF):
  - torque limit 33.5 Nm on every joint (Unitree's own A1 MJCF; the URDF says 20/55);
  - armature 0.01 kg m^2 (MuJoCo Menagerie unitree_a1), damping 0.01 Nm s/rad, no frictionloss
    (Menagerie uses damping 1-2 and frictionloss 0.2; we keep both tiny/off because joint
    friction is one of the paper's disturbances and Kd = 0.5 must stay the dominant damping);
  - only the four foot spheres and four knee spheres (r 0.025 m at each knee joint) collide, and
    only with the floor (contype 0 conaffinity 1; floor: contype 1 conaffinity 0): with feet alone a
    folding leg sank its knee 0.16-0.20 m through the floor; foot + knee spheres keep the whole calf
    above flat ground (a segment between two points above a plane stays above it), at the price of
    4 sphere-plane contacts. Trunk/thigh/calf geoms are visual (contype=conaffinity=0); the trunk
    touching the ground is a fall, detected geometrically by the env;
  - Newton solver, 3 iterations, 5 line-search iterations, pyramidal cone, eulerdamp off. Standing
    under PD one iteration converges (qacc equal to 100 iterations' within 1e-4), but in a gait
    with impratio 100 it does not: a scripted trot walks the wrong way round at 1 iteration, and
    matches a converged solve at 3 (benchmarks/solver_convergence.py);
  - impratio 100 (as MuJoCo Menagerie's A1): with the default 1, soft friction lets the PD-standing
    robot's feet creep outwards (~3 cm in 5 s, trunk sinking 2 cm); with 100 it holds (<3 mm).
-->
<mujoco model="unitree_a1">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" solver="Newton" iterations="3" ls_iterations="5" cone="pyramidal" impratio="100">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="a1">
      <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.01"/>
      <motor ctrlrange="-33.5 33.5" gear="1"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.802851455917 0.802851455917"/>
      </default>
      <default class="hip">
        <joint range="-1.0471975512 4.18879020479"/>
      </default>
      <default class="knee">
        <joint range="-2.69653369433 -0.916297857297"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" density="0" rgba="0.12 0.15 0.2 1"/>
      </default>
      <default class="knee_collision">
        <geom type="sphere" size="0.025" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001"
              density="0" rgba="0.3 0.3 0.3 1"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.02" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001"
              rgba="0.2 0.2 0.2 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="0" rgba="0.8 0.8 0.8 1"/>

    <body name="trunk" pos="0 0 0.3024" childclass="a1">
      <freejoint name="root"/>
      <inertial pos="0.012731 0.002186 0.000515" mass="4.713"
                fullinertia="0.01683993 0.056579028 0.064713601 8.3902e-05 0.000597679 2.5134e-05"/>
      <geom name="trunk_visual" class="visual" type="box" size="0.1335 0.097 0.057"/>
      <site name="imu" pos="0 0 0"/>

      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" mass="0.696"
                  fullinertia="0.000469246 0.00080749 0.000552929 9.409e-06 -3.42e-07 4.66e-07"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013"
                    fullinertia="0.005529065 0.005139339 0.001367788 -4.825e-06 0.000343869 -2.2448e-05"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom name="FR_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.015"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0.0 -0.107388" mass="0.166"
                      fullinertia="0.002997972 0.003014022 3.2426e-05 0.0 -0.000141163 0.0"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom name="FR_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.008"/>
            <geom name="FR_knee" class="knee_collision"/>
            <body name="FR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="FR_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" mass="0.696"
                  fullinertia="0.000469246 0.00080749 0.000552929 -9.409e-06 -3.42e-07 -4.66e-07"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013"
                    fullinertia="0.005529065 0.005139339 0.001367788 4.825e-06 0.000343869 2.2448e-05"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom name="FL_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.015"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0.0 -0.107388" mass="0.166"
                      fullinertia="0.002997972 0.003014022 3.2426e-05 0.0 -0.000141163 0.0"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom name="FL_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.008"/>
            <geom name="FL_knee" class="knee_collision"/>
            <body name="FL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="FL_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" mass="0.696"
                  fullinertia="0.000469246 0.00080749 0.000552929 -9.409e-06 3.42e-07 4.66e-07"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013"
                    fullinertia="0.005529065 0.005139339 0.001367788 -4.825e-06 0.000343869 -2.2448e-05"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom name="RR_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.015"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0.0 -0.107388" mass="0.166"
                      fullinertia="0.002997972 0.003014022 3.2426e-05 0.0 -0.000141163 0.0"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom name="RR_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.008"/>
            <geom name="RR_knee" class="knee_collision"/>
            <body name="RR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="RR_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" mass="0.696"
                  fullinertia="0.000469246 0.00080749 0.000552929 9.409e-06 3.42e-07 -4.66e-07"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013"
                    fullinertia="0.005529065 0.005139339 0.001367788 4.825e-06 0.000343869 2.2448e-05"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom name="RL_thigh_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.015"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0.0 -0.107388" mass="0.166"
                      fullinertia="0.002997972 0.003014022 3.2426e-05 0.0 -0.000141163 0.0"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom name="RL_calf_visual" class="visual" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.008"/>
            <geom name="RL_knee" class="knee_collision"/>
            <body name="RL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom name="RL_foot" class="foot"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="a1" name="FR_hip" joint="FR_hip_joint"/>
    <motor class="a1" name="FR_thigh" joint="FR_thigh_joint"/>
    <motor class="a1" name="FR_calf" joint="FR_calf_joint"/>
    <motor class="a1" name="FL_hip" joint="FL_hip_joint"/>
    <motor class="a1" name="FL_thigh" joint="FL_thigh_joint"/>
    <motor class="a1" name="FL_calf" joint="FL_calf_joint"/>
    <motor class="a1" name="RR_hip" joint="RR_hip_joint"/>
    <motor class="a1" name="RR_thigh" joint="RR_thigh_joint"/>
    <motor class="a1" name="RR_calf" joint="RR_calf_joint"/>
    <motor class="a1" name="RL_hip" joint="RL_hip_joint"/>
    <motor class="a1" name="RL_thigh" joint="RL_thigh_joint"/>
    <motor class="a1" name="RL_calf" joint="RL_calf_joint"/>
  </actuator>

  <sensor>
    <gyro name="gyro" site="imu"/>
    <velocimeter name="local_linvel" site="imu"/>
    <framequat name="orientation" objtype="site" objname="imu"/>
  </sensor>

  <keyframe>
    <!-- legged_gym A1 default_joint_angles; trunk height puts the lowest (front) feet on the floor -->
    <key name="home"
         qpos="0 0 0.3024 1 0 0 0
               -0.1 0.8 -1.5  0.1 0.8 -1.5  -0.1 1.0 -1.5  0.1 1.0 -1.5"
         ctrl="0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
