#pragma once
// Reading one JSON document from a file, with the errors every loader reports the same way.

#include <string>

#include <nlohmann/json.hpp>

#include "mbasic/common/result.hpp"

namespace mbasic {

// io_error when the file cannot be read, parse_error with the parser's reason otherwise; the
// message starts with `what` and the path.
Result<nlohmann::json> read_json_file(const std::string& path, const std::string& what);

}  // namespace mbasic
