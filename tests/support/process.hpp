#pragma once
// Test support (and mbasic-loopback): run a binary of build/bin as a child process, its
// stdout and stderr kept.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace mbasic::testing {

struct ProcessOutcome {
  int exit_code = -1;
  std::string out, err;
};

// This test process's scratch directory (the daemons' output, key files), removed with what
// it holds when the process exits, so tests leave nothing behind in the temp directory.
inline const std::filesystem::path& scratch_dir() {
  struct Dir {
    std::filesystem::path path = std::filesystem::temp_directory_path() / ("mbasic-test-" + std::to_string(::getpid()));
    Dir() { std::filesystem::create_directories(path); }
    ~Dir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  };
  static const Dir dir;
  return dir.path;
}

class Process {
 public:
  // Starts program (a path, or a name looked up on PATH), with this process's environment
  // and `env` ("NAME=value", replacing a variable of that name). Its stderr goes to err_path
  // (a log the caller keeps), or beside its stdout in the scratch directory.
  Process(const std::string& program, const std::vector<std::string>& args, const std::vector<std::string>& env = {},
          const std::string& err_path = {}) {
    static int counter = 0;
    const auto& dir = scratch_dir();
    out_ = (dir / ("out" + std::to_string(counter))).string();
    err_ = err_path.empty() ? (dir / ("err" + std::to_string(counter))).string() : err_path;
    ++counter;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&fa, 2, err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    std::vector<std::string> all = {program};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    std::vector<std::string> vars = env;
    for (char** e = environ; *e; ++e) {
      const std::string v(*e);
      const std::string name = v.substr(0, v.find('=') + 1);
      if (std::none_of(env.begin(), env.end(), [&](const std::string& x) { return x.rfind(name, 0) == 0; }))
        vars.push_back(v);
    }
    std::vector<char*> envp;
    for (auto& v : vars) envp.push_back(v.data());
    envp.push_back(nullptr);
    if (posix_spawnp(&pid_, argv[0], &fa, nullptr, argv.data(), envp.data()) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;
  ~Process() {
    if (pid_ > 0 && !done_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  void signal(int sig) const {
    if (pid_ > 0) ::kill(pid_, sig);
  }
  bool started() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  // The exit code once the process has exited (128 + the signal if one ended it); nothing
  // while it runs. Does not block.
  std::optional<int> poll() {
    if (pid_ <= 0) return -1;
    if (!done_) {
      int st = 0;
      if (::waitpid(pid_, &st, WNOHANG) != pid_) return std::nullopt;
      done_ = true;
      code_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    }
    return code_;
  }
  std::string err_so_far() const { return slurp(err_); }
  std::string out_so_far() const { return slurp(out_); }
  // Waits until the process has written `needle` to stderr (true), or exited or run out of
  // time without it (false): a daemon says when it listens, which beats a fixed sleep.
  bool wait_for_err(const std::string& needle, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      if (slurp(err_).find(needle) != std::string::npos) return true;
      int st = 0;
      if (pid_ <= 0 || done_) return false;
      if (::waitpid(pid_, &st, WNOHANG) == pid_) {
        done_ = true;
        code_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
        return slurp(err_).find(needle) != std::string::npos;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }
  ProcessOutcome wait() {
    ProcessOutcome r;
    if (pid_ > 0 && !done_) {
      int st = 0;
      ::waitpid(pid_, &st, 0);
      done_ = true;
      code_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
    }
    r.exit_code = code_;
    r.out = slurp(out_);
    r.err = slurp(err_);
    return r;
  }

 private:
  static std::string slurp(const std::string& path) {
    std::ifstream in(path);
    return {std::istreambuf_iterator<char>(in), {}};
  }
  pid_t pid_ = -1;
  bool done_ = false;
  int code_ = -1;
  std::string out_, err_;
};

// Runs to the end.
inline ProcessOutcome run_process(const std::string& program, const std::vector<std::string>& args) {
  Process p(program, args);
  return p.wait();
}

}  // namespace mbasic::testing
