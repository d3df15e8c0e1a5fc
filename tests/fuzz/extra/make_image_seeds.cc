// Writes tests/fuzz/extra/image/: fuzz_image seeds in forms the fixture and the bad cases lack
// (tests/fuzz/make_corpus.py copies them into tests/fuzz/corpus/image/). Each is a small valid file
// made by OpenImageIO from the fixture photo back.png: a baseline and a progressive JPEG, a grey
// JPEG, 16-bit, grey + alpha and RGBA PNGs, tiled, mipmapped and two-part EXRs, and scan-line
// EXRs with every codec OpenEXR 3.1 has besides ZIP. Run once by hand; the outputs are committed:
//   g++ -std=c++17 -O1 tests/fuzz/extra/make_image_seeds.cc $(pkg-config --cflags --libs OpenImageIO) \
//       -o /tmp/make_image_seeds && /tmp/make_image_seeds tests/data/fixture_scene/images/back.png tests/fuzz/extra/image
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

namespace {

struct Photo {
  int width = 0, height = 0;
  std::vector<float> rgb;  // as stored (sRGB-encoded values in [0, 1])
};

bool WriteFile(const std::string& path, const Photo& photo, const OIIO::ImageSpec& spec, int parts, bool mipmap);

bool Write(const std::string& path, const Photo& photo, const OIIO::ImageSpec& spec, int parts = 1, bool mipmap = false) {
  const bool ok = WriteFile(path, photo, spec, parts, mipmap);
  if (!ok) std::fprintf(stderr, "%s: %s\n", path.c_str(), OIIO::geterror().c_str());
  return ok;
}

bool WriteFile(const std::string& path, const Photo& photo, const OIIO::ImageSpec& spec, int parts, bool mipmap) {
  std::vector<float> pixels(static_cast<size_t>(photo.width) * photo.height * spec.nchannels);
  for (size_t p = 0; p < static_cast<size_t>(photo.width) * photo.height; ++p)
    for (int c = 0; c < spec.nchannels; ++c)
      pixels[p * spec.nchannels + c] = c < 3 ? photo.rgb[p * 3 + (spec.nchannels < 3 ? 1 : c)] : 0.75f;
  auto out = OIIO::ImageOutput::create(path);
  if (!out) return false;
  std::vector<OIIO::ImageSpec> specs(parts, spec);
  if (!(mipmap ? out->open(path, spec, OIIO::ImageOutput::Create) : out->open(path, parts, specs.data()))) {
    std::fprintf(stderr, "%s\n", out->geterror().c_str());
    return false;
  }
  for (int part = 0; part < parts; ++part) {
    if (part > 0 && !out->open(path, spec, OIIO::ImageOutput::AppendSubimage)) return false;
    if (!out->write_image(OIIO::TypeDesc::FLOAT, pixels.data())) return false;
  }
  // Mipmap: every level down to 1x1 (OpenEXR's round-down), each sampling every 2^k-th pixel.
  for (int k = 1; mipmap && (spec.width >> (k - 1) > 1 || spec.height >> (k - 1) > 1); ++k) {
    OIIO::ImageSpec level = spec;
    level.width = level.full_width = std::max(1, spec.width >> k);
    level.height = level.full_height = std::max(1, spec.height >> k);
    std::vector<float> smaller;
    for (int y = 0; y < level.height; ++y)
      for (int x = 0; x < level.width; ++x)
        for (int c = 0; c < spec.nchannels; ++c)
          smaller.push_back(pixels[((static_cast<size_t>(y) << k) * spec.width + (x << k)) * spec.nchannels + c]);
    if (!out->open(path, level, OIIO::ImageOutput::AppendMIPLevel) ||
        !out->write_image(OIIO::TypeDesc::FLOAT, smaller.data())) {
      std::fprintf(stderr, "level %d: %s\n", k, out->geterror().c_str());
      return false;
    }
  }
  return out->close();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s PHOTO.png OUT_FOLDER\n", argv[0]);
    return 2;
  }
  auto in = OIIO::ImageInput::open(argv[1]);
  if (!in) return 1;
  Photo photo;
  photo.width = in->spec().width;
  photo.height = in->spec().height;
  photo.rgb.resize(static_cast<size_t>(photo.width) * photo.height * 3);
  if (!in->read_image(0, 0, 0, 3, OIIO::TypeDesc::FLOAT, photo.rgb.data())) return 1;
  in->close();
  const std::string folder = argv[2];
  const int w = photo.width, h = photo.height;
  using T = OIIO::TypeDesc;
  bool ok = true;
  const auto spec = [&](int channels, T type) { return OIIO::ImageSpec(w, h, channels, type); };

  OIIO::ImageSpec jpeg = spec(3, T::UINT8);
  jpeg.attribute("Compression", "jpeg:85");
  ok &= Write(folder + "/baseline.jpg", photo, jpeg);
  OIIO::ImageSpec progressive = jpeg;
  progressive.attribute("jpeg:progressive", 1);
  ok &= Write(folder + "/progressive.jpg", photo, progressive);
  ok &= Write(folder + "/grey.jpg", photo, spec(1, T::UINT8));
  ok &= Write(folder + "/rgb16.png", photo, spec(3, T::UINT16));
  ok &= Write(folder + "/grey_alpha.png", photo, spec(2, T::UINT8));
  ok &= Write(folder + "/rgba.png", photo, spec(4, T::UINT8));

  OIIO::ImageSpec tiled = spec(3, T::HALF);
  tiled.tile_width = 16;
  tiled.tile_height = 16;
  ok &= Write(folder + "/tiled.exr", photo, tiled);
  OIIO::ImageSpec mipmap = tiled;
  mipmap.attribute("textureformat", "Plain Texture");  // OIIO writes MIP levels only for a texture
  ok &= Write(folder + "/mipmap.exr", photo, mipmap, 1, true);
  OIIO::ImageSpec parts = spec(3, T::HALF);
  ok &= Write(folder + "/two_parts.exr", photo, parts, 2);
  for (const char* codec : {"none", "rle", "zips", "piz", "pxr24", "b44", "b44a", "dwaa", "dwab"}) {
    OIIO::ImageSpec scanline = spec(4, std::string(codec) == "pxr24" ? T::FLOAT : T::HALF);
    scanline.attribute("compression", codec);
    ok &= Write(folder + "/" + codec + ".exr", photo, scanline);
  }
  return ok ? 0 : 1;
}
