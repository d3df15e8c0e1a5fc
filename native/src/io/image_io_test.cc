#include "io/image_io.h"

#include <gtest/gtest.h>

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
