#include "mbasic/common/data_dir.hpp"

#include <cstdlib>
#include <system_error>

namespace mbasic {

std::filesystem::path data_dir() {
  if (const char* v = std::getenv(kDataDirVariable); v && *v) return v;
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (ec) return "share/mbasic";  // no /proc: relative to the working directory
  return (exe.parent_path().parent_path() / "share" / "mbasic").lexically_normal();
}

std::string data_dir_hint() {
  return " (the data folder: " + data_dir().string() + "; --data-dir or " + kDataDirVariable + " choose another)";
}

}  // namespace mbasic
