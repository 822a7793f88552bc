#pragma once
// Procedural 2-D worlds on an occupancy grid: four in-domain styles (corridor, office, campus,
// park) and one held-out style (offroad: other palette and lighting, the ego vehicle's hood in
// view). Each blocked cell has a material; a few materials are distinctive landmarks.
#include <cstdint>
#include <string>
#include <vector>

namespace uniwm::sim {

enum class Style { Corridor, Office, Campus, Park, Offroad };

std::string style_name(Style style);
Style parse_style(const std::string& name);  // throws listing the known names
bool is_held_out(Style style);
std::vector<Style> in_domain_styles();

struct Rgb {
  float r = 0, g = 0, b = 0;  // 0..1
};

// How a style looks: wall height, indoor ceiling or sky, fog and light.
struct Look {
  bool indoor = true;
  double wall_height = 2.5;   // metres
  double camera_height = 0.5; // metres above the floor
  Rgb ceiling_or_sky_top, sky_horizon, fog;
  double fog_distance = 12.0;  // metres for 63 % fog
  double ambient = 0.55, sun = 0.45;
  bool ego_hood = false;
};

class World {
 public:
  static constexpr std::uint8_t kFree = 0;

  World(int width, int height, double cell_size, Style style);
  // A world of a style, deterministic for a seed.
  static World generate(Style style, std::uint64_t seed);

  int width() const { return width_; }
  int height() const { return height_; }
  double cell_size() const { return cell_size_; }  // metres per cell
  Style style() const { return style_; }
  const Look& look() const { return look_; }
  Look& look() { return look_; }
  std::uint64_t seed() const { return seed_; }

  // 0 = free, otherwise a material index (1-based) into materials().
  std::uint8_t cell(int x, int y) const {
    return (x < 0 || y < 0 || x >= width_ || y >= height_) ? 1 : cells_[static_cast<std::size_t>(y) * width_ + x];
  }
  void set(int x, int y, std::uint8_t material) {
    cells_[static_cast<std::size_t>(y) * width_ + x] = material;
    if (material > materials_) materials_ = material;
  }
  bool blocked(int x, int y) const { return cell(x, y) != kFree; }
  // True when a disc of `radius` metres at (x, y) metres touches no blocked cell.
  bool disc_free(double x, double y, double radius) const;
  // True when the disc can slide from a to b (sampled every radius / 2).
  bool segment_free(double ax, double ay, double bx, double by, double radius) const;
  int landmark_count() const { return landmarks_; }
  int material_count() const { return materials_; }

 private:
  friend struct WorldBuilder;
  int width_, height_;
  double cell_size_;
  Style style_;
  Look look_;
  std::uint64_t seed_ = 0;
  std::vector<std::uint8_t> cells_;
  int landmarks_ = 0;
  int materials_ = 0;
};

}  // namespace uniwm::sim
