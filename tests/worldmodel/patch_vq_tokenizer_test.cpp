#include "worldmodel/patch_vq_tokenizer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "../test_util.h"
#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {
namespace fs = std::filesystem;
namespace {

// Images made of 8x8 blocks of a few flat colours: a codebook with those colours reconstructs them exactly.
std::vector<cv::Mat> block_images(int count, std::uint32_t seed) {
  const cv::Vec3b palette[] = {{0, 0, 0}, {255, 255, 255}, {0, 0, 255}, {0, 255, 0}, {255, 0, 0}, {40, 90, 160}};
  std::mt19937 rng(seed);
  std::vector<cv::Mat> out;
  for (int i = 0; i < count; ++i) {
    cv::Mat m(64, 64, CV_8UC3);
    for (int by = 0; by < 8; ++by)
      for (int bx = 0; bx < 8; ++bx) m(cv::Rect(bx * 8, by * 8, 8, 8)).setTo(palette[rng() % 6]);
    out.push_back(m);
  }
  return out;
}

PatchVqConfig small_config() {
  PatchVqConfig c;
  c.codebook_size = 6;
  c.seed = 3;
  return c;
}

TEST(PatchVq, ReconstructsImagesBuiltFromItsCodesExactly) {
  const auto images = block_images(20, 1);
  const auto tok = PatchVqTokenizer::train(images, small_config());
  EXPECT_EQ(tok.tokens_per_image(), 64);
  EXPECT_EQ(tok.codebook_size(), 6);
  EXPECT_EQ(tok.codebook().cols(), 8 * 8 * 3);
  for (const auto& im : block_images(5, 99)) {
    const auto ids = tok.encode(im);
    ASSERT_EQ(ids.size(), 64u);
    const cv::Mat rec = tok.decode(ids);
    EXPECT_EQ(cv::norm(rec, im, cv::NORM_INF), 0.0);
  }
}

TEST(PatchVq, EncodeIsTheNearestCodeAndCodesAreRasterOrder) {
  const auto tok = PatchVqTokenizer::train(block_images(20, 1), small_config());
  cv::Mat im(64, 64, CV_8UC3, cv::Scalar(0, 0, 0));
  im(cv::Rect(8, 0, 8, 8)).setTo(cv::Scalar(250, 250, 250));  // near white, second patch of row 0
  const auto ids = tok.encode(im);
  const cv::Mat white(64, 64, CV_8UC3, cv::Scalar(255, 255, 255));
  const int white_code = tok.encode(white)[0];
  EXPECT_EQ(ids[1], white_code);
  EXPECT_NE(ids[0], white_code);
  EXPECT_EQ(ids[8], ids[0]);
}

TEST(PatchVq, SameSeedSameBytesOtherSeedOtherCodebook) {
  test::TempDir dir;
  auto images = block_images(10, 2);
  // Add noise so that k-means++ seeding actually matters.
  std::mt19937 rng(5);
  for (auto& im : images)
    for (int k = 0; k < 300; ++k) im.at<cv::Vec3b>(rng() % 64, rng() % 64) = cv::Vec3b(rng() % 256, rng() % 256, rng() % 256);
  PatchVqConfig c;
  c.codebook_size = 32;
  c.seed = 11;
  PatchVqTokenizer::train(images, c).save(dir / "a.safetensors");
  PatchVqTokenizer::train(images, c).save(dir / "b.safetensors");
  c.seed = 12;
  PatchVqTokenizer::train(images, c).save(dir / "c.safetensors");
  EXPECT_EQ(test::read_bytes(dir / "a.safetensors"), test::read_bytes(dir / "b.safetensors"));
  EXPECT_NE(test::read_bytes(dir / "a.safetensors"), test::read_bytes(dir / "c.safetensors"));
}

TEST(PatchVq, SaveLoadRoundTripThroughTheGenericLoader) {
  test::TempDir dir;
  const auto tok = PatchVqTokenizer::train(block_images(20, 1), small_config());
  tok.save(dir / "t.safetensors");
  const auto loaded = load_image_tokenizer(dir / "t.safetensors");
  EXPECT_EQ(loaded->kind(), "patch_vq");
  EXPECT_EQ(loaded->image_size(), 64);
  EXPECT_EQ(loaded->codebook(), tok.codebook());
  const auto im = block_images(1, 42)[0];
  EXPECT_EQ(loaded->encode(im), tok.encode(im));
}

TEST(PatchVq, CentreCropsAndResizesWithAreaInterpolation) {
  // A 200x100 image: left and right quarters red, the centre square green.
  cv::Mat im(100, 200, CV_8UC3, cv::Scalar(0, 0, 255));
  im(cv::Rect(50, 0, 100, 100)).setTo(cv::Scalar(0, 255, 0));
  const cv::Mat sq = center_crop_resize(im, 64);
  ASSERT_EQ(sq.size(), cv::Size(64, 64));
  EXPECT_EQ(sq.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 255, 0));
  EXPECT_EQ(sq.at<cv::Vec3b>(63, 63), cv::Vec3b(0, 255, 0));
  // Area interpolation averages: a 2x2 checkerboard of 0/255 shrinks to mid-grey.
  cv::Mat checker(128, 128, CV_8UC3);
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 128; ++x) checker.at<cv::Vec3b>(y, x) = ((x + y) % 2) ? cv::Vec3b(255, 255, 255) : cv::Vec3b(0, 0, 0);
  const cv::Mat grey = center_crop_resize(checker, 64);
  EXPECT_NEAR(grey.at<cv::Vec3b>(10, 10)[0], 128, 1);
}

