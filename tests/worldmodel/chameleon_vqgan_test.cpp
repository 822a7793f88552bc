// The Chameleon VQGAN and the Hugging Face image processor against an independent PyTorch +
// Pillow reference (tests/worldmodel/vqgan_reference.py), on real frames of gnm-samples.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "tests/test_util.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/checkpoint.h"
#include "worldmodel/conv2d.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/official_prompt.h"
#include "worldmodel/pillow_resample.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {
namespace {

namespace fs = std::filesystem;

std::string reference() {
  return std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/vqgan_reference.py ";
}

// One frame from each real dataset (sizes 160x120 up to 1280x720 among them).
std::vector<fs::path> real_frames() {
  std::vector<fs::path> out;
  const fs::path root = UNIWM_SAMPLES_DIR;
  if (root.empty() || !fs::exists(root)) return out;
  for (const char* dataset : {"go_stanford", "recon", "sacson", "scand", "tartan_drive"}) {
    std::vector<fs::path> trajs;
    for (const auto& e : fs::directory_iterator(root / dataset))
      if (e.is_directory()) trajs.push_back(e.path());
    std::sort(trajs.begin(), trajs.end());
    out.push_back(trajs.front() / "3.jpg");
  }
  return out;
}

// The frame as PNG, so both sides start from the same decoded pixels.
fs::path as_png(const fs::path& jpg, const test::TempDir& dir, const std::string& name) {
  const fs::path png = dir / (name + ".png");
  cv::imwrite(png.string(), cv::imread(jpg.string(), cv::IMREAD_COLOR));
  return png;
}

int max_abs_difference(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return 256;
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  double maxv = 0;
  cv::minMaxLoc(diff.reshape(1), nullptr, &maxv);
  return static_cast<int>(maxv);
}

TEST(PillowResize, GivesPillowsBytesOnRealFrames) {
  const auto frames = real_frames();
  if (frames.empty()) GTEST_SKIP() << "no gnm-samples";
  test::TempDir dir;
  struct Case { int width, height; int code; };
  // Up (the 448 processor on small frames), down, anisotropic (the official 256 x 256), each filter.
  const Case cases[] = {{597, 448, 1}, {64, 48, 1}, {256, 256, 3}, {256, 256, 1}, {300, 170, 2}};
  nlohmann::json batch = nlohmann::json::array();
  std::vector<cv::Mat> ours;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const fs::path png = as_png(frames[f], dir, "frame" + std::to_string(f));
    const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
    for (const Case& c : cases) {
      const fs::path out = dir / ("pillow" + std::to_string(batch.size()) + ".png");
      batch.push_back({{"src", png.string()}, {"dst", out.string()}, {"width", c.width}, {"height", c.height}, {"filter", c.code}});
      ours.push_back(pillow_resize(image, c.width, c.height, pillow_filter_from_code(c.code, "test")));
    }
  }
  // The official code's frames: .resize((256, 256)) with Pillow's default filter.
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const fs::path png = dir / ("frame" + std::to_string(f) + ".png");
    const fs::path out = dir / ("pillow" + std::to_string(batch.size()) + ".png");
    batch.push_back({{"src", png.string()}, {"dst", out.string()}, {"width", 256}, {"height", 256}, {"filter", nullptr}});
    ours.push_back(official::frame(cv::imread(png.string(), cv::IMREAD_COLOR)));
  }
  write_json_file(dir / "cases.json", batch);
  const auto r = test::run_command(reference() + "pillow " + (dir / "cases.json").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  ASSERT_EQ(batch.size(), 30u);
  for (std::size_t i = 0; i < batch.size(); ++i)
    EXPECT_EQ(max_abs_difference(ours[i], cv::imread(batch[i]["dst"].get<std::string>(), cv::IMREAD_COLOR)), 0)
        << batch[i].dump();
}

