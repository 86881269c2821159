<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>grasp_ik_ros</name>
  <version>0.1.0</version>
  <description>
    Tree-based grasp inverse kinematics with redundancy resolution by imitation: a ROS-free
    solver core (robot model from URDF, partial IK, example database) and an rclpy node.
  </description>
  <maintainer email="maintainer@example.com">grasp_ik_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!--
    pip dependencies without a rosdep key, installed from PyPI (pins in requirements.txt):
      rosbags     reading and writing the rosbag2 example bags (MCAP and sqlite3)
      matplotlib  plots of `grasp-ik show`, `make demo` and `make bench`
      python-fcl  the collision check of URDF robots (signed distances)
      trimesh     reading their collision meshes (STL, OBJ; DAE with pycollada)
      pycollada   DAE meshes for trimesh
      tqdm        the progress bar of long `grasp-ik solve` batches
  -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
