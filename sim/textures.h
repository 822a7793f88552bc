#pragma once
// Procedural textures of a world: one per wall material (style walls and landmarks), the
// floor, and the indoor ceiling. Generated once per world, deterministic for its seed.
#include <vector>

#include "sim/world.h"

namespace uniwm::sim {

struct Texture {
  int size = 0;
  std::vector<Rgb> texels;
  // u, v in [0, 1) (wrapped), nearest texel.
  const Rgb& at(float u, float v) const {
    int x = static_cast<int>(u * size), y = static_cast<int>(v * size);
    x = ((x % size) + size) % size;
    y = ((y % size) + size) % size;
    return texels[static_cast<std::size_t>(y) * size + x];
  }
};

struct Textures {
  std::vector<Texture> walls;  // index = material (0 unused)
  Texture floor;               // repeats every floor_period metres
  Texture ceiling;
  float floor_period = 2.0f;

  static Textures for_world(const World& world);
};

}  // namespace uniwm::sim
