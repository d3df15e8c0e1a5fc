#include "io/image_io.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>

#include <OpenImageIO/imageio.h>

#include "core/color.h"
#include "core/error.h"
#include "testing/temp_dir.h"

namespace sunshift {
namespace {

void WritePng8(const std::string& path, int w, int h, const std::vector<uint8_t>& rgb) {
  auto out = OIIO::ImageOutput::create(path);
  ASSERT_TRUE(out);
  ASSERT_TRUE(out->open(path, OIIO::ImageSpec(w, h, 3, OIIO::TypeDesc::UINT8)));
  ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT8, rgb.data()));
  out->close();
}

TEST(ImageIo, ExrRoundTripKeepsValuesAndChannelNames) {
  testing::TempDir dir;
  Image image(5, 3, 4);
  for (size_t i = 0; i < image.values().size(); ++i) image.values()[i] = 0.125f * static_cast<float>(i);
  WriteImage(dir.File("a.exr"), image, {"reflectance.R", "reflectance.G", "reflectance.B", "visibility.V"}, false);
  std::vector<std::string> names;
  const Image back = ReadImageChannels(dir.File("a.exr"), &names);
  ASSERT_EQ(back.channels(), 4);
  ASSERT_EQ(back.width(), 5);
  EXPECT_EQ(back.values(), image.values());  // float EXR: exact
  // OpenEXR stores channels sorted by name; OIIO returns them in file order.
  EXPECT_EQ(names.size(), 4u);
  EXPECT_NE(std::find(names.begin(), names.end(), "visibility.V"), names.end());
}

TEST(ImageIo, HalfExrIsLinearRgbAndAllValid) {
  testing::TempDir dir;
  Image image(4, 2, 3, 0.5f);
  image.at(1, 1, 2) = 7.0f;  // over 1 is not "clipped" in a float format
  WriteImage(dir.File("h.exr"), image);
  const LoadedImage loaded = ReadImageRgb(dir.File("h.exr"));
  EXPECT_FLOAT_EQ(loaded.rgb.at(0, 0, 0), 0.5f);
  EXPECT_FLOAT_EQ(loaded.rgb.at(1, 1, 2), 7.0f);
  EXPECT_EQ(loaded.clipped, 0u);
  EXPECT_EQ(loaded.valid.at(1, 1), 1);
}

TEST(ImageIo, SrgbPngIsLinearisedAndClippedPixelsMasked) {
  testing::TempDir dir;
  // Pixel 0: mid grey 128; pixel 1: red channel clipped at 255; pixel 2: black.
  WritePng8(dir.File("p.png"), 3, 1, {128, 128, 128, 255, 10, 10, 0, 0, 0});
  const LoadedImage srgb = ReadImageRgb(dir.File("p.png"));
  EXPECT_NEAR(srgb.rgb.at(0, 0, 0), SrgbToLinear(128.0f / 255.0f), 1e-6);
  EXPECT_NEAR(srgb.rgb.at(0, 0, 0), 0.2158605f, 1e-5);
  EXPECT_EQ(srgb.valid.at(0, 0), 1);
  EXPECT_EQ(srgb.valid.at(1, 0), 0);
  EXPECT_EQ(srgb.valid.at(2, 0), 1);
  EXPECT_EQ(srgb.clipped, 1u);
  const LoadedImage linear = ReadImageRgb(dir.File("p.png"), ColorSpace::kLinear);
  EXPECT_NEAR(linear.rgb.at(0, 0, 0), 128.0f / 255.0f, 1e-6);
}

TEST(ImageIo, NonFiniteValuesAreMaskedAndZeroed) {
  testing::TempDir dir;
  Image image(2, 1, 3, 0.25f);
  image.at(1, 0, 1) = std::numeric_limits<float>::quiet_NaN();
  WriteImage(dir.File("n.exr"), image, {}, false);
  const LoadedImage loaded = ReadImageRgb(dir.File("n.exr"));
  EXPECT_EQ(loaded.valid.at(1, 0), 0);
  EXPECT_EQ(loaded.rgb.at(1, 0, 1), 0.0f);
  EXPECT_EQ(loaded.invalid, 1u);
}

TEST(ImageIo, GreyImagesAreReplicated) {
  testing::TempDir dir;
  WriteImage(dir.File("g.exr"), Image(2, 2, 1, 0.75f), {"Y"}, false);
  const LoadedImage loaded = ReadImageRgb(dir.File("g.exr"));
  EXPECT_EQ(loaded.rgb.channels(), 3);
  EXPECT_FLOAT_EQ(loaded.rgb.at(1, 1, 2), 0.75f);
}

