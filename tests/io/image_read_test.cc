// ReadFlightImage must give exactly the pixels of cv::imread(path, IMREAD_UNCHANGED) for
// every file: the fast gray-PNG decoder on the files it takes, cv::imread on the others.

#include <gtest/gtest.h>

#include <array>
#include <filesystem>
#include <cstdint>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "io/flight_reader.h"
#include "support/test_support.h"

namespace pavemap {
namespace {

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  if (a.empty() || b.empty()) return a.empty() && b.empty();
  return a.type() == b.type() && a.size() == b.size() && cv::norm(a, b, cv::NORM_INF) == 0.0;
}

void ExpectSameAsImread(const std::string& path) {
  const cv::Mat expected = cv::imread(path, cv::IMREAD_UNCHANGED);
  const cv::Mat actual = ReadFlightImage(path);
  EXPECT_TRUE(SameImage(actual, expected)) << path;
}

// Texture with fine noise, smooth ramps and flat areas, so that an encoder's adaptive
// filtering picks different filters on different rows.
cv::Mat TestImage(int width, int height, int channels, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_int_distribution<int> noise(0, 255);
  cv::Mat image(height, width, CV_8UC(channels));
  for (int v = 0; v < height; ++v) {
    uint8_t* row = image.ptr<uint8_t>(v);
    for (int i = 0; i < width * channels; ++i) {
      const int u = i / channels;
      row[i] = static_cast<uint8_t>(v % 40 < 10   ? noise(random)
                                    : v % 40 < 25 ? (u + 3 * v) & 255
                                                  : 77);
    }
  }
  return image;
}

uint32_t Crc32(const uint8_t* data, size_t size, uint32_t crc = 0) {
  crc = ~crc;
  for (size_t i = 0; i < size; ++i) {
    crc ^= data[i];
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

void PutBigEndian32(uint32_t value, std::vector<uint8_t>* out) {
  for (int shift = 24; shift >= 0; shift -= 8) out->push_back(static_cast<uint8_t>(value >> shift));
}

void PutChunk(const char* type, const std::vector<uint8_t>& data, std::vector<uint8_t>* out) {
  PutBigEndian32(static_cast<uint32_t>(data.size()), out);
  std::vector<uint8_t> body(type, type + 4);
  body.insert(body.end(), data.begin(), data.end());
  out->insert(out->end(), body.begin(), body.end());
  PutBigEndian32(Crc32(body.data(), body.size()), out);
}

// A gray PNG whose row y is written with filter type filters[y % filters.size()], its zlib
// stream in stored (uncompressed) deflate blocks: every PNG filter is exercised exactly as
// chosen, and libpng (through cv::imread) is the reference decoder.
std::vector<uint8_t> HandMadeGrayPng(const cv::Mat& image, const std::vector<int>& filters) {
  const int width = image.cols, height = image.rows;
  std::vector<uint8_t> raw;
  for (int y = 0; y < height; ++y) {
    const int filter = filters[y % filters.size()];
    raw.push_back(static_cast<uint8_t>(filter));
    const uint8_t* row = image.ptr<uint8_t>(y);
    const uint8_t* up = y > 0 ? image.ptr<uint8_t>(y - 1) : nullptr;
    for (int x = 0; x < width; ++x) {
      const int a = x > 0 ? row[x - 1] : 0;
      const int b = up != nullptr ? up[x] : 0;
      const int c = x > 0 && up != nullptr ? up[x - 1] : 0;
      int predictor = 0;
      if (filter == 1) predictor = a;
      if (filter == 2) predictor = b;
      if (filter == 3) predictor = (a + b) / 2;
      if (filter == 4) {
        const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
        predictor = pa <= pb && pa <= pc ? a : (pb <= pc ? b : c);
      }
      raw.push_back(static_cast<uint8_t>(row[x] - predictor));
    }
  }
  std::vector<uint8_t> zlib = {0x78, 0x01};
  for (size_t pos = 0; pos < raw.size(); pos += 65535) {
    const size_t n = std::min<size_t>(65535, raw.size() - pos);
    zlib.push_back(pos + n == raw.size() ? 1 : 0);  // BFINAL, BTYPE = stored
    zlib.push_back(static_cast<uint8_t>(n & 255));
    zlib.push_back(static_cast<uint8_t>(n >> 8));
    zlib.push_back(static_cast<uint8_t>(~n & 255));
    zlib.push_back(static_cast<uint8_t>((~n >> 8) & 255));
    zlib.insert(zlib.end(), raw.begin() + pos, raw.begin() + pos + n);
  }
  uint32_t s1 = 1, s2 = 0;
  for (uint8_t byte : raw) {
    s1 = (s1 + byte) % 65521;
    s2 = (s2 + s1) % 65521;
  }
  PutBigEndian32((s2 << 16) | s1, &zlib);
  std::vector<uint8_t> png = {137, 80, 78, 71, 13, 10, 26, 10};
  std::vector<uint8_t> header;
  PutBigEndian32(static_cast<uint32_t>(width), &header);
  PutBigEndian32(static_cast<uint32_t>(height), &header);
  header.insert(header.end(), {8, 0, 0, 0, 0});
  PutChunk("IHDR", header, &png);
  // Two IDAT chunks: the stream may be split anywhere.
  const size_t half = zlib.size() / 2;
  PutChunk("IDAT", std::vector<uint8_t>(zlib.begin(), zlib.begin() + half), &png);
  PutChunk("IDAT", std::vector<uint8_t>(zlib.begin() + half, zlib.end()), &png);
  PutChunk("IEND", {}, &png);
  return png;
}

void WriteBytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

TEST(ImageReadTest, EveryPngFilterGivesImreadPixels) {
  const testing::TempDir dir;
  const cv::Mat image = TestImage(97, 61, 1, 5);
  const std::vector<std::vector<int>> filter_sets = {{0}, {1}, {2}, {3}, {4}, {4, 3, 2, 1, 0}};
  for (size_t i = 0; i < filter_sets.size(); ++i) {
    const std::string path = dir.path() + "/filters" + std::to_string(i) + ".png";
    WriteBytes(path, HandMadeGrayPng(image, filter_sets[i]));
    const cv::Mat read = ReadFlightImage(path);
    ASSERT_TRUE(SameImage(read, image)) << "filters set " << i;
    ExpectSameAsImread(path);
  }
}

TEST(ImageReadTest, OpenCvEncodedPngsAtEveryCompressionGiveImreadPixels) {
  const testing::TempDir dir;
  const cv::Mat gray = TestImage(824, 449, 1, 7);
  for (int level = 0; level <= 9; level += 3) {
    for (int strategy : {cv::IMWRITE_PNG_STRATEGY_DEFAULT, cv::IMWRITE_PNG_STRATEGY_FILTERED,
                         cv::IMWRITE_PNG_STRATEGY_RLE, cv::IMWRITE_PNG_STRATEGY_FIXED}) {
      const std::string path =
          dir.path() + "/gray_" + std::to_string(level) + "_" + std::to_string(strategy) + ".png";
      ASSERT_TRUE(cv::imwrite(path, gray,
                              {cv::IMWRITE_PNG_COMPRESSION, level, cv::IMWRITE_PNG_STRATEGY, strategy}));
      ASSERT_TRUE(SameImage(ReadFlightImage(path), gray)) << path;
      ExpectSameAsImread(path);
    }
  }
}

// Files the fast decoder does not take, or must not: colour, 16 bits, truncated, a bad CRC,
// not a PNG at all, missing. The result is cv::imread's whatever it is.
TEST(ImageReadTest, OtherFilesFallBackToImread) {
  const testing::TempDir dir;
  const std::string color = dir.path() + "/color.png";
  ASSERT_TRUE(cv::imwrite(color, TestImage(64, 48, 3, 9)));
  ExpectSameAsImread(color);
  EXPECT_EQ(ReadFlightImage(color).channels(), 3);

  cv::Mat deep(40, 30, CV_16UC1);
  cv::randu(deep, 0, 65535);
  const std::string deep_path = dir.path() + "/deep.png";
  ASSERT_TRUE(cv::imwrite(deep_path, deep));
  ExpectSameAsImread(deep_path);
  EXPECT_EQ(ReadFlightImage(deep_path).depth(), CV_16U);

  const std::vector<uint8_t> good = HandMadeGrayPng(TestImage(50, 40, 1, 3), {4, 1});
  std::vector<uint8_t> truncated(good.begin(), good.begin() + good.size() / 2);
  WriteBytes(dir.path() + "/truncated.png", truncated);
  ExpectSameAsImread(dir.path() + "/truncated.png");
  EXPECT_TRUE(ReadFlightImage(dir.path() + "/truncated.png").empty());

  std::vector<uint8_t> bad_crc = good;
  bad_crc[8 + 25 + 20] ^= 0x40;  // a byte inside the first IDAT's data
  WriteBytes(dir.path() + "/bad_crc.png", bad_crc);
  ExpectSameAsImread(dir.path() + "/bad_crc.png");

  const std::string jpeg = dir.path() + "/image.jpg";
  ASSERT_TRUE(cv::imwrite(jpeg, TestImage(32, 32, 1, 4)));
  ExpectSameAsImread(jpeg);
  WriteBytes(dir.path() + "/text.png", {'n', 'o', 't', ' ', 'a', ' ', 'p', 'n', 'g'});
  EXPECT_TRUE(ReadFlightImage(dir.path() + "/text.png").empty());
  EXPECT_TRUE(ReadFlightImage(dir.path() + "/missing.png").empty());
}

// Real files from the shared data: whatever they are, the pixels are cv::imread's.
TEST(ImageReadTest, SharedDataImagesGiveImreadPixels) {
  PAVEMAP_SKIP_WITHOUT_SHARED_DATA("stereo_pairs/real_pavement");
  const std::string dir = testing::SharedDataDir() + "/stereo_pairs/real_pavement/model1/";
  ExpectSameAsImread(dir + "L1.png");
  ExpectSameAsImread(dir + "R1.png");
}

}  // namespace
}  // namespace pavemap