TEST(PillowResize, RejectsWhatItCannotResize) {
  EXPECT_THROW_WITH(pillow_resize(cv::Mat(), 4, 4, PillowFilter::Lanczos), Error, "non-empty 8-bit");
  EXPECT_THROW_WITH(pillow_resize(cv::Mat(4, 4, CV_32FC3), 4, 4, PillowFilter::Lanczos), Error, "8-bit");
  EXPECT_THROW_WITH(pillow_resize(cv::Mat(4, 4, CV_8UC3), 0, 4, PillowFilter::Lanczos), Error, "not positive");
  EXPECT_THROW_WITH(pillow_filter_from_code(4, "preprocessor_config.json"), Error, "preprocessor_config.json: resample 4");
}

class ChameleonVqganTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    folder_ = new test::TempDir();
    const auto r = test::run_command(reference() + "make " + (folder_->path() / "model").string() + " 3 --dtype BF16 --shards 2 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
  }
  static void TearDownTestSuite() {
    delete folder_;
    folder_ = nullptr;
  }
  static fs::path model() { return folder_->path() / "model"; }
  static test::TempDir* folder_;
};
test::TempDir* ChameleonVqganTest::folder_ = nullptr;

// Codes exact wherever the reference's best code is not a near-tie; decoder pixels within
// float tolerance and the post-processed image within one level.
TEST_F(ChameleonVqganTest, IndicesAndPixelsMatchThePyTorchReference) {
  const auto frames = real_frames();
  if (frames.empty()) GTEST_SKIP() << "no gnm-samples";
  const auto vqgan = ChameleonVqgan::load(model());
  ASSERT_EQ(vqgan->image_size(), 64);
  ASSERT_EQ(vqgan->tokens_per_image(), 256);
  test::TempDir dir;
  nlohmann::json batch = nlohmann::json::array();
  std::vector<std::vector<int>> ours;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const std::string n = std::to_string(f);
    const fs::path png = as_png(frames[f], dir, "frame" + n);
    ours.push_back(vqgan->encode(cv::imread(png.string(), cv::IMREAD_COLOR)));
    batch.push_back({{"image", png.string()}, {"codes", ours.back()}, {"encoded", (dir / ("codes" + n + ".json")).string()},
                     {"pixels", (dir / ("pixels" + n + ".f32")).string()}, {"decoded", (dir / ("decoded" + n + ".png")).string()}});
  }
  write_json_file(dir / "cases.json", batch);
  const auto r = test::run_command(reference() + "run " + model().string() + " 64 " + (dir / "cases.json").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  int compared = 0, near_ties = 0;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    SCOPED_TRACE(frames[f].string());
    const auto j = read_json_file(batch[f]["encoded"].get<std::string>(), "reference codes");
    const auto expected = j.at("indices").get<std::vector<int>>();
    const auto gaps = j.at("gaps").get<std::vector<double>>();
    const auto& ids = ours[f];
    ASSERT_EQ(ids.size(), expected.size());
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (gaps[i] < 1e-3) {
        ++near_ties;
        continue;
      }
      EXPECT_EQ(ids[i], expected[i]) << "position " << i << " gap " << gaps[i];
      ++compared;
    }
    const FeatureMap pixels = vqgan->decode_pixels(ids);
    const std::string raw = test::read_bytes(batch[f]["pixels"].get<std::string>());
    ASSERT_EQ(raw.size(), pixels.data.size() * sizeof(float));
    const float* theirs = reinterpret_cast<const float*>(raw.data());
    double max_diff = 0, max_value = 0;
    for (std::size_t i = 0; i < pixels.data.size(); ++i) {
      max_diff = std::max(max_diff, static_cast<double>(std::abs(pixels.data[i] - theirs[i])));
      max_value = std::max(max_value, static_cast<double>(std::abs(theirs[i])));
    }
    EXPECT_LT(max_diff, 1e-4 * std::max(1.0, max_value)) << "largest |pixel| " << max_value;
    EXPECT_LE(max_abs_difference(vqgan->decode(ids), cv::imread(batch[f]["decoded"].get<std::string>(), cv::IMREAD_COLOR)), 1);
  }
  EXPECT_GT(compared, 1000) << near_ties << " near-ties skipped";
  std::cout << compared << " codes compared, " << near_ties << " near-ties skipped\n";
}

