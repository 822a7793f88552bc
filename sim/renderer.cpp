#include "sim/renderer.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "worldmodel/error.h"

namespace uniwm::sim {

Renderer::Renderer(const World& world, RenderConfig config)
    : world_(world), config_(config), textures_(Textures::for_world(world)) {
  if (config_.width < 2 || config_.height < 2) throw Error("renderer: image must be at least 2x2");
  if (!(config_.fov_deg > 1 && config_.fov_deg < 179)) throw Error("renderer: fov must be in (1, 179) degrees");
}

namespace {

inline float fog_factor(float d, float fog_distance) { return 1.0f - std::exp(-d / fog_distance); }

inline cv::Vec3b to_bgr(Rgb c) {
  auto q = [](float v) { return static_cast<uchar>(std::clamp(v, 0.0f, 1.0f) * 255.0f + 0.5f); };
  return {q(c.b), q(c.g), q(c.r)};
}

inline Rgb shade(const Rgb& c, float light, const Rgb& fog, float f) {
  return {(c.r * light) * (1 - f) + fog.r * f, (c.g * light) * (1 - f) + fog.g * f, (c.b * light) * (1 - f) + fog.b * f};
}

}  // namespace

void Renderer::render(const CameraPose& pose, cv::Mat& rgb, cv::Mat* depth) const {
  const int W = config_.width, H = config_.height;
  rgb.create(H, W, CV_8UC3);
  if (depth) depth->create(H, W, CV_32F);
  const Look& look = world_.look();
  const double cs = world_.cell_size();
  const double half = std::tan(config_.fov_deg * M_PI / 360.0);
  const double focal = (W / 2.0) / half;  // square pixels: the same focal length vertically
  const double horizon = H / 2.0;
  const double dir_x = std::cos(pose.yaw), dir_y = std::sin(pose.yaw);
  const double left_x = -dir_y, left_y = dir_x;  // +90 degrees: the image's left side
  const double px = pose.x / cs, py = pose.y / cs;  // in cells
  const float cam_h = static_cast<float>(look.camera_height), wall_h = static_cast<float>(look.wall_height);
  const float fog_d = static_cast<float>(look.fog_distance);
  const float max_range = static_cast<float>(config_.max_range);

  for (int c = 0; c < W; ++c) {
    const double offset = 1.0 - 2.0 * (c + 0.5) / W;  // +1 at the left edge
    const double rx = dir_x + left_x * offset * half, ry = dir_y + left_y * offset * half;
    // DDA through the grid (cells); t is the distance along the ray in units of its forward component.
    int mx = static_cast<int>(std::floor(px)), my = static_cast<int>(std::floor(py));
    const double ddx = rx == 0 ? 1e30 : std::fabs(1.0 / rx), ddy = ry == 0 ? 1e30 : std::fabs(1.0 / ry);
    const int sx = rx < 0 ? -1 : 1, sy = ry < 0 ? -1 : 1;
    double tx = rx < 0 ? (px - mx) * ddx : (mx + 1.0 - px) * ddx;
    double ty = ry < 0 ? (py - my) * ddy : (my + 1.0 - py) * ddy;
    int side = 0;
    std::uint8_t material = 0;
    double t = 0;
    const double max_t = max_range / cs;
    while (t < max_t) {
      if (tx < ty) {
        t = tx;
        tx += ddx;
        mx += sx;
        side = 0;
      } else {
        t = ty;
        ty += ddy;
        my += sy;
        side = 1;
      }
      material = world_.cell(mx, my);
      if (material) break;
    }
    const float dist = static_cast<float>(t * cs);  // perpendicular distance, metres
    const bool hit = material != 0 && t < max_t;
    // Texture coordinate along the wall.
    double hx = px + t * rx, hy = py + t * ry;
    float u = static_cast<float>(side == 0 ? hy - std::floor(hy) : hx - std::floor(hx));
    if ((side == 0 && rx > 0) || (side == 1 && ry < 0)) u = 1.0f - u;
    const float light = static_cast<float>(look.ambient + look.sun * (side == 0 ? 0.85 : 0.55));
    const float top = hit ? static_cast<float>(horizon - (wall_h - cam_h) * focal / dist) : static_cast<float>(horizon);
    const float bottom = hit ? static_cast<float>(horizon + cam_h * focal / dist) : static_cast<float>(horizon);
    const Texture* wall = hit ? &textures_.walls[material] : nullptr;
    const float wall_fog = hit ? fog_factor(dist, fog_d) : 1.0f;

    for (int r = 0; r < H; ++r) {
      const float y = r + 0.5f;
      Rgb color;
      float d = 0.0f;
      if (hit && y >= top && y < bottom) {
        const float v = (y - top) / (bottom - top);
        color = shade(wall->at(u, v), light, look.fog, wall_fog);
        d = dist;
      } else if (y >= horizon) {
        const float fd = static_cast<float>(cam_h * focal / (y - horizon));  // forward distance to the floor
        const float wx = static_cast<float>(pose.x + rx * fd), wy = static_cast<float>(pose.y + ry * fd);
        const Rgb& tex = textures_.floor.at(wx / textures_.floor_period, wy / textures_.floor_period);
        color = shade(tex, static_cast<float>(look.ambient + look.sun * 0.6), look.fog, fog_factor(fd, fog_d));
        d = fd < max_range ? fd : 0.0f;
      } else if (look.indoor) {
        const float fd = static_cast<float>((wall_h - cam_h) * focal / (horizon - y));
        const float wx = static_cast<float>(pose.x + rx * fd), wy = static_cast<float>(pose.y + ry * fd);
        const Rgb& tex = textures_.ceiling.at(wx / 4.0f, wy / 4.0f);
        color = shade(tex, static_cast<float>(look.ambient + look.sun * 0.4), look.fog, fog_factor(fd, fog_d));
        d = fd < max_range ? fd : 0.0f;
      } else {
        const float a = std::clamp(static_cast<float>((horizon - y) / horizon), 0.0f, 1.0f);
        const Rgb& top_c = look.ceiling_or_sky_top;
        const Rgb& hor = look.sky_horizon;
        color = {hor.r + (top_c.r - hor.r) * a, hor.g + (top_c.g - hor.g) * a, hor.b + (top_c.b - hor.b) * a};
        d = 0.0f;
      }
      rgb.at<cv::Vec3b>(r, c) = to_bgr(color);
      if (depth) depth->at<float>(r, c) = d;
    }
  }
  if (look.ego_hood) {
    // The ego vehicle's hood: a dark, slightly curved band at the bottom with a highlight.
    for (int r = 0; r < H; ++r) {
      for (int c = 0; c < W; ++c) {
        const double xn = (c + 0.5) / W - 0.5;
        const double edge = H * (0.84 + 0.35 * xn * xn);
        if (r + 0.5 >= edge) {
          const double shine = std::exp(-std::pow((r + 0.5 - edge) / (0.02 * H), 2.0));
          const uchar g = static_cast<uchar>(45 + 120 * shine);
          rgb.at<cv::Vec3b>(r, c) = {static_cast<uchar>(g * 0.9), static_cast<uchar>(g * 0.95), g};
          if (depth) depth->at<float>(r, c) = 0.0f;
        }
      }
    }
  }
}

}  // namespace uniwm::sim
