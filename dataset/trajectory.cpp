#include "dataset/trajectory.h"

#include <algorithm>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "dataset/pickle.h"
#include "dataset/pickle_writer.h"
#include "worldmodel/atomic_write.h"
#include "worldmodel/error.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::dataset {
namespace fs = std::filesystem;
using Kind = PyValue::Kind;

namespace {

// Numbers of an array (numeric, or object items that are scalars / 1-element arrays).
std::vector<double> numbers_of(const PyValue& v, const std::string& where, const std::string& key) {
  if (v.kind != Kind::Array) throw Error(where + ": key '" + key + "' is a " + kind_name(v.kind) + ", expected a numpy array");
  if (!v.array.is_object()) return v.array.values;
  std::vector<double> out;
  out.reserve(v.array.objects.size());
  for (std::size_t i = 0; i < v.array.objects.size(); ++i) {
    const PyValue& item = *v.array.objects[i];
    if (item.kind == Kind::Float) out.push_back(item.number);
    else if (item.kind == Kind::Int) out.push_back(static_cast<double>(item.integer));
    else if (item.kind == Kind::Array && !item.array.is_object() && item.array.values.size() == 1) out.push_back(item.array.values[0]);
    else throw Error(where + ": key '" + key + "' item " + std::to_string(i) + " is a " + kind_name(item.kind) + ", expected a number");
  }
  return out;
}

std::string shape_text(const std::vector<std::int64_t>& s) {
  std::string t = "(";
  for (std::size_t i = 0; i < s.size(); ++i) t += (i ? ", " : "") + std::to_string(s[i]);
  return t + (s.size() == 1 ? ",)" : ")");
}

}  // namespace

cv::Mat Trajectory::frame(int i) const {
  if (i < 0 || i >= static_cast<int>(frame_files.size()))
    throw Error("trajectory " + name + ": frame " + std::to_string(i) + " outside 0.." + std::to_string(frame_files.size() - 1));
  try {
    return worldmodel::read_image(frame_files[i]);
  } catch (const Error& e) {
    throw Error("trajectory " + name + ": " + e.what());
  }
}

std::vector<fs::path> list_trajectories(const fs::path& dataset_dir) {
  if (!fs::is_directory(dataset_dir)) throw Error(dataset_dir.string() + ": not a dataset folder");
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dataset_dir))
    if (e.is_directory() && fs::exists(e.path() / "traj_data.pkl")) out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