TEST(PatchVq, OtherSizesAndPatchSizes) {
  PatchVqConfig c;
  c.image_size = 32;
  c.patch_size = 4;
  c.codebook_size = 16;
  const auto tok = PatchVqTokenizer::train(block_images(4, 1), c);
  EXPECT_EQ(tok.tokens_per_image(), 64);
  EXPECT_EQ(tok.decode(tok.encode(block_images(1, 3)[0])).size(), cv::Size(32, 32));
  c.patch_size = 5;
  EXPECT_THROW_WITH(PatchVqTokenizer::train(block_images(4, 1), c), Error, "multiple of patch_size");
}

TEST(PatchVq, BadInputGivesClearErrors) {
  test::TempDir dir;
  const auto tok = PatchVqTokenizer::train(block_images(20, 1), small_config());
  EXPECT_THROW_WITH(tok.encode(cv::Mat(64, 64, CV_8UC1, cv::Scalar(0))), Error, "1 channels, expected 3");
  EXPECT_THROW_WITH(tok.encode(cv::Mat(64, 64, CV_8UC4, cv::Scalar(0))), Error, "4 channels");
  EXPECT_THROW_WITH(tok.encode(cv::Mat(64, 64, CV_32FC3, cv::Scalar(0))), Error, "8-bit");
  EXPECT_THROW_WITH(tok.encode(cv::Mat()), Error, "empty image");
  EXPECT_THROW_WITH(tok.decode(std::vector<int>(63, 0)), Error, "got 63 codes");
  std::vector<int> ids(64, 0);
  ids[10] = 6;
  EXPECT_THROW_WITH(tok.decode(ids), Error, "code 6 at position 10");
  EXPECT_THROW_WITH(PatchVqTokenizer::train(block_images(1, 1), PatchVqConfig{}), Error, "fewer than the codebook size");

  // Files: unreadable image, grey PNG, missing metadata, corrupt tokenizer.
  test::write_bytes(dir / "junk.jpg", "definitely not a jpeg");
  EXPECT_THROW_WITH(read_image(dir / "junk.jpg"), Error, "junk.jpg: unreadable image");
  EXPECT_THROW_WITH(read_image(dir / "absent.png"), Error, "absent.png: no such image");
  cv::imwrite((dir / "grey.png").string(), cv::Mat(8, 8, CV_8UC1, cv::Scalar(3)));
  EXPECT_THROW_WITH(read_image(dir / "grey.png"), Error, "grey.png: image has 1 channels");
  SafetensorsWriter w;
  const std::vector<float> v(192, 0.0f);
  w.add_f32("codebook", {1, 192}, v);
  w.write(dir / "nometa.safetensors");
  EXPECT_THROW_WITH(load_image_tokenizer(dir / "nometa.safetensors"), Error, "'uniwm.tokenizer' is missing");
  w.set_metadata("uniwm.tokenizer", "patch_vq");
  w.set_metadata("image_size", "64x");
  w.set_metadata("patch_size", "8");
  w.write(dir / "badmeta.safetensors");
  EXPECT_THROW_WITH(load_image_tokenizer(dir / "badmeta.safetensors"), Error, "'image_size' is not an integer");
  tok.save(dir / "t.safetensors");
  std::string bytes = test::read_bytes(dir / "t.safetensors");
  test::write_bytes(dir / "t.safetensors", bytes.substr(0, bytes.size() - 100));
  EXPECT_THROW_WITH(load_image_tokenizer(dir / "t.safetensors"), Error, "t.safetensors");
}

// The acceptance check: trained on the first 10 trajectories (sorted) of each real dataset,
// evaluated on the other 5 of each, at 64x64 with the default 1024 codes and seed 1.
TEST(PatchVq, RealDataReconstructionPsnrFloor) {
  const fs::path root = UNIWM_SAMPLES_DIR;
  if (root.empty() || !fs::exists(root)) GTEST_SKIP() << "no gnm-samples at " << root;
  std::vector<cv::Mat> train, held_out;
  for (const char* dataset : {"go_stanford", "recon", "sacson", "scand", "tartan_drive"}) {
    std::vector<fs::path> trajs;
    for (const auto& e : fs::directory_iterator(root / dataset))
      if (e.is_directory()) trajs.push_back(e.path());
    std::sort(trajs.begin(), trajs.end());
    ASSERT_EQ(trajs.size(), 15u) << dataset;
    for (std::size_t t = 0; t < trajs.size(); ++t) {
      std::vector<fs::path> frames;  // sorted as `uniwm tokenizer train` sorts them
      for (const auto& e : fs::directory_iterator(trajs[t]))
        if (e.path().extension() == ".jpg") frames.push_back(e.path());
      std::sort(frames.begin(), frames.end());
      for (const auto& f : frames) (t < 10 ? train : held_out).push_back(read_image(f));
    }
  }
  EXPECT_EQ(train.size(), 764u);
  EXPECT_EQ(held_out.size(), 395u);
  PatchVqConfig c;
  c.seed = 1;
  const auto tok = PatchVqTokenizer::train(train, c);
  double sum = 0.0;
  for (const auto& im : held_out) sum += cv::PSNR(tok.preprocess(im), tok.decode(tok.encode(im)), 255.0);
  const double psnr = sum / held_out.size();
  std::cout << "held-out reconstruction PSNR at 64x64: " << psnr << " dB\n";
  EXPECT_GT(psnr, 21.0);  // measured 21.71 dB (docs/RESULTS.md)
}

}  // namespace
}  // namespace uniwm::worldmodel
