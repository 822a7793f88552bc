#include "sim/world.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "worldmodel/error.h"

namespace uniwm::sim {

std::string style_name(Style s) {
  switch (s) {
    case Style::Corridor: return "corridor";
    case Style::Office: return "office";
    case Style::Campus: return "campus";
    case Style::Park: return "park";
    case Style::Offroad: return "offroad";
  }
  return "?";
}

Style parse_style(const std::string& name) {
  for (Style s : {Style::Corridor, Style::Office, Style::Campus, Style::Park, Style::Offroad})
    if (style_name(s) == name) return s;
  throw UsageError("unknown style '" + name + "' (known: corridor, office, campus, park, offroad)");
}

bool is_held_out(Style s) { return s == Style::Offroad; }
std::vector<Style> in_domain_styles() { return {Style::Corridor, Style::Office, Style::Campus, Style::Park}; }

World::World(int width, int height, double cell_size, Style style)
    : width_(width), height_(height), cell_size_(cell_size), style_(style),
      cells_(static_cast<std::size_t>(width) * height, kFree) {}

bool World::disc_free(double x, double y, double radius) const {
  const double cx = x / cell_size_, cy = y / cell_size_, r = radius / cell_size_;
  for (int j = static_cast<int>(std::floor(cy - r)); j <= static_cast<int>(std::floor(cy + r)); ++j)
    for (int i = static_cast<int>(std::floor(cx - r)); i <= static_cast<int>(std::floor(cx + r)); ++i) {
      if (!blocked(i, j)) continue;
      const double nx = std::clamp(cx, double(i), double(i + 1)), ny = std::clamp(cy, double(j), double(j + 1));
      if ((nx - cx) * (nx - cx) + (ny - cy) * (ny - cy) < r * r) return false;
    }
  return true;
}

bool World::segment_free(double ax, double ay, double bx, double by, double radius) const {
  const double len = std::hypot(bx - ax, by - ay);
  const int n = std::max(1, static_cast<int>(std::ceil(len / (0.5 * radius))));
  for (int k = 0; k <= n; ++k) {
    const double t = static_cast<double>(k) / n;
    if (!disc_free(ax + t * (bx - ax), ay + t * (by - ay), radius)) return false;
  }
  return true;
}

// Builds the occupancy and materials of each style. Materials: 1..base are the style's walls,
// then `landmarks` distinctive ones.
struct WorldBuilder {
  World& w;
  std::mt19937_64 rng;
  int base_materials;

  int uniform(int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); }
  double real(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }
  std::uint8_t wall() { return static_cast<std::uint8_t>(uniform(1, base_materials)); }

  void border() {
    for (int x = 0; x < w.width_; ++x) w.set(x, 0, 1), w.set(x, w.height_ - 1, 1);
    for (int y = 0; y < w.height_; ++y) w.set(0, y, 1), w.set(w.width_ - 1, y, 1);
  }
  void rect(int x0, int y0, int x1, int y1, std::uint8_t m) {
    for (int y = std::max(y0, 0); y <= std::min(y1, w.height_ - 1); ++y)
      for (int x = std::max(x0, 0); x <= std::min(x1, w.width_ - 1); ++x) w.set(x, y, m);
  }

