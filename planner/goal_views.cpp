#include "planner/goal_views.h"

#include <cmath>

#include "worldmodel/image_tokenizer.h"

namespace uniwm::planner {

GoalViews goal_views(SimViews& sim, const dataset::Episode& e) {
  const auto T = static_cast<std::size_t>(e.steps());
  GoalViews v{worldmodel::read_image(e.frames[T]), worldmodel::read_image(e.frames[T - 1]), worldmodel::read_image(e.frames[T / 2]), {}, {}, {}, {}};
  if (sim.covers(e)) {
    const auto& g = e.poses[T];
    const sim::CameraPose at{g.x * e.step_length, g.y * e.step_length, g.yaw};
    const sim::CameraPose off{at.x + 0.15 * std::cos(g.yaw + 1.0), at.y + 0.15 * std::sin(g.yaw + 1.0), g.yaw + 0.1};
    v.near = sim.render(e, at, off);
    if (v.near) {
      v.rendered_goal = sim.render(e, at, at);
      v.near_shifted = sim.render(e, at, {off.x, off.y, at.yaw});
      v.near_turned = sim.render(e, at, {at.x, at.y, off.yaw});
    }
  }
  return v;
}

}  // namespace uniwm::planner
