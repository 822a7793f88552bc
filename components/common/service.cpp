#include "components/common/service.h"

#include <chrono>
#include <functional>

namespace uniwm::components {

std::uint64_t make_client_tag(const std::string& name) {
  // Name, process and start time: distinct for a restarted client too.
  const auto now = static_cast<std::uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
  std::uint64_t h = std::hash<std::string>{}(name) ^ (static_cast<std::uint64_t>(::getpid()) * 0x9E3779B97F4A7C15ull) ^ (now * 0xC2B2AE3D27D4EB4Full);
  h ^= h >> 29;
  std::uint64_t tag = (h & 0xffffffff00000000ull);
  if (tag == 0) tag = 1ull << 32;
  return tag;
}

}  // namespace uniwm::components
