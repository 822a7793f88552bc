#pragma once
// Test helpers for the distributed system: node processes started with posix_spawn (output to a
// log file), killed or stopped, and a unique DDS domain id per test on loopback.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace uniwm::test {

class NodeProcess {
 public:
  NodeProcess(const std::vector<std::string>& argv, const std::filesystem::path& log) : log_(log) {
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    if (posix_spawn(&pid_, args[0], &fa, nullptr, args.data(), environ) != 0) pid_ = -1;
    spawned_pid_ = pid_;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~NodeProcess() { stop(); }
  NodeProcess(const NodeProcess&) = delete;
  NodeProcess& operator=(const NodeProcess&) = delete;

  bool started() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }
  // "logger.log: pid 4242 (exited 137)", for failure messages that must say who was who.
  std::string describe() const {
    return log_.filename().string() + ": pid " + std::to_string(spawned_pid_) +
           (pid_ > 0 ? "" : " (exited " + std::to_string(exit_code_) + ")");
  }
  void kill_hard() { signal_and_reap(SIGKILL); }
  // SIGSTOP: a process that is alive but runs no thread (a hung or swapped-out node).
  void freeze() { if (pid_ > 0) ::kill(pid_, SIGSTOP); }
  // SIGTERM, then SIGKILL if it has not exited within 5 s.
  void stop() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGTERM);
    if (!wait_exit(std::chrono::seconds(5))) signal_and_reap(SIGKILL);
  }
  // Waits for the process to exit; returns false on timeout. exit_code() is then valid.
  bool wait_exit(std::chrono::milliseconds timeout) {
    if (pid_ <= 0) return true;
    const auto end = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      int status = 0;
      const pid_t r = ::waitpid(pid_, &status, WNOHANG);
      if (r == pid_) {
        exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        pid_ = -1;
        return true;
      }
      if (std::chrono::steady_clock::now() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  }
  int exit_code() const { return exit_code_; }
  std::string output() const {
    std::ifstream in(log_);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  // Waits until the log contains `text`.
  bool wait_for_output(const std::string& text, std::chrono::milliseconds timeout) const {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      if (output().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }

 private:
  void signal_and_reap(int sig) {
    if (pid_ <= 0) return;
    ::kill(pid_, sig);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    exit_code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    pid_ = -1;
  }

  pid_t pid_ = -1;
  pid_t spawned_pid_ = -1;
  int exit_code_ = -1;
  std::filesystem::path log_;
};

// A domain id of its own for each test in this process (ids up to 232 are valid).
inline int unique_domain(int test_index) { return 10 + static_cast<int>((::getpid() * 7 + test_index * 13) % 200); }

}  // namespace uniwm::test
