#include "gateway/navigation_request.h"

#include <cmath>

#include "worldmodel/error.h"

namespace uniwm::gateway {

namespace {

[[noreturn]] void bad(const std::string& field, const std::string& what) {
  throw Error("navigation request: field '" + field + "' " + what);
}

void check_image(const ImageShape& s, const std::string& field) {
  if (s.width == 0 || s.height == 0) bad(field, "is an empty image (" + std::to_string(s.width) + " x " + std::to_string(s.height) + ")");
  const int channels = s.encoding == "bgr8" || s.encoding == "rgb8" ? 3 : s.encoding == "mono8" ? 1 : 0;
  if (channels == 0) bad(field, "has encoding '" + s.encoding + "' (bgr8, rgb8 or mono8)");
  if (s.step < s.width * static_cast<std::uint32_t>(channels)) bad(field, "has a row step of " + std::to_string(s.step) + " bytes, too short");
  if (s.bytes != static_cast<std::size_t>(s.step) * s.height)
    bad(field, "holds " + std::to_string(s.bytes) + " bytes, step x height is " + std::to_string(static_cast<std::size_t>(s.step) * s.height));
}

}  // namespace

void check_navigation_request(const NavigationRequestFields& r) {
  if (!std::isfinite(r.step_length) || r.step_length <= 0)
    bad("step_length", "must be a positive number of metres (got " + std::to_string(r.step_length) + ")");
  if (r.max_steps < 1 || r.max_steps > kMaxNavigationSteps)
    bad("max_steps", "must be in [1, " + std::to_string(kMaxNavigationSteps) + "] (got " + std::to_string(r.max_steps) + ")");
  if (!r.memory.empty() && r.memory != "none" && r.memory != "intra" && r.memory != "intra+cross")
    bad("memory", "is '" + r.memory + "' (none, intra, intra+cross)");
  if (!std::isfinite(r.x) || !std::isfinite(r.y) || !std::isfinite(r.yaw)) bad("start_pose", "is not finite");
  check_image(r.start, "start");
  check_image(r.goal, "goal");
}

}  // namespace uniwm::gateway
