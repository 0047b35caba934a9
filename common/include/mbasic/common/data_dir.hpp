#pragma once
// Where the run-time data lives: the default head (its mesh and annotation) and the synthetic
// camera's scripts. The build tree and an installation have the same layout, share/mbasic
// beside the executables' bin folder (build/share/mbasic; /usr/share/mbasic for /usr/bin), so
// a build, a DESTDIR staging root and a package all find theirs without a compiled-in path.
// MBASIC_DATA_DIR overrides it (the daemons' --data-dir sets it).
#include <filesystem>
#include <string>

namespace mbasic {

inline constexpr const char* kDataDirVariable = "MBASIC_DATA_DIR";

// MBASIC_DATA_DIR if set and not empty, else <the executable's folder>/../share/mbasic.
std::filesystem::path data_dir();

// For an error about a file of the data folder: " (the data folder: DIR; --data-dir or
// MBASIC_DATA_DIR choose another)".
std::string data_dir_hint();

}  // namespace mbasic
