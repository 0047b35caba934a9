#include "mbasic/common/json_file.hpp"

#include <fstream>

namespace mbasic {

Result<nlohmann::json> read_json_file(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) return make_error(ErrorCode::io_error, what + " " + path + ": cannot be read");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    return make_error(ErrorCode::parse_error, what + " " + path + ": " + e.what());
  }
}

}  // namespace mbasic
