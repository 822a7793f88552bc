#pragma once
// What an outside client's navigation request must hold before any component is called: the
// gateway refuses a bad one at once, and the planner that runs it applies the same rule.
#include <cstdint>
#include <string>

namespace uniwm::gateway {

struct ImageShape {
  std::uint32_t width = 0, height = 0;
  std::string encoding;
  std::size_t bytes = 0;
  std::uint32_t step = 0;
};

// The request's fields, as numbers and names (the node copies them out of the DDS sample).
struct NavigationRequestFields {
  ImageShape start, goal;
  double x = 0, y = 0, yaw = 0;  // start pose, metres and radians
  double step_length = 0;        // metres per normalised action unit
  int max_steps = 0;
  std::string memory;            // none, intra, intra+cross; empty: intra+cross
};

inline constexpr int kMaxNavigationSteps = 1000;

// Throws uniwm::Error "navigation request: field 'NAME' ..." for the first field at fault.
void check_navigation_request(const NavigationRequestFields& request);

}  // namespace uniwm::gateway
