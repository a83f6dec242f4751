<?xml version="1.0"?>
<robot name="iiwa14">
  <!-- written by pfcgen (codegen/robots/iiwa14.py) from the modified DH table, the identified inertial and friction parameters and the LBR iiwa 14 R820 data sheet -->
  <link name="iiwa14_link_0" />
  <link name="iiwa14_link_1">
    <inertial>
      <origin xyz="-0.00351 0.0016 -0.03139" rpy="0.0 0.0 0.0" />
      <mass value="3.94781" />
      <inertia ixx="0.00455" ixy="0.0" ixz="0.0" iyy="0.00454" iyz="0.0" izz="0.00029" />
    </inertial>
  </link>
  <link name="iiwa14_link_2">
    <inertial>
      <origin xyz="-0.00767 0.16669 -0.00355" rpy="0.0 0.0 0.0" />
      <mass value="4.50275" />
      <inertia ixx="0.00032" ixy="0.0" ixz="0.0" iyy="0.0001" iyz="0.0" izz="0.00042" />
    </inertial>
  </link>
  <link name="iiwa14_link_3">
    <inertial>
      <origin xyz="-0.00225 -0.03492 -0.02652" rpy="0.0 0.0 0.0" />
      <mass value="2.4552" />
      <inertia ixx="0.00223" ixy="-5e-05" ixz="7e-05" iyy="0.00219" iyz="7e-05" izz="0.00073" />
    </inertial>
  </link>
  <link name="iiwa14_link_4">
    <inertial>
      <origin xyz="0.0002 -0.05268 0.03818" rpy="0.0 0.0 0.0" />
      <mass value="2.61155" />
      <inertia ixx="0.03851" ixy="0.00088" ixz="-0.00011" iyy="0.01151" iyz="-0.00112" izz="0.04995" />
    </inertial>
  </link>
  <link name="iiwa14_link_5">
    <inertial>
      <origin xyz="5e-05 -0.00237 -0.21134" rpy="0.0 0.0 0.0" />
      <mass value="3.41" />
      <inertia ixx="0.00277" ixy="-1e-05" ixz="1e-05" iyy="0.00284" iyz="1e-05" izz="0.00012" />
    </inertial>
  </link>
  <link name="iiwa14_link_6">
    <inertial>
      <origin xyz="0.00049 0.02019 -0.0275" rpy="0.0 0.0 0.0" />
      <mass value="3.38795" />
      <inertia ixx="0.0005" ixy="-5e-05" ixz="-4e-05" iyy="0.00281" iyz="-3e-05" izz="0.00232" />
    </inertial>
  </link>
  <link name="iiwa14_link_7">
    <inertial>
      <origin xyz="-0.03466 -0.02324 0.07138" rpy="0.0 0.0 0.0" />
      <mass value="0.35432" />
      <inertia ixx="0.00801" ixy="-0.00022" ixz="-0.00029" iyy="0.01095" iyz="-0.00029" izz="0.003" />
    </inertial>
  </link>
  <link name="iiwa14_flange" />
  <joint name="iiwa14_joint_1" type="revolute">
    <parent link="iiwa14_link_0" />
    <child link="iiwa14_link_1" />
    <origin xyz="0.0 0.0 0.36" rpy="0.0 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="320.0" velocity="1.4835298641951802" />
    <dynamics damping="0.2415" friction="0.31909" />
  </joint>
  <joint name="iiwa14_joint_2" type="revolute">
    <parent link="iiwa14_link_1" />
    <child link="iiwa14_link_2" />
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="320.0" velocity="1.4835298641951802" />
    <dynamics damping="0.37328" friction="0.1813" />
  </joint>
  <joint name="iiwa14_joint_3" type="revolute">
    <parent link="iiwa14_link_2" />
    <child link="iiwa14_link_3" />
    <origin xyz="0.0 0.42 0.0" rpy="-1.5707963267948966 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="176.0" velocity="1.7453292519943295" />
    <dynamics damping="0.11025" friction="0.07302" />
  </joint>
  <joint name="iiwa14_joint_4" type="revolute">
    <parent link="iiwa14_link_3" />
    <child link="iiwa14_link_4" />
    <origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="176.0" velocity="1.3089969389957472" />
    <dynamics damping="0.1" friction="0.17671" />
  </joint>
  <joint name="iiwa14_joint_5" type="revolute">
    <parent link="iiwa14_link_4" />
    <child link="iiwa14_link_5" />
    <origin xyz="0.0 -0.4 0.0" rpy="1.5707963267948966 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="110.0" velocity="2.2689280275926285" />
    <dynamics damping="0.1" friction="0.03463" />
  </joint>
  <joint name="iiwa14_joint_6" type="revolute">
    <parent link="iiwa14_link_5" />
    <child link="iiwa14_link_6" />
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="40.0" velocity="2.356194490192345" />
    <dynamics damping="0.12484" friction="0.13391" />
  </joint>
  <joint name="iiwa14_joint_7" type="revolute">
    <parent link="iiwa14_link_6" />
    <child link="iiwa14_link_7" />
    <origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0.0 0.0" />
    <axis xyz="0.0 0.0 1.0" />
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" effort="40.0" velocity="2.356194490192345" />
    <dynamics damping="0.1" friction="0.0871" />
  </joint>
  <joint name="iiwa14_flange_joint" type="fixed">
    <parent link="iiwa14_link_7" />
    <child link="iiwa14_flange" />
    <origin xyz="0.0 0.0 0.126" rpy="0.0 0.0 0.0" />
  </joint>
</robot>
