// A node's parameters (XmlRpc, from rosparam) as YAML, for ssma_config::YamlReader.
#pragma once

#include <xmlrpcpp/XmlRpcValue.h>
#include <yaml-cpp/yaml.h>

namespace ssma_config {

/// The same tree in YAML; doubles keep full precision (a seed written as a double
/// round-trips).
YAML::Node xmlRpcToYaml(XmlRpc::XmlRpcValue& value);

}  // namespace ssma_config