  void corridor() {
    // A maze of 2-cell corridors (recursive backtracker on a coarse grid) with a few loops.
    const int cw = (w.width_ - 1) / 3, ch = (w.height_ - 1) / 3;
    rect(0, 0, w.width_ - 1, w.height_ - 1, 1);
    std::vector<char> seen(static_cast<std::size_t>(cw) * ch, 0);
    auto open = [&](int cx, int cy) { rect(3 * cx + 1, 3 * cy + 1, 3 * cx + 2, 3 * cy + 2, World::kFree); };
    std::vector<std::pair<int, int>> stack{{0, 0}};
    seen[0] = 1;
    open(0, 0);
    const int dx[4] = {1, -1, 0, 0}, dy[4] = {0, 0, 1, -1};
    while (!stack.empty()) {
      auto [cx, cy] = stack.back();
      int order[4] = {0, 1, 2, 3};
      std::shuffle(order, order + 4, rng);
      bool moved = false;
      for (int k : order) {
        const int nx = cx + dx[k], ny = cy + dy[k];
        if (nx < 0 || ny < 0 || nx >= cw || ny >= ch || seen[ny * cw + nx]) continue;
        seen[ny * cw + nx] = 1;
        open(nx, ny);
        rect(std::min(3 * cx, 3 * nx) + 1 + (dx[k] != 0 ? 2 : 0) * 0, std::min(3 * cy, 3 * ny) + 1,
             std::max(3 * cx, 3 * nx) + 2, std::max(3 * cy, 3 * ny) + 2, World::kFree);
        stack.push_back({nx, ny});
        moved = true;
        break;
      }
      if (!moved) stack.pop_back();
    }
    // Knock through some walls between neighbouring corridors to make loops.
    for (int k = 0; k < cw * ch / 6; ++k) {
      const int cx = uniform(0, cw - 2), cy = uniform(0, ch - 1);
      rect(3 * cx + 3, 3 * cy + 1, 3 * cx + 3, 3 * cy + 2, World::kFree);
    }
    // Paint wall materials in stretches.
    for (int y = 0; y < w.height_; ++y)
      for (int x = 0; x < w.width_; ++x)
        if (w.blocked(x, y)) w.set(x, y, static_cast<std::uint8_t>(1 + ((x / 4 + y / 4 + static_cast<int>(w.seed_ % 3)) % base_materials)));
  }

  void office() {
    border();
    // Split into rooms (BSP), walls with 2-cell doors, then scatter furniture.
    struct Box { int x0, y0, x1, y1; };
    std::vector<Box> todo{{1, 1, w.width_ - 2, w.height_ - 2}};
    while (!todo.empty()) {
      Box b = todo.back();
      todo.pop_back();
      const int bw = b.x1 - b.x0 + 1, bh = b.y1 - b.y0 + 1;
      if (bw < 12 && bh < 12) continue;
      const std::uint8_t m = wall();
      if (bw >= bh) {
        const int x = uniform(b.x0 + 5, b.x1 - 5);
        rect(x, b.y0, x, b.y1, m);
        const int door = uniform(b.y0, b.y1 - 2);
        rect(x, door, x, door + 2, World::kFree);
        todo.push_back({b.x0, b.y0, x - 1, b.y1});
        todo.push_back({x + 1, b.y0, b.x1, b.y1});
      } else {
        const int y = uniform(b.y0 + 5, b.y1 - 5);
        rect(b.x0, y, b.x1, y, m);
        const int door = uniform(b.x0, b.x1 - 2);
        rect(door, y, door + 2, y, World::kFree);
        todo.push_back({b.x0, b.y0, b.x1, y - 1});
        todo.push_back({b.x0, y + 1, b.x1, b.y1});
      }
    }
    for (int k = 0; k < w.width_ * w.height_ / 90; ++k) {
      const int x = uniform(2, w.width_ - 3), y = uniform(2, w.height_ - 3);
      bool clear = true;  // keep doors and corridors passable: only isolated furniture
      for (int j = -1; j <= 1; ++j)
        for (int i = -1; i <= 1; ++i) clear &= !w.blocked(x + i, y + j);
      if (clear) w.set(x, y, wall());
    }
  }

  void campus() {
    border();
    for (int k = 0; k < 9; ++k) {
      const int bw = uniform(3, 7), bh = uniform(3, 7);
      const int x = uniform(2, w.width_ - bw - 3), y = uniform(2, w.height_ - bh - 3);
      rect(x, y, x + bw - 1, y + bh - 1, wall());
    }
    for (int k = 0; k < 14; ++k) w.set(uniform(2, w.width_ - 3), uniform(2, w.height_ - 3), wall());  // posts, bins
  }

