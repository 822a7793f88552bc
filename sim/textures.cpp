#include "sim/textures.h"

#include <cmath>
#include <cstdint>
#include <random>

namespace uniwm::sim {
namespace {

constexpr int kSize = 32;

float hash01(int x, int y, std::uint64_t seed) {
  std::uint64_t h = seed ^ (static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) * 0x9E3779B97F4A7C15ull) ^
                    (static_cast<std::uint64_t>(static_cast<std::uint32_t>(y)) * 0xC2B2AE3D27D4EB4Full);
  h = (h ^ (h >> 31)) * 0xBF58476D1CE4E5B9ull;
  h ^= h >> 29;
  return static_cast<float>(h >> 40) / static_cast<float>(1 << 24);
}

// Smooth value noise in [0, 1] at a scale of `cell` texels.
float noise(float x, float y, float cell, std::uint64_t seed) {
  const float fx = x / cell, fy = y / cell;
  const int ix = static_cast<int>(std::floor(fx)), iy = static_cast<int>(std::floor(fy));
  const float tx = fx - ix, ty = fy - iy;
  const float sx = tx * tx * (3 - 2 * tx), sy = ty * ty * (3 - 2 * ty);
  const float a = hash01(ix, iy, seed), b = hash01(ix + 1, iy, seed), c = hash01(ix, iy + 1, seed), d = hash01(ix + 1, iy + 1, seed);
  return (a * (1 - sx) + b * sx) * (1 - sy) + (c * (1 - sx) + d * sx) * sy;
}

Rgb mix(Rgb a, Rgb b, float t) { return {a.r + (b.r - a.r) * t, a.g + (b.g - a.g) * t, a.b + (b.b - a.b) * t}; }
Rgb scale(Rgb a, float s) { return {a.r * s, a.g * s, a.b * s}; }

Rgb hsv(float h, float s, float v) {
  h = std::fmod(h, 1.0f) * 6.0f;
  const int i = static_cast<int>(h);
  const float f = h - i, p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (i % 6) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

template <typename F>
Texture make(int size, F f) {
  Texture t;
  t.size = size;
  t.texels.resize(static_cast<std::size_t>(size) * size);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) t.texels[static_cast<std::size_t>(y) * size + x] = f(x, y);
  return t;
}

Texture style_wall(Style style, int k, std::uint64_t seed) {
  const std::uint64_t s = seed * 131 + k;
  switch (style) {
    case Style::Corridor: {  // painted plaster, a rail and a dark baseboard
      const Rgb base[3] = {{0.80f, 0.76f, 0.66f}, {0.62f, 0.72f, 0.78f}, {0.78f, 0.68f, 0.70f}};
      return make(kSize, [&](int x, int y) {
        Rgb c = scale(base[k % 3], 0.9f + 0.12f * noise(x, y, 4, s));
        if (y >= 28) c = {0.25f, 0.22f, 0.2f};
        if (y == 14 || y == 15) c = scale(c, 0.7f);
        return c;
      });
    }
    case Style::Office: {  // panels with seams
      const Rgb base[3] = {{0.85f, 0.86f, 0.88f}, {0.55f, 0.62f, 0.72f}, {0.72f, 0.78f, 0.70f}};
      return make(kSize, [&](int x, int y) {
        Rgb c = scale(base[k % 3], 0.92f + 0.08f * noise(x, y, 8, s));
        if (x % 16 == 0 || y == 31) c = scale(c, 0.6f);
        return c;
      });
    }
    case Style::Campus: {  // bricks and windows
      const Rgb base[3] = {{0.62f, 0.30f, 0.22f}, {0.55f, 0.52f, 0.48f}, {0.72f, 0.62f, 0.45f}};
      return make(kSize, [&](int x, int y) {
        const int row = y / 4, off = (row % 2) * 4;
        Rgb c = scale(base[k % 3], 0.8f + 0.3f * hash01((x + off) / 8, row, s));
        if (y % 4 == 0 || (x + off) % 8 == 0) c = {0.75f, 0.73f, 0.7f};
        if (x % 16 >= 4 && x % 16 < 12 && y % 16 >= 3 && y % 16 < 11) c = {0.18f, 0.25f, 0.35f};
        return c;
      });
    }
    case Style::Park: {  // foliage, hedges, bark
      const Rgb base[3] = {{0.18f, 0.45f, 0.16f}, {0.12f, 0.35f, 0.12f}, {0.30f, 0.50f, 0.20f}};
      return make(kSize, [&](int x, int y) {
        Rgb c = scale(base[k % 3], 0.6f + 0.7f * noise(x, y, 3, s));
        if (k == 0 && y > 22 && x > 12 && x < 20) c = {0.35f, 0.24f, 0.14f};  // trunk
        return c;
      });
    }
    case Style::Offroad: {  // rock and dry bush
      const Rgb base[3] = {{0.50f, 0.42f, 0.34f}, {0.42f, 0.40f, 0.36f}, {0.45f, 0.40f, 0.22f}};
      return make(kSize, [&](int x, int y) {
        Rgb c = scale(base[k % 3], 0.6f + 0.6f * noise(x, y, 5, s) * noise(x + 7, y + 3, 2, s + 1));
        return c;
      });
    }
  }
  return {};
}

// Landmarks: saturated, high-contrast, each with its own hue and pattern.
Texture landmark(int index, std::uint64_t seed) {
  const float hue = std::fmod(0.137f * index + 0.61803f * static_cast<float>(seed % 1000) / 1000.0f, 1.0f);
  const Rgb a = hsv(hue, 0.9f, 0.95f), b = index % 2 ? Rgb{0.05f, 0.05f, 0.05f} : Rgb{0.97f, 0.97f, 0.97f};
  return make(kSize, [&](int x, int y) {
    bool on = false;
    switch (index % 6) {
      case 0: on = (x / 4) % 2 == 0; break;                                 // vertical stripes
      case 1: on = ((x / 8) + (y / 8)) % 2 == 0; break;                     // checker
      case 2: on = (x - 16) * (x - 16) + (y - 16) * (y - 16) < 100; break;  // disc
      case 3: on = std::abs(x - 16) < 3 || std::abs(y - 16) < 3; break;     // cross
      case 4: on = ((x + y) / 5) % 2 == 0; break;                           // diagonal
      case 5: on = (x % 8 - 4) * (x % 8 - 4) + (y % 8 - 4) * (y % 8 - 4) < 6; break;  // dots
    }
    return on ? a : b;
  });
}

}  // namespace