TEST(ImageIo, ErrorsNameTheFile) {
  testing::TempDir dir;
  WriteImage(dir.File("s.exr"), Image(4, 2, 3));
  try {
    ReadImageRgb(dir.File("s.exr"), ColorSpace::kSrgb, 8, 2);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("s.exr: image is 4x2 but its camera is 8x2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadImageRgb(dir.File("missing.exr")), Error);
  const std::string junk = dir.Write("junk.png", "\x89PNG\r\n\x1a\n garbage that is not a png");
  EXPECT_THROW(ReadImageRgb(junk), Error);
  // A truncated EXR: the header parses, the pixels do not.
  std::ifstream in(dir.File("s.exr"), std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string cut = dir.Write("cut.exr", bytes.substr(0, bytes.size() / 2));
  EXPECT_THROW(ReadImageRgb(cut), Error);
}

// libjpeg only warns about a truncated stream (and fills the rest with grey): that must be an error.
TEST(ImageIo, TruncatedJpegIsAnErrorOnOneLine) {
  testing::TempDir dir;
  std::vector<uint8_t> rgb(64 * 48 * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<uint8_t>((i * 7) % 251);
  const std::string full = dir.File("full.jpg");
  {
    auto out = OIIO::ImageOutput::create(full);
    ASSERT_TRUE(out);
    ASSERT_TRUE(out->open(full, OIIO::ImageSpec(64, 48, 3, OIIO::TypeDesc::UINT8)));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT8, rgb.data()));
    out->close();
  }
  EXPECT_EQ(ReadImageRgb(full).rgb.width(), 64);
  std::ifstream in(full, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (const std::string& name : {std::string("cut.jpg"), std::string("cut.png")}) {
    std::string data = bytes;
    if (name == "cut.png") {
      WritePng8(dir.File("full.png"), 64, 48, rgb);
      std::ifstream png(dir.File("full.png"), std::ios::binary);
      data.assign((std::istreambuf_iterator<char>(png)), std::istreambuf_iterator<char>());
    }
    const std::string cut = dir.Write(name, data.substr(0, data.size() / 2));
    try {
      ReadImageRgb(cut);
      ADD_FAILURE() << name << " was read";
    } catch (const Error& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(cut + ": cannot decode image: "), std::string::npos) << message;
      EXPECT_EQ(message.find('\n'), std::string::npos) << message;  // libpng's messages are multi-line
    }
  }
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Where the value of the EXR header attribute `name` of `type` starts (after its int32 size).
size_t ExrValueAt(const std::string& bytes, const std::string& name, const std::string& type) {
  const std::string key = name + '\0' + type + '\0';
  const size_t at = bytes.find(key);
  EXPECT_NE(at, std::string::npos) << name;
  return at + key.size() + 4;
}

void PutInt32(std::string& bytes, size_t at, std::int32_t v) {
  for (int i = 0; i < 4; ++i) bytes[at + i] = static_cast<char>((static_cast<std::uint32_t>(v) >> (8 * i)) & 0xff);
}

// The error ReadImageRgb gives for `bytes` ("" if it reads).
std::string ReadError(const testing::TempDir& dir, const std::string& name, const std::string& bytes) {
  const std::string path = dir.Write(name, bytes);
  try {
    ReadImageRgb(path);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// OpenEXR sizes buffers from the header before reading pixels: the pre-check must refuse headers
// the file cannot back (fuzz_image found 1.6 GB allocations from a few hundred bytes).
TEST(ImageIo, ExrHeadersThatWouldMakeOpenExrAllocateAreRefused) {
  testing::TempDir dir;
  WriteImage(dir.File("s.exr"), Image(8, 4, 3, 0.25f));
  const std::string good = ReadBytes(dir.File("s.exr"));
  ASSERT_EQ(ReadError(dir, "good.exr", good), "");
  const size_t data_window = ExrValueAt(good, "dataWindow", "box2i");
  const auto with_window = [&](const std::string& name, std::int32_t x0, std::int32_t y0, std::int32_t x1,
                               std::int32_t y1) {
    std::string bytes = good;
    PutInt32(bytes, data_window, x0);
    PutInt32(bytes, data_window + 4, y0);
    PutInt32(bytes, data_window + 8, x1);
    PutInt32(bytes, data_window + 12, y1);
    return ReadError(dir, name, bytes);
  };
  std::string message = with_window("flipped.exr", 0, 121599, 7, 727);
  EXPECT_NE(message.find("flipped.exr: cannot read image: EXR dataWindow (0,121599)-(7,727) is not a window"),
            std::string::npos) << message;
  message = with_window("far.exr", 0, 0, 7, 1200000000);
  EXPECT_NE(message.find("is not a window"), std::string::npos) << message;
  // The open finding's window: 16777217 x 254 pixels.
  message = with_window("wide.exr", -16777216, 474, 0, 727);
  EXPECT_NE(message.find("wide.exr: image header claims 16777217x254 pixels (EXR data window (-16777216,474)-(0,727)); "
                         "at most 268435456 pixels are read"), std::string::npos) << message;
  // Within the pixel limit, but one ZIP chunk (16 lines) of 2^23-pixel lines is 768 MB of RGB halfs.
  message = with_window("line.exr", 0, 0, (1 << 23) - 1, 3);
  EXPECT_NE(message.find("line.exr: cannot read image: EXR scan line chunks of 134217728 pixels x 6 bytes"),
            std::string::npos) << message;
  // 4 x 100000 lines need a 12500-entry offset table (ZIP: 16 lines a chunk): not in 400 bytes.
  message = with_window("tall.exr", 0, 0, 3, 199999);
  EXPECT_NE(message.find("tall.exr: cannot read image: EXR offset table needs 12500 entries (100000 bytes) but "
                         "the file has "), std::string::npos) << message;
  {
    // A file cut inside its offset table: 2000 uncompressed lines are 2000 entries, 16000 bytes.
    OIIO::ImageSpec spec(4, 2000, 3, OIIO::TypeDesc::HALF);
    spec.attribute("compression", "none");
    const std::string path = dir.File("lines.exr");
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out && out->open(path, spec));
    const std::vector<float> zeros(4 * 2000 * 3, 0.0f);
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, zeros.data()));
    out->close();
    const std::string lines = ReadBytes(path);
    ASSERT_EQ(ReadError(dir, "lines.exr", lines), "");
    message = ReadError(dir, "cut_table.exr", lines.substr(0, 2000));
    EXPECT_NE(message.find("cut_table.exr: cannot read image: EXR offset table needs 2000 entries (16000 bytes) but "
                           "the file has "), std::string::npos) << message;
  }
  {
    std::string bytes = good;
    const size_t compression = ExrValueAt(good, "compression", "compression");
    PutInt32(bytes, compression - 4, 2);
    message = ReadError(dir, "size.exr", bytes);
    EXPECT_NE(message.find("size.exr: cannot read image: EXR header attribute 'compression' (compression) "
                           "declares 2 bytes; a compression has 1"), std::string::npos) << message;
  }
  {
    // A preview attribute of 100 x 100 pixels that declares 12 bytes (OpenEXR would allocate 40 KB, or
    // 17 GB for 65535 x 65535).
    std::string preview = std::string("preview\0preview\0", 16) + std::string(4, '\0') + std::string(12, '\0');
    PutInt32(preview, 16, 12);
    PutInt32(preview, 20, 100);
    PutInt32(preview, 24, 100);
    std::string bytes = good;
    bytes.insert(8, preview);
    message = ReadError(dir, "preview.exr", bytes);
    EXPECT_NE(message.find("preview.exr: cannot read image: EXR preview image does not match its declared 12 bytes"),
              std::string::npos) << message;
  }
}

// The pre-check must accept what OpenEXR writes: the fuzz seeds in tests/fuzz/extra/image (tiled,
// mipmapped, two-part, every codec; written by make_image_seeds.cc from the fixture's back.png)
// read at the photo's size with its values.
TEST(ImageIo, TiledMipmappedMultipartAndEveryCodecStillRead) {
  const std::filesystem::path seeds = std::filesystem::path(SUNSHIFT_TEST_DATA) / ".." / "fuzz" / "extra" / "image";
  const std::string photo_path = (std::filesystem::path(SUNSHIFT_TEST_DATA) / "fixture_scene" / "images" / "back.png").string();
  const Image photo = ReadImageChannels(photo_path);  // the stored sRGB values, as the seeds hold them
  size_t exrs = 0, others = 0;
  for (const auto& entry : std::filesystem::directory_iterator(seeds)) {
    const std::string path = entry.path().string(), ext = entry.path().extension().string();
    SCOPED_TRACE(path);
    const LoadedImage image = ReadImageRgb(path, ColorSpace::kLinear, photo.width(), photo.height());
    ASSERT_EQ(image.rgb.width(), photo.width());
    if (ext != ".exr") {
      ++others;
      continue;
    }
    ++exrs;
    // Half floats (and B44's and DWA's lossy codecs) hold the photo's 8-bit values to a few 1e-3.
    const bool lossy = entry.path().stem().string().rfind("b44", 0) == 0 || entry.path().stem().string().rfind("dwa", 0) == 0;
    double worst = 0.0;
    for (int y = 0; y < photo.height(); ++y)
      for (int x = 0; x < photo.width(); ++x)
        for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(double(image.rgb.at(x, y, c)) - photo.at(x, y, c)));
    EXPECT_LT(worst, lossy ? 0.1 : 2e-3);
  }
  EXPECT_EQ(exrs, 12u);
  EXPECT_EQ(others, 6u);
}

TEST(ImageIo, WritesNoTemporaryLeftovers) {
  testing::TempDir dir;
  WriteImage(dir.File("out/x.exr"), Image(2, 2, 3));
  WritePreviewPng(dir.File("out/x.png"), Image(2, 2, 3, 0.5f));
  size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.File("out"))) {
    ++files;
    EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos);
  }
  EXPECT_EQ(files, 2u);
  const LoadedImage png = ReadImageRgb(dir.File("out/x.png"));
  EXPECT_NEAR(png.rgb.at(0, 0, 0), 0.5f, 0.005f);  // sRGB encode + decode, 8-bit
}

}  // namespace
}  // namespace sunshift
