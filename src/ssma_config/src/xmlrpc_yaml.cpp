#include "ssma_config/xmlrpc_yaml.h"

#include <sstream>

namespace ssma_config {

YAML::Node xmlRpcToYaml(XmlRpc::XmlRpcValue& v) {
  YAML::Node out;
  switch (v.getType()) {
    case XmlRpc::XmlRpcValue::TypeBoolean:
      out = static_cast<bool>(v);
      break;
    case XmlRpc::XmlRpcValue::TypeInt:
      out = static_cast<int>(v);
      break;
    case XmlRpc::XmlRpcValue::TypeDouble: {
      // Full precision, so that e.g. a seed written as a double round-trips.
      std::ostringstream s;
      s.precision(17);
      s << static_cast<double>(v);
      out = s.str();
      break;
    }
    case XmlRpc::XmlRpcValue::TypeString:
      out = static_cast<std::string>(v);
      break;
    case XmlRpc::XmlRpcValue::TypeArray:
      out = YAML::Node(YAML::NodeType::Sequence);
      for (int i = 0; i < v.size(); ++i) out.push_back(xmlRpcToYaml(v[i]));
      break;
    case XmlRpc::XmlRpcValue::TypeStruct:
      out = YAML::Node(YAML::NodeType::Map);
      for (auto& kv : v) out[kv.first] = xmlRpcToYaml(kv.second);
      break;
    default:
      out = std::string("<unsupported parameter type>");
      break;
  }
  return out;
}

}  // namespace ssma_config