  void park() {
    border();
    for (int y = 2; y < w.height_ - 2; ++y)
      for (int x = 2; x < w.width_ - 2; ++x)
        if (real(0, 1) < 0.07) w.set(x, y, wall());  // trees
    for (int k = 0; k < 5; ++k) {                      // hedges
      const int x = uniform(3, w.width_ - 10), y = uniform(3, w.height_ - 4);
      if (uniform(0, 1)) rect(x, y, x + uniform(3, 6), y, wall());
      else rect(x, y, x, y + uniform(3, 6), wall());
    }
  }

  void offroad() {
    border();
    for (int k = 0; k < 40; ++k) {  // rocks and bushes: blobs of 1-4 cells
      int x = uniform(2, w.width_ - 3), y = uniform(2, w.height_ - 3);
      const std::uint8_t m = wall();
      for (int s = uniform(1, 4); s > 0; --s) {
        w.set(std::clamp(x, 1, w.width_ - 2), std::clamp(y, 1, w.height_ - 2), m);
        x += uniform(-1, 1);
        y += uniform(-1, 1);
      }
    }
  }

  // Turns a few wall cells that face free space into landmarks (materials after the base ones).
  void landmarks(int count) {
    std::vector<std::pair<int, int>> faces;
    for (int y = 1; y < w.height_ - 1; ++y)
      for (int x = 1; x < w.width_ - 1; ++x)
        if (w.blocked(x, y) && (!w.blocked(x + 1, y) || !w.blocked(x - 1, y) || !w.blocked(x, y + 1) || !w.blocked(x, y - 1)))
          faces.push_back({x, y});
    std::shuffle(faces.begin(), faces.end(), rng);
    int placed = 0;
    for (auto [x, y] : faces) {
      if (placed == count) break;
      w.set(x, y, static_cast<std::uint8_t>(base_materials + 1 + placed));
      ++placed;
    }
    w.landmarks_ = placed;
    w.materials_ = base_materials + placed;  // every style material exists, used or not
  }
};

World World::generate(Style style, std::uint64_t seed) {
  int size = 32;
  double cell = 1.0;
  switch (style) {
    case Style::Corridor: size = 31; cell = 1.0; break;
    case Style::Office: size = 32; cell = 1.0; break;
    case Style::Campus: size = 40; cell = 1.0; break;
    case Style::Park: size = 40; cell = 1.0; break;
    case Style::Offroad: size = 44; cell = 1.0; break;
  }
  World w(size, size, cell, style);
  w.seed_ = seed;
  Look& L = w.look_;
  switch (style) {
    case Style::Corridor:
      L = {true, 2.5, 0.5, {0.85f, 0.85f, 0.8f}, {}, {0.55f, 0.55f, 0.5f}, 14.0, 0.6, 0.4, false};
      break;
    case Style::Office:
      L = {true, 2.6, 0.5, {0.92f, 0.92f, 0.95f}, {}, {0.7f, 0.72f, 0.75f}, 16.0, 0.65, 0.35, false};
      break;
    case Style::Campus:
      L = {false, 4.0, 0.5, {0.35f, 0.55f, 0.9f}, {0.75f, 0.82f, 0.92f}, {0.78f, 0.84f, 0.92f}, 30.0, 0.5, 0.5, false};
      break;
    case Style::Park:
      L = {false, 3.0, 0.5, {0.4f, 0.6f, 0.95f}, {0.8f, 0.88f, 0.95f}, {0.75f, 0.85f, 0.9f}, 25.0, 0.5, 0.5, false};
      break;
    case Style::Offroad:  // harsh, warm light and dust: a real distribution shift
      L = {false, 1.8, 0.9, {0.75f, 0.6f, 0.45f}, {0.95f, 0.8f, 0.6f}, {0.85f, 0.7f, 0.5f}, 18.0, 0.35, 0.8, true};
      break;
  }
  WorldBuilder b{w, std::mt19937_64(seed * 0x9E3779B97F4A7C15ull + static_cast<int>(style)), 3};
  switch (style) {
    case Style::Corridor: b.corridor(); break;
    case Style::Office: b.office(); break;
    case Style::Campus: b.campus(); break;
    case Style::Park: b.park(); break;
    case Style::Offroad: b.offroad(); break;
  }
  b.landmarks(6);
  return w;
}

}  // namespace uniwm::sim
