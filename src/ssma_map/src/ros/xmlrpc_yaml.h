// Converts a parameter tree from the ROS parameter server into YAML, so that the core's
// one configuration reader serves both the node and the tests (copied from ssma_sim).
#pragma once

#include <xmlrpcpp/XmlRpcValue.h>
#include <yaml-cpp/yaml.h>

namespace ssma_map {

YAML::Node xmlRpcToYaml(XmlRpc::XmlRpcValue& value);

}  // namespace ssma_map
