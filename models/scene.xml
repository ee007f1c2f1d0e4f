<mujoco model="hexapod_rig">
  <!-- The mujoco plant: a Stewart-platform hexapod table carrying the test bench, a load
    cell per link of the specimen, the links to their fixed anchors (the paper's: four cords
    up to the support point O; models/README.md). models/hexapod.py fills in the numbers
    that vary with the scenario and, at the scene_ lines, the sections shared with the twin
    (shared.xml.template); each "each" block is written once per leg or link. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.00048828125" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <statistic center="0 0 1.3" extent="3.5"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="135" elevation="-20" offwidth="1280" offheight="720"/>
  </visual>
  <default>
    <default class="rig">
      <geom contype="0" conaffinity="0"/>
      <default class="visual">
        <geom group="2" density="0" material="steel"/>
        <default class="support_frame">
          <geom type="box" material="support"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1"/>
      </default>
      <!-- A cord: a spatial tendon from its anchor to its fixed anchor, driven by a general
        actuator of force ctrl + k l0 - k L - c dL/dt (models/README.md, the cords); the law's
        numbers here when every link shares them, on each actuator otherwise. -->
      <default class="cord">
        <tendon width="0.012" rgba="0.1 0.1 0.1 1"/>
        <general gainprm="1" biastype="affine" biasprm="11749.89362 -10000 -40" forcelimited="true" ctrllimited="false"
          forcerange="-1000000 0"/>
      </default>
      <!-- The two hinges of a leg's universal joint at the base. -->
      <default class="universal">
        <joint type="hinge" armature="0.1" damping="10"/>
      </default>
      <!-- A leg's stroke: the rod slides in its cylinder, stiff end stops at +-stroke. -->
      <default class="stroke">
        <joint type="slide" axis="0 0 1" range="-0.125 0.125" armature="0.1" solreflimit="0.0009765625 1"/>
      </default>
      <!-- The spherical joint of a leg at the plate, closing the kinematic loop. -->
      <default class="loop_closure">
        <equality solref="0.0009765625 1" solimp="0.95 0.99 0.001 0.5 2"/>
      </default>
      <!-- Leg drives (hexapod.actuator): a PID position servo on the leg extension, or the
        piston force of bench/plants/hydraulics.py, set every physics step (N). -->
      <default class="leg_servo">
        <pid kp="2763489.232" kv="43982.29715" ki="552697.8465" input="pos" ctrlrange="-0.125 0.125"/>
      </default>
      <default class="leg_hydraulic">
        <general gainprm="1" ctrllimited="false"/>
      </default>
      <default class="load_cell">
        <site size="0.02" rgba="0.9 0.6 0.1 1" group="4"/>
      </default>
    </default>
  </default>
  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.55 0.65 0.8" rgb2="0.1 0.12 0.15"
      width="512" height="512"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.3"
      width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    <material name="steel" rgba="0.62 0.64 0.68 1"/>
    <material name="support" rgba="0.45 0.5 0.4 1"/>
    <material name="table" rgba="0.25 0.42 0.62 1"/>
    <material name="bench" rgba="0.85 0.55 0.15 1"/>
    <material name="cylinder" rgba="0.3 0.3 0.33 1"/>
    <material name="rod" rgba="0.85 0.86 0.9 1"/>
    <material name="load_cell" rgba="0.8 0.15 0.15 1"/>
  </asset>
  <worldbody>
    <light name="key" pos="3 -3 6" dir="-0.45 0.45 -0.77" directional="true" castshadow="false"/>
    <camera name="overview" pos="5.2 -2.1 2.9" xyaxes="0.3744630496 0.9272418371 -0 -0.2543956527 0.1027367059 0.9616277976"/>
    <geom name="floor" class="collision" group="0" type="plane" size="0 0 0.05" material="floor"/>
    <site name="support_point" pos="0 0 2.36" size="0.03" rgba="0.9 0.9 0.2 1"/>
    <!-- The fixed anchors other than O (the floor, a wall), one world site per such link. -->
    <!-- Posts at the corners of a square and two diagonal beams across their tops. -->
    <geom name="support_post_1" class="support_frame" size="0.05 0.05 1.24" pos="-0.95 -0.95 1.24"/>
    <geom name="support_post_2" class="support_frame" size="0.05 0.05 1.24" pos="0.95 -0.95 1.24"/>
    <geom name="support_post_3" class="support_frame" size="0.05 0.05 1.24" pos="0.95 0.95 1.24"/>
    <geom name="support_post_4" class="support_frame" size="0.05 0.05 1.24" pos="-0.95 0.95 1.24"/>
    <geom name="support_beam_1" class="support_frame" size="1.343502884 0.05 0.05" pos="0 0 2.53"
      euler="0 0 0.7853981634"/>
    <geom name="support_beam_2" class="support_frame" size="1.343502884 0.05 0.05" pos="0 0 2.53"
      euler="0 0 -0.7853981634"/>
    <light name="fill" pos="-3 3 5" dir="0.5 -0.5 -0.7" directional="true" diffuse="0.3 0.3 0.3"
      castshadow="false"/>
    <camera name="side" pos="0 -5.5 1.8" xyaxes="1 -0 0 0 0.03633961811 0.9993394979"/>
    <geom name="support_hanger" class="support_frame" type="cylinder" size="0.03 0.06"
      pos="0 0 2.42"/>
    <geom name="base_mount_1" class="visual" type="cylinder" material="cylinder" size="0.1 0.125"
      pos="1.230908174 -0.217635172 0.125"/>
    <geom name="base_mount_2" class="visual" type="cylinder" material="cylinder" size="0.1 0.125"
      pos="1.230908174 0.217635172 0.125"/>
    <geom name="base_mount_3" class="visual" type="cylinder" material="cylinder" size="0.1 0.125"
      pos="-0.4269764991 1.174815334 0.125"/>
    <geom name="base_mount_4" class="visual" type="cylinder" material="cylinder" size="0.1 0.125"
      pos="-0.8039316745 0.9571801621 0.125"/>
    <geom name="base_mount_5" class="visual" type="cylinder" material="cylinder" size="0.1 0.125"
      pos="-0.8039316745 -0.9571801621 0.125"/>
    <geom name="base_mount_6" class="visual" type="cylinder" material="cylinder" size="0.1 0.125"
      pos="-0.4269764991 -1.174815334 0.125"/>
    <!-- The table: a free body whose frame is the table surface (origin at its centre, the
      plane of the paper's cord anchors P1..P4), the frame of the links' bench anchors. -->
    <body name="table" pos="0 0 1.45">
      <freejoint name="table"/>
      <inertial pos="0 0 -0.15" mass="900" diaginertia="198.75 198.75 384"/>
      <geom name="table_plate" class="visual" type="box" material="table" size="0.8 0.8 0.04"
        pos="0 0 -0.14"/>
      <geom name="bench_rail_x_pos" class="visual" type="box" material="bench" size="0.04 0.61 0.03"
        pos="0.5 0 -0.07"/>
      <geom name="bench_rail_x_neg" class="visual" type="box" material="bench" size="0.04 0.61 0.03"
        pos="-0.5 0 -0.07"/>
      <geom name="bench_cross" class="visual" type="box" material="bench" size="0.5 0.04 0.03"
        pos="0 0 -0.07"/>
      <site name="table_surface" pos="0 0 0" size="0.02" rgba="0.2 0.9 0.2 1" group="4"/>
      <site name="table_joint_1" pos="0.5466735387 -0.6508825102 -0.2" size="0.03" group="4"/>
      <geom name="table_clevis_1" class="visual" type="sphere" size="0.06" pos="0.5466735387 -0.6508825102 -0.2"/>
      <site name="table_joint_2" pos="0.5466735387 0.6508825102 -0.2" size="0.03" group="4"/>
      <geom name="table_clevis_2" class="visual" type="sphere" size="0.06" pos="0.5466735387 0.6508825102 -0.2"/>
      <site name="table_joint_3" pos="0.2903440194 0.7988744272 -0.2" size="0.03" group="4"/>
      <geom name="table_clevis_3" class="visual" type="sphere" size="0.06" pos="0.2903440194 0.7988744272 -0.2"/>
      <site name="table_joint_4" pos="-0.8370175581 0.147991917 -0.2" size="0.03" group="4"/>
      <geom name="table_clevis_4" class="visual" type="sphere" size="0.06" pos="-0.8370175581 0.147991917 -0.2"/>
      <site name="table_joint_5" pos="-0.8370175581 -0.147991917 -0.2" size="0.03" group="4"/>
      <geom name="table_clevis_5" class="visual" type="sphere" size="0.06" pos="-0.8370175581 -0.147991917 -0.2"/>
      <site name="table_joint_6" pos="0.2903440194 -0.7988744272 -0.2" size="0.03" group="4"/>
      <geom name="table_clevis_6" class="visual" type="sphere" size="0.06" pos="0.2903440194 -0.7988744272 -0.2"/>
      <!-- A load cell at each link's bench anchor (the paper's: P1..P4), carrying the link's
        anchor. -->
      <body name="load_cell_1" pos="-0.5 0.55 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="8e-05 8e-05 8e-05"/>
        <geom name="load_cell_1" class="visual" type="cylinder" size="0.045 0.03" pos="0 0 -0.03"
          material="load_cell"/>
        <site name="load_cell_1" class="load_cell"/>
        <site name="cord_anchor_1" size="0.015" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="load_cell_2" pos="0.5 0.55 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="8e-05 8e-05 8e-05"/>
        <geom name="load_cell_2" class="visual" type="cylinder" size="0.045 0.03" pos="0 0 -0.03"
          material="load_cell"/>
        <site name="load_cell_2" class="load_cell"/>
        <site name="cord_anchor_2" size="0.015" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="load_cell_3" pos="0.5 -0.55 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="8e-05 8e-05 8e-05"/>
        <geom name="load_cell_3" class="visual" type="cylinder" size="0.045 0.03" pos="0 0 -0.03"
          material="load_cell"/>
        <site name="load_cell_3" class="load_cell"/>
        <site name="cord_anchor_3" size="0.015" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="load_cell_4" pos="-0.5 -0.55 0">
        <inertial pos="0 0 0" mass="0.1" diaginertia="8e-05 8e-05 8e-05"/>
        <geom name="load_cell_4" class="visual" type="cylinder" size="0.045 0.03" pos="0 0 -0.03"
          material="load_cell"/>
        <site name="load_cell_4" class="load_cell"/>
        <site name="cord_anchor_4" size="0.015" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
    <!-- Legs: a cylinder on a universal joint at the base, a rod sliding in it; the rod tip is
      the spherical joint at the plate (the leg_i_ball equalities). -->
    <body name="leg_1_cylinder" pos="1.230908174 -0.217635172 0.25" quat="0.9426333934 0.1785864968 -0.2820445867 0">
      <joint name="leg_1_base_x" class="universal" axis="1 0 0"/>
      <joint name="leg_1_base_y" class="universal" axis="0 1 0"/>
      <inertial pos="0 0 0.3538727837" mass="60" diaginertia="2.578018941 2.578018941 0.147"/>
      <geom name="leg_1_cylinder" class="visual" type="cylinder" material="cylinder" size="0.07 0.3538727837"
        pos="0 0 0.3538727837"/>
      <body name="leg_1_rod">
        <joint name="leg_1_stroke" class="stroke"/>
        <inertial pos="0 0 0.9329373389" mass="25" diaginertia="1.051205809 1.051205809 0.0153125"/>
        <geom name="leg_1_rod" class="visual" type="cylinder" material="rod" size="0.035 0.3538727837"
          pos="0 0 0.9329373389"/>
        <site name="leg_1_tip" pos="0 0 1.286810123" size="0.02" group="4"/>
      </body>
    </body>
    <body name="leg_2_cylinder" pos="1.230908174 0.217635172 0.25" quat="0.9426333934 -0.1785864968 -0.2820445867 0">
      <joint name="leg_2_base_x" class="universal" axis="1 0 0"/>
      <joint name="leg_2_base_y" class="universal" axis="0 1 0"/>
      <inertial pos="0 0 0.3538727837" mass="60" diaginertia="2.578018941 2.578018941 0.147"/>
      <geom name="leg_2_cylinder" class="visual" type="cylinder" material="cylinder" size="0.07 0.3538727837"
        pos="0 0 0.3538727837"/>
      <body name="leg_2_rod">
        <joint name="leg_2_stroke" class="stroke"/>
        <inertial pos="0 0 0.9329373389" mass="25" diaginertia="1.051205809 1.051205809 0.0153125"/>
        <geom name="leg_2_rod" class="visual" type="cylinder" material="rod" size="0.035 0.3538727837"
          pos="0 0 0.9329373389"/>
        <site name="leg_2_tip" pos="0 0 1.286810123" size="0.02" group="4"/>
      </body>
    </body>
    <body name="leg_3_cylinder" pos="-0.4269764991 1.174815334 0.25" quat="0.9426333934 0.1549645287 0.2956827363 -0">
      <joint name="leg_3_base_x" class="universal" axis="1 0 0"/>
      <joint name="leg_3_base_y" class="universal" axis="0 1 0"/>
      <inertial pos="0 0 0.3538727837" mass="60" diaginertia="2.578018941 2.578018941 0.147"/>
      <geom name="leg_3_cylinder" class="visual" type="cylinder" material="cylinder" size="0.07 0.3538727837"
        pos="0 0 0.3538727837"/>
      <body name="leg_3_rod">
        <joint name="leg_3_stroke" class="stroke"/>
        <inertial pos="0 0 0.9329373389" mass="25" diaginertia="1.051205809 1.051205809 0.0153125"/>
        <geom name="leg_3_rod" class="visual" type="cylinder" material="rod" size="0.035 0.3538727837"
          pos="0 0 0.9329373389"/>
        <site name="leg_3_tip" pos="0 0 1.286810123" size="0.02" group="4"/>
      </body>
    </body>
    <body name="leg_4_cylinder" pos="-0.8039316745 0.9571801621 0.25" quat="0.9426333934 0.3335510254 -0.01363814965 0">
      <joint name="leg_4_base_x" class="universal" axis="1 0 0"/>
      <joint name="leg_4_base_y" class="universal" axis="0 1 0"/>
      <inertial pos="0 0 0.3538727837" mass="60" diaginertia="2.578018941 2.578018941 0.147"/>
      <geom name="leg_4_cylinder" class="visual" type="cylinder" material="cylinder" size="0.07 0.3538727837"
        pos="0 0 0.3538727837"/>
      <body name="leg_4_rod">
        <joint name="leg_4_stroke" class="stroke"/>
        <inertial pos="0 0 0.9329373389" mass="25" diaginertia="1.051205809 1.051205809 0.0153125"/>
        <geom name="leg_4_rod" class="visual" type="cylinder" material="rod" size="0.035 0.3538727837"
          pos="0 0 0.9329373389"/>
        <site name="leg_4_tip" pos="0 0 1.286810123" size="0.02" group="4"/>
      </body>
    </body>
    <body name="leg_5_cylinder" pos="-0.8039316745 -0.9571801621 0.25" quat="0.9426333934 -0.3335510254 -0.01363814965 0">
      <joint name="leg_5_base_x" class="universal" axis="1 0 0"/>
      <joint name="leg_5_base_y" class="universal" axis="0 1 0"/>
      <inertial pos="0 0 0.3538727837" mass="60" diaginertia="2.578018941 2.578018941 0.147"/>
      <geom name="leg_5_cylinder" class="visual" type="cylinder" material="cylinder" size="0.07 0.3538727837"
        pos="0 0 0.3538727837"/>
      <body name="leg_5_rod">
        <joint name="leg_5_stroke" class="stroke"/>
        <inertial pos="0 0 0.9329373389" mass="25" diaginertia="1.051205809 1.051205809 0.0153125"/>
        <geom name="leg_5_rod" class="visual" type="cylinder" material="rod" size="0.035 0.3538727837"
          pos="0 0 0.9329373389"/>
        <site name="leg_5_tip" pos="0 0 1.286810123" size="0.02" group="4"/>
      </body>
    </body>
    <body name="leg_6_cylinder" pos="-0.4269764991 -1.174815334 0.25" quat="0.9426333934 -0.1549645287 0.2956827363 0">
      <joint name="leg_6_base_x" class="universal" axis="1 0 0"/>
      <joint name="leg_6_base_y" class="universal" axis="0 1 0"/>
      <inertial pos="0 0 0.3538727837" mass="60" diaginertia="2.578018941 2.578018941 0.147"/>
      <geom name="leg_6_cylinder" class="visual" type="cylinder" material="cylinder" size="0.07 0.3538727837"
        pos="0 0 0.3538727837"/>
      <body name="leg_6_rod">
        <joint name="leg_6_stroke" class="stroke"/>
        <inertial pos="0 0 0.9329373389" mass="25" diaginertia="1.051205809 1.051205809 0.0153125"/>
        <geom name="leg_6_rod" class="visual" type="cylinder" material="rod" size="0.035 0.3538727837"
          pos="0 0 0.9329373389"/>
        <site name="leg_6_tip" pos="0 0 1.286810123" size="0.02" group="4"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="cord_1" class="cord">
      <site site="cord_anchor_1"/>
      <site site="support_point"/>
    </spatial>
    <spatial name="cord_2" class="cord">
      <site site="cord_anchor_2"/>
      <site site="support_point"/>
    </spatial>
    <spatial name="cord_3" class="cord">
      <site site="cord_anchor_3"/>
      <site site="support_point"/>
    </spatial>
    <spatial name="cord_4" class="cord">
      <site site="cord_anchor_4"/>
      <site site="support_point"/>
    </spatial>
  </tendon>
  <equality>
    <connect name="leg_1_ball" class="loop_closure" site1="leg_1_tip" site2="table_joint_1"/>
    <connect name="leg_2_ball" class="loop_closure" site1="leg_2_tip" site2="table_joint_2"/>
    <connect name="leg_3_ball" class="loop_closure" site1="leg_3_tip" site2="table_joint_3"/>
    <connect name="leg_4_ball" class="loop_closure" site1="leg_4_tip" site2="table_joint_4"/>
    <connect name="leg_5_ball" class="loop_closure" site1="leg_5_tip" site2="table_joint_5"/>
    <connect name="leg_6_ball" class="loop_closure" site1="leg_6_tip" site2="table_joint_6"/>
  </equality>
  <actuator>
    <pid name="leg_1" class="leg_servo" joint="leg_1_stroke"/>
    <pid name="leg_2" class="leg_servo" joint="leg_2_stroke"/>
    <pid name="leg_3" class="leg_servo" joint="leg_3_stroke"/>
    <pid name="leg_4" class="leg_servo" joint="leg_4_stroke"/>
    <pid name="leg_5" class="leg_servo" joint="leg_5_stroke"/>
    <pid name="leg_6" class="leg_servo" joint="leg_6_stroke"/>
    <general name="cord_1" class="cord" tendon="cord_1"/>
    <general name="cord_2" class="cord" tendon="cord_2"/>
    <general name="cord_3" class="cord" tendon="cord_3"/>
    <general name="cord_4" class="cord" tendon="cord_4"/>
  </actuator>
  <sensor>
    <force name="load_cell_1" site="load_cell_1"/>
    <force name="load_cell_2" site="load_cell_2"/>
    <force name="load_cell_3" site="load_cell_3"/>
    <force name="load_cell_4" site="load_cell_4"/>
    <jointpos name="leg_1_stroke" joint="leg_1_stroke"/>
    <jointpos name="leg_2_stroke" joint="leg_2_stroke"/>
    <jointpos name="leg_3_stroke" joint="leg_3_stroke"/>
    <jointpos name="leg_4_stroke" joint="leg_4_stroke"/>
    <jointpos name="leg_5_stroke" joint="leg_5_stroke"/>
    <jointpos name="leg_6_stroke" joint="leg_6_stroke"/>
  </sensor>
  <keyframe>
    <!-- Neutral pose, legs at zero extension, cords at the pretension. -->
    <key name="home" ctrl="0 0 0 0 0 0 -1741.663489 -1741.663489 -1741.663489 -1741.663489"/>
  </keyframe>
</mujoco>