TEST_F(ChameleonVqganTest, IsWhatLoadImageTokenizerOpensForAFolder) {
  const auto tok = load_image_tokenizer(model(), 32);
  EXPECT_EQ(tok->kind(), "chameleon_vqgan");
  EXPECT_EQ(tok->image_size(), 32);
  EXPECT_EQ(tok->tokens_per_image(), 64);
  EXPECT_EQ(tok->codebook_size(), 96);
  EXPECT_EQ(tok->codebook().cols(), 16);
  const cv::Mat image(48, 80, CV_8UC3, cv::Scalar(30, 120, 200));
  const auto ids = tok->encode(image);
  ASSERT_EQ(ids.size(), 64u);
  const cv::Mat decoded = tok->decode(ids);
  EXPECT_EQ(decoded.rows, 32);
  EXPECT_EQ(tok->preprocess(image).size(), cv::Size(32, 32));
  EXPECT_THROW_WITH(tok->decode(std::vector<int>(63, 0)), Error, "needs 64");
  EXPECT_THROW_WITH(tok->decode(std::vector<int>(64, 96)), Error, "code 96 at position 0");
}

// `uniwm tokenizer encode/decode` on a folder: codes, and with --ids the ids the reference
// reads from vocabulary_map (shuffled in the test folder, so no offset can pass).
TEST_F(ChameleonVqganTest, CliEncodesAndDecodesCodesAndVocabularyIds) {
  test::TempDir dir;
  const cv::Mat image(60, 90, CV_8UC3, cv::Scalar(40, 160, 90));
  cv::rectangle(image, {10, 10, 30, 20}, cv::Scalar(250, 20, 20), -1);
  const fs::path png = dir / "in.png";
  cv::imwrite(png.string(), image);
  const std::string cli = std::string(UNIWM_CLI) + " tokenizer ";
  const std::string tok = " --tokenizer " + model().string();
  auto codes = test::run_command(cli + "encode" + tok + " " + png.string() + " 2>&1");
  ASSERT_EQ(codes.exit_code, 0) << codes.out;
  auto ids = test::run_command(cli + "encode" + tok + " " + png.string() + " --ids 2>&1");
  ASSERT_EQ(ids.exit_code, 0) << ids.out;
  const std::string code_list = codes.out.substr(0, codes.out.find_last_not_of("\n") + 1);
  const auto expected = test::run_command(reference() + "ids " + model().string() + " " + code_list + " 2>&1");
  ASSERT_EQ(expected.exit_code, 0) << expected.out;
  EXPECT_EQ(ids.out, expected.out);
  EXPECT_NE(ids.out, codes.out);

  const fs::path from_codes = dir / "codes.png", from_ids = dir / "ids.png";
  test::write_bytes(dir / "codes.txt", codes.out);
  test::write_bytes(dir / "ids.txt", ids.out);
  auto r = test::run_command(cli + "decode" + tok + " --out " + from_codes.string() + " < " + (dir / "codes.txt").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  r = test::run_command(cli + "decode" + tok + " --ids --out " + from_ids.string() + " < " + (dir / "ids.txt").string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(test::read_bytes(from_codes), test::read_bytes(from_ids));
  EXPECT_EQ(cv::imread(from_codes.string()).size(), cv::Size(64, 64));

  // Bad input: an id that is no image token, an unreadable image, --ids on a tokenizer file.
  test::write_bytes(dir / "bad.txt", "0," + ids.out);
  r = test::run_command(cli + "decode" + tok + " --ids --out " + from_ids.string() + " < " + (dir / "bad.txt").string() + " 2>&1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("id 0 at position 0 is not an image token"), std::string::npos) << r.out;
  test::write_bytes(dir / "broken.png", "not a png");
  r = test::run_command(cli + "encode" + tok + " " + (dir / "broken.png").string() + " 2>&1");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.out.find("broken.png: unreadable image"), std::string::npos) << r.out;
}

TEST(ChameleonVocabularyMap, ReadsImageIdsFromNamesAndRejectsBadMaps) {
  const nlohmann::json good = {{"<s>", 0}, {"IMGIMGAZ", 7}, {"IMGIMGBZ", 5}, {"IMGIMGCZ", 6}, {"<eoss>", 8}};
  const auto map = ChameleonVocabularyMap::from_json(good, "config.json", 3);
  EXPECT_EQ(map.image_id(0), 7);
  EXPECT_EQ(map.image_id(1), 5);
  EXPECT_EQ(map.image_code(6), 2);
  EXPECT_EQ(map.id_of("<eoss>"), 8);
  EXPECT_FALSE(map.is_image_id(0));
  EXPECT_THROW_WITH(map.image_code(0), Error, "config.json: id 0 is not an image token");
  EXPECT_THROW_WITH(map.id_of("<racm3:break>"), Error, "no token '<racm3:break>'");
  EXPECT_THROW_WITH(ChameleonVocabularyMap::from_json({{"<s>", 0}}, "config.json", 0), Error,
                    "config.json: vocabulary_map has no image tokens");
  EXPECT_THROW_WITH(ChameleonVocabularyMap::from_json({{"IMGIMGAZ", 1}, {"IMGIMGXZ", 2}}, "c", 0), Error, "'IMGIMGXZ'");
  EXPECT_THROW_WITH(ChameleonVocabularyMap::from_json({{"IMGIMGAZ", 1}, {"IMGIMGCZ", 2}}, "c", 0), Error, "not 0..1");
  EXPECT_THROW_WITH(ChameleonVocabularyMap::from_json(good, "c", 8192), Error, "3 image tokens, the VQGAN codebook 8192");
  EXPECT_THROW_WITH(ChameleonVocabularyMap::from_json({{"IMGIMGAZ", 1}, {"IMGIMGBZ", 1}}, "c", 0), Error, "id 1 to two");
}

// A convolution's errors name it: wrong input channels, an input smaller than the kernel,
// weights of the wrong size.
TEST(Conv2d, ErrorsNameTheConvolution) {
  const ConvGeometry g{3, 4, 3, 2, 0, 0, 0, 0};
  const Conv2d conv("encoder.down.0.downsample.conv", g, std::vector<float>(4 * 3 * 9, 0.1f), std::vector<float>(4, 0.0f));
  FeatureMap x(5, 5, 3);
  std::fill(x.data.begin(), x.data.end(), 1.0f);
  const FeatureMap y = conv.forward(x);
  EXPECT_EQ(y.height, 2);
  EXPECT_FLOAT_EQ(y.pixel(1, 1)[3], 0.1f * 27);
  EXPECT_THROW_WITH(conv.forward(FeatureMap(5, 5, 2)), Error, "encoder.down.0.downsample.conv: input has 2 channels");
  EXPECT_THROW_WITH(conv.forward(FeatureMap(1, 1, 3)), Error, "encoder.down.0.downsample.conv: input 1x1 is smaller");
  EXPECT_THROW_WITH(Conv2d("c", g, std::vector<float>(5), std::vector<float>(4)), Error, "c: weight has 5 values, expected 108");
}

// RGBA is blended onto white as HF's blend_rgba does; grey is replicated.
TEST(ChameleonImageProcessor, ConvertsAlphaAndGreyAsHuggingFace) {
  cv::Mat rgba(1, 2, CV_8UC4);
  rgba.at<cv::Vec4b>(0, 0) = {0, 100, 200, 128};
  rgba.at<cv::Vec4b>(0, 1) = {10, 20, 30, 255};
  const cv::Mat bgr = to_bgr_like_hf(rgba, "x");
  const double a = 128 / 255.0;
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0)[0], static_cast<int>((1 - a) * 255 + a * 0));
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 0)[2], static_cast<int>((1 - a) * 255 + a * 200));
  EXPECT_EQ(bgr.at<cv::Vec3b>(0, 1), cv::Vec3b(10, 20, 30));
  EXPECT_EQ(to_bgr_like_hf(cv::Mat(2, 2, CV_8UC1, cv::Scalar(7)), "x").at<cv::Vec3b>(1, 1), cv::Vec3b(7, 7, 7));
  EXPECT_THROW_WITH(to_bgr_like_hf(cv::Mat(2, 2, CV_16UC3), "frame.png"), Error, "frame.png: image depth");
  ChameleonImageProcessor p;
  p.set_size(448);
  const cv::Mat cropped = p.resize_and_crop(cv::Mat(120, 160, CV_8UC3, cv::Scalar(0, 0, 255)));
  EXPECT_EQ(cropped.size(), cv::Size(448, 448));
  const FeatureMap x = p.normalize(cropped);
  EXPECT_FLOAT_EQ(x.pixel(0, 0)[0], static_cast<float>(255 * 0.0078) - 1.0f);  // red first
  EXPECT_FLOAT_EQ(x.pixel(0, 0)[2], -1.0f);
}

