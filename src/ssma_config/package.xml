<?xml version="1.0"?>
<package format="2">
  <name>ssma_config</name>
  <version>0.1.0</version>
  <description>SSMA's one YAML configuration reader: every C++ package reads its config/*.yaml (or its node's parameters, converted) through it, key by key with ranges, naming the key of any error, rejecting unknown keys, and listing the keys that override a default.</description>
  <maintainer email="dev@ssma.invalid">SSMA developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <depend>xmlrpcpp</depend>
  <build_depend>yaml-cpp</build_depend>
  <build_export_depend>yaml-cpp</build_export_depend>
  <test_depend>gtest</test_depend>
</package>
