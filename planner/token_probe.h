#pragma once
// Can the image tokens tell "near the goal" from "one step away" at all? For each recorded task,
// the goal view is compared with the views of planner/goal_views.h twice: by how many of its image
// codes differ (what the planner reads) and by the pixel RMSE of the images the tokenizer
// quantises (what the camera gave). A Stop decision needs the view inside the success radius to
// be closer to the goal than the view one step before; `*_ordered` is the share of tasks where it
// is. Model-free: any tokenizer file can be compared on the same views.
#include <nlohmann/json.hpp>

#include "planner/probe_tasks.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::planner {

// Distance of one kind of view from the goal view, averaged over the tasks that have it.
struct ViewDistance {
  int views = 0;
  double codes = 0;   // image codes that differ from the goal view's
  double pixels = 0;  // pixel RMSE (0..255) at the tokenizer's input size
  // Share of tasks where this view is strictly closer to the goal than the view one step
  // before (ties count half): above 0.5 means a distance rule could stop here and not there.
  double codes_closer = 0, pixels_closer = 0;
  nlohmann::json to_json() const;
};

struct TokenProbe {
  int tasks = 0, codes_per_view = 0;
  ViewDistance before, mid, near, shifted, turned, rendered_goal;
  nlohmann::json to_json() const;
};

TokenProbe probe_tokens(const worldmodel::ImageTokenizer& tokenizer, const ProbeConfig& config);

// Image codes that differ between two views of the same tokenizer; throws when the lengths differ.
int codes_changed(std::span<const int> a, std::span<const int> b);

}  // namespace uniwm::planner
