#pragma once
// A network of hosts for the tests (tests/net/hosts.sh): network namespaces on one bridge, a
// host's commands run inside its namespace, and faults applied to one host's link.
#include <unistd.h>

#include <string>
#include <vector>

#include "../test_util.h"

namespace uniwm::test {

class Network {
 public:
  inline static const std::string kScript = std::string(UNIWM_SOURCE_DIR) + "/tests/net/hosts.sh";

  // Why this machine cannot build one (not root, no iproute2 or nftables), or "" if it can.
  static std::string unavailable() {
    if (::geteuid() != 0) return "needs root for network namespaces";
    for (const char* tool : {"/usr/sbin/ip", "/usr/sbin/nft", "/usr/sbin/tc"})
      if (::access(tool, X_OK) != 0) return std::string("needs ") + tool + " (deploy/setup.sh installs iproute2 and nftables)";
    const std::string probe = "uwprobe" + std::to_string(::getpid());
    const auto r = run_command("/usr/sbin/ip netns add " + probe + " 2>&1 && /usr/sbin/ip netns del " + probe + " 2>&1");
    if (r.exit_code != 0) return "cannot create a network namespace here: " + r.out;
    return "";
  }

  Network(const std::string& tag, int hosts) : tag_(tag) {
    const auto r = run_command(kScript + " up " + tag_ + " " + std::to_string(hosts) + " 2>&1");
    up_ = r.exit_code == 0;
    error_ = r.out;
  }
  ~Network() { run_command(kScript + " down " + tag_ + " 2>&1"); }
  Network(const Network&) = delete;
  Network& operator=(const Network&) = delete;

  bool up() const { return up_; }
  const std::string& error() const { return error_; }
  static std::string address(int host) { return "10.77.0." + std::to_string(host); }
  std::string ns(int host) const { return tag_ + "-h" + std::to_string(host); }
  // argv run on `host`.
  std::vector<std::string> on(int host, std::vector<std::string> argv) const {
    argv.insert(argv.begin(), {"/usr/sbin/ip", "netns", "exec", ns(host)});
    return argv;
  }
  // A shell command line run on `host`.
  std::string shell_on(int host, const std::string& command) const { return "/usr/sbin/ip netns exec " + ns(host) + " " + command; }

  bool fault(const std::string& what, int host, const std::string& arg = "") const {
    return run_command(kScript + " " + what + " " + tag_ + " " + std::to_string(host) + (arg.empty() ? "" : " " + arg) + " 2>&1").exit_code == 0;
  }
  bool loss(int host, int percent) const { return fault("loss", host, std::to_string(percent)); }
  bool rate(int host, const std::string& r) const { return fault("rate", host, r); }
  bool link(int host, bool up) const { return fault("link", host, up ? "up" : "down"); }
  bool clear(int host) const { return fault("clear", host); }
  // Bytes host `host` received and sent on its link.
  std::pair<long long, long long> bytes(int host) const {
    const auto r = run_command(kScript + " stats " + tag_ + " " + std::to_string(host));
    long long rx = -1, tx = -1;
    std::sscanf(r.out.c_str(), "%lld %lld", &rx, &tx);
    return {rx, tx};
  }

 private:
  std::string tag_;
  bool up_ = false;
  std::string error_;
};

}  // namespace uniwm::test