Trajectory load_trajectory(const fs::path& dir) {
  Trajectory t;
  t.dir = dir;
  t.name = dir.filename().string();
  const fs::path pkl = dir / "traj_data.pkl";
  const std::string where = pkl.string();
  std::ifstream in(pkl, std::ios::binary);
  if (!in) throw Error("trajectory " + t.name + ": cannot open " + where);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const Pickle pickle = load_pickle({reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()}, where);
  const PyValue* root = pickle.root;
  if (root->kind != Kind::Dict) throw Error(where + ": top-level object is a " + kind_name(root->kind) + ", expected a dict");
  const PyValue* pos = root->get("position");
  const PyValue* yaw = root->get("yaw");
  if (!pos) throw Error(where + ": key 'position' is missing");
  if (!yaw) throw Error(where + ": key 'yaw' is missing");
  const auto pv = numbers_of(*pos, where, "position");
  const auto& ps = pos->array.shape;
  if (ps.size() != 2 || ps[1] != 2) throw Error(where + ": key 'position' has shape " + shape_text(ps) + ", expected (T, 2)");
  const std::int64_t T = ps[0];
  const auto yv = numbers_of(*yaw, where, "yaw");
  const auto& ys = yaw->array.shape;
  if (!((ys.size() == 1 && ys[0] == T) || (ys.size() == 2 && ys[0] == T && ys[1] == 1)))
    throw Error(where + ": key 'yaw' has shape " + shape_text(ys) + ", expected (" + std::to_string(T) + ",) or (" +
                std::to_string(T) + ", 1)");
  if (T < 1) throw Error(where + ": trajectory has no poses");
  t.position.resize(T, 2);
  t.yaw.resize(T);
  for (std::int64_t i = 0; i < T; ++i) {
    t.position(i, 0) = pv[2 * i];
    t.position(i, 1) = pv[2 * i + 1];
    t.yaw[i] = yv[i];
  }
  if (!t.position.allFinite() || !t.yaw.allFinite()) throw Error(where + ": 'position' or 'yaw' holds NaN or Inf");
  if (const PyValue* delta = root->get("delta")) {
    const auto dv = numbers_of(*delta, where, "delta");
    const auto& ds = delta->array.shape;
    if (ds.size() != 2 || ds[1] != 3) throw Error(where + ": key 'delta' has shape " + shape_text(ds) + ", expected (T-1, 3)");
    Eigen::MatrixX3d d(ds[0], 3);
    for (std::int64_t i = 0; i < ds[0]; ++i)
      for (int k = 0; k < 3; ++k) d(i, k) = dv[3 * i + k];
    t.delta = d;
  }
  for (std::int64_t i = 0; i < T; ++i) {
    fs::path found;
    for (const char* ext : {".jpg", ".jpeg", ".png"}) {
      const fs::path p = dir / (std::to_string(i) + ext);
      if (fs::exists(p)) {
        found = p;
        break;
      }
    }
    if (found.empty())
      throw Error("trajectory " + t.name + ": frame " + std::to_string(i) + " of " + std::to_string(T) +
                  " is missing (" + (dir / (std::to_string(i) + ".jpg")).string() + ")");
    t.frame_files.push_back(found);
  }
  return t;
}

void write_trajectory(const fs::path& dir, const Eigen::MatrixX2d& position, const Eigen::VectorXd& yaw,
                      const std::vector<cv::Mat>& frames, ImageFormat format, int jpeg_quality, bool durable) {
  const auto T = position.rows();
  if (yaw.size() != T || static_cast<Eigen::Index>(frames.size()) != T)
    throw Error(dir.string() + ": " + std::to_string(T) + " positions, " + std::to_string(yaw.size()) + " yaws and " +
                std::to_string(frames.size()) + " frames do not match");
  fs::create_directories(dir);
  std::vector<double> p(2 * T), y(T), d(3 * std::max<Eigen::Index>(T - 1, 0));
  for (Eigen::Index i = 0; i < T; ++i) {
    p[2 * i] = position(i, 0);
    p[2 * i + 1] = position(i, 1);
    y[i] = yaw[i];
  }
  for (Eigen::Index i = 0; i + 1 < T; ++i) {
    d[3 * i] = position(i + 1, 0) - position(i, 0);
    d[3 * i + 1] = position(i + 1, 1) - position(i, 1);
    d[3 * i + 2] = yaw[i + 1] - yaw[i];
  }
  const std::string pkl = pickle_float64_dict({{"position", {T, 2}, p}, {"yaw", {T}, y}, {"delta", {T - 1, 3}, d}});
  const char* ext = format == ImageFormat::Jpeg ? ".jpg" : ".png";
  std::vector<int> params;
  if (format == ImageFormat::Jpeg) params = {cv::IMWRITE_JPEG_QUALITY, jpeg_quality};
  for (Eigen::Index i = 0; i < T; ++i) {
    std::vector<uchar> buf;
    worldmodel::check_bgr_image(frames[i], dir.string() + " frame " + std::to_string(i));
    if (!cv::imencode(ext, frames[i], buf, params)) throw Error(dir.string() + ": cannot encode frame " + std::to_string(i));
    worldmodel::write_file_atomically(dir / (std::to_string(i) + ext), [&](std::ostream& out) {
      out.write(reinterpret_cast<const char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
    }, durable);
  }
  worldmodel::write_file_atomically(dir / "traj_data.pkl", [&](std::ostream& out) { out << pkl; }, durable);
}

}  // namespace uniwm::dataset