Textures Textures::for_world(const World& w) {
  Textures t;
  const std::uint64_t seed = w.seed();
  const int base = w.material_count() - w.landmark_count();
  t.walls.resize(w.material_count() + 1);
  for (int m = 1; m <= base; ++m) t.walls[m] = style_wall(w.style(), m - 1, seed);
  for (int k = 0; k < w.landmark_count(); ++k) t.walls[base + 1 + k] = landmark(k, seed);
  const int fs = 64;
  switch (w.style()) {
    case Style::Corridor:
      t.floor = make(fs, [&](int x, int y) {
        Rgb c = scale({0.62f, 0.58f, 0.52f}, 0.9f + 0.15f * noise(x, y, 6, seed));
        if (x % 16 == 0 || y % 16 == 0) c = {0.35f, 0.33f, 0.3f};
        return c;
      });
      break;
    case Style::Office:
      t.floor = make(fs, [&](int x, int y) { return scale({0.30f, 0.34f, 0.45f}, 0.75f + 0.4f * hash01(x, y, seed)); });
      break;
    case Style::Campus:
      t.floor = make(fs, [&](int x, int y) {
        Rgb c = scale({0.55f, 0.55f, 0.55f}, 0.85f + 0.2f * noise(x, y, 8, seed));
        if (x % 32 == 0 || y % 32 == 0) c = {0.3f, 0.3f, 0.3f};
        return c;
      });
      break;
    case Style::Park:
      t.floor = make(fs, [&](int x, int y) { return scale({0.25f, 0.55f, 0.18f}, 0.6f + 0.6f * noise(x, y, 3, seed)); });
      break;
    case Style::Offroad:
      t.floor = make(fs, [&](int x, int y) {
        Rgb c = scale({0.72f, 0.55f, 0.36f}, 0.7f + 0.45f * noise(x, y, 5, seed) * noise(x, y, 17, seed + 3));
        if ((y % 32 > 12 && y % 32 < 16)) c = scale(c, 0.8f);  // tyre tracks
        return c;
      });
      break;
  }
  t.ceiling = make(fs, [&](int x, int y) {
    Rgb c = w.look().ceiling_or_sky_top;
    if (x % 32 > 10 && x % 32 < 22 && y % 32 > 10 && y % 32 < 22) c = mix(c, {1, 1, 1}, 0.7f);  // light panels
    return c;
  });
  return t;
}

}  // namespace uniwm::sim
