#include "components/common/shm_ports.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdio>
#include <string>

namespace uniwm::components {

namespace {

constexpr int kPortBase = 7400, kDomainGain = 250, kIdGain = 2, kMetaUnicast = 10, kUserUnicast = 11;

bool has_port_files(int port, const ShmPortRules& rules) {
  const std::string name = rules.prefix + "_port" + std::to_string(port);
  std::error_code ec;
  return std::filesystem::exists(rules.directory / name, ec) || std::filesystem::exists(rules.directory / (name + "_el"), ec);
}

// Ids whose user port stays a valid UDP/SHM port number in this domain.
int usable_ids(int domain, const ShmPortRules& rules) {
  const int room = (65535 - (kPortBase + kDomainGain * domain + kUserUnicast)) / kIdGain + 1;
  return std::max(0, std::min(rules.max_ids, room));
}

// The state file holds the last id handed out; flock serialises nodes starting together.
class LastIdFile {
 public:
  LastIdFile(int domain, const ShmPortRules& rules) {
    const auto path = rules.directory / ("uniwm_participant_ids_d" + std::to_string(domain));
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
    if (fd_ >= 0 && ::flock(fd_, LOCK_EX) != 0) {
      ::close(fd_);
      fd_ = -1;
    }
  }
  ~LastIdFile() {
    if (fd_ >= 0) ::close(fd_);  // releases the lock
  }
  bool usable() const { return fd_ >= 0; }
  int read() const {
    char buf[16] = {};
    const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
    return n > 0 ? std::atoi(buf) : -1;
  }
  void write(int id) const {
    const std::string s = std::to_string(id) + "\n";
    if (::ftruncate(fd_, 0) == 0) (void)!::pwrite(fd_, s.data(), s.size(), 0);
  }

 private:
  int fd_ = -1;
};

}  // namespace

std::pair<int, int> participant_ports(int domain, int id) {
  const int base = kPortBase + kDomainGain * domain + kIdGain * id;
  return {base + kMetaUnicast, base + kUserUnicast};
}

bool ports_in_use(int domain, int id, const ShmPortRules& rules) {
  const auto [meta, user] = participant_ports(domain, id);
  return has_port_files(meta, rules) || has_port_files(user, rules);
}

std::optional<int> fresh_participant_id(int domain, const ShmPortRules& rules) {
  const int ids = usable_ids(domain, rules);
  if (ids == 0) return std::nullopt;
  LastIdFile last(domain, rules);
  if (!last.usable()) return std::nullopt;
  const int after = last.read();
  for (int k = 1; k <= ids; ++k) {
    const int id = ((after < 0 ? -1 : after) + k) % ids;
    if (ports_in_use(domain, id, rules)) continue;
    last.write(id);
    return id;
  }
  return std::nullopt;
}

}  // namespace uniwm::components