// Bad folders fail at load, naming the file and the tensor.
TEST_F(ChameleonVqganTest, BadFoldersNameTheFileAndTensor) {
  test::TempDir dir;
  auto copy = [&](const std::string& name) {
    const fs::path to = dir / name;
    fs::copy(model(), to, fs::copy_options::recursive);
    return to;
  };
  {
    const fs::path m = copy("missing_shard");
    fs::remove(m / "model-00002-of-00002.safetensors");
    EXPECT_THROW_WITH(ChameleonVqgan::load(m), Error, "model-00002-of-00002.safetensors: shard missing");
  }
  {
    const fs::path m = copy("absent_tensor");
    auto index = read_json_file(m / "model.safetensors.index.json", "index");
    index["weight_map"]["model.vqmodel.decoder.extra.weight"] = "model-00001-of-00002.safetensors";
    write_json_file(m / "model.safetensors.index.json", index);
    EXPECT_THROW_WITH(Checkpoint{m}, Error, "tensor 'model.vqmodel.decoder.extra.weight' is absent");
  }
  {
    const fs::path m = copy("unindexed");
    auto index = read_json_file(m / "model.safetensors.index.json", "index");
    index["weight_map"].erase("model.vqmodel.decoder.conv_out.bias");
    write_json_file(m / "model.safetensors.index.json", index);
    EXPECT_THROW_WITH(ChameleonVqgan::load(m), Error, "'model.vqmodel.decoder.conv_out.bias' is missing from the index");
  }
  {
    // A tensor of the wrong shape, and one of a non-floating dtype, in a rewritten shard.
    for (const bool wrong_dtype : {false, true}) {
      const fs::path m = copy(wrong_dtype ? "dtype" : "shape");
      const std::string name = "model.vqmodel.encoder.conv_in.bias";
      const auto index = read_json_file(m / "model.safetensors.index.json", "index");
      const fs::path shard = m / index["weight_map"][name].get<std::string>();
      SafetensorsWriter w;
      {
        const SafetensorsFile file(shard);
        for (const auto& t : file.tensors()) {
          if (t.name != name) w.add(t.name, t.dtype, t.shape, t.data);
        }
      }
      if (wrong_dtype) w.add_i32(name, {32}, std::vector<std::int32_t>(32, 0));
      else w.add_f32(name, {31}, std::vector<float>(31, 0.0f));
      w.write(shard);
      EXPECT_THROW_WITH(ChameleonVqgan::load(m), Error, wrong_dtype ? "dtype I32" : name);
      if (!wrong_dtype) EXPECT_THROW_WITH(ChameleonVqgan::load(m), Error, "[31]");
    }
  }
  {
    const fs::path m = copy("no_vq_config");
    write_json_file(m / "config.json", nlohmann::json{{"model_type", "chameleon"}});
    EXPECT_THROW_WITH(ChameleonVqgan::load(m), Error, "'vq_config' is missing");
    EXPECT_FALSE(is_chameleon_folder(m));
    EXPECT_TRUE(is_chameleon_folder(model()));
  }
  {
    const fs::path m = copy("bad_processor");
    write_json_file(m / "preprocessor_config.json", nlohmann::json{{"resample", 7}});
    EXPECT_THROW_WITH(ChameleonVqgan::load(m), Error, "preprocessor_config.json: resample 7");
  }
  EXPECT_THROW_WITH(load_image_tokenizer(model(), 42), Error, "not a multiple of the downsampling 4");
}

}  // namespace
}  // namespace uniwm::worldmodel
