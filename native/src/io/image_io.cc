#include "io/image_io.h"

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>

#include "core/color.h"
#include "core/error.h"
#include "io/atomic_file.h"

namespace sunshift {
namespace {

// Refuse absurd headers before allocating: a corrupt or hostile file claiming 100000 x 100000
// pixels must give an error, not a 120 GB allocation.
constexpr long long kMaxPixels = 1LL << 28;  // 268 Mpixel
constexpr int kMaxChannels = 64;

// OIIO joins the messages of the codec libraries with newlines; the CLI promises a one-line reason.
std::string OneLine(std::string message) {
  while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
  for (size_t at = message.find('\n'); at != std::string::npos; at = message.find('\n', at))
    message.replace(at, 1, "; ");
  return message;
}

// OpenEXR allocates every header attribute at the size the header declares before reading it: a
// corrupt 2 KB file declaring a 1.6 GB attribute costs 1.6 GB (found by fuzz_image). Walk the
// attribute list (name NUL, type NUL, int32 size, value; an empty name ends a header; multi-part
// files have several headers and an empty one) and refuse a size the file cannot hold. A header
// that runs off the end is left to OpenEXR, which reports it.
void CheckExrAttributeSizes(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  char start[8];
  if (!file.read(start, 8) || std::memcmp(start, "\x76\x2f\x31\x01", 4) != 0) return;
  const bool multipart = (static_cast<unsigned char>(start[5]) & 0x10) != 0;  // version bit 12
  const std::uintmax_t file_size = std::filesystem::file_size(path);
  const auto read_name = [&](std::string& name) {  // false at the end of the file
    name.clear();
    for (char c; file.get(c);) {
      if (c == '\0') return true;
      if (name.size() >= 255) return false;  // not a name: leave it to OpenEXR
      name.push_back(c);
    }
    return false;
  };
  std::string name, type;
  for (int headers = 0; headers < 10000; ++headers) {
    bool empty_header = true;
    while (read_name(name) && !name.empty()) {
      empty_header = false;
      unsigned char size_bytes[4];
      if (!read_name(type) || !file.read(reinterpret_cast<char*>(size_bytes), 4)) return;
      const std::int64_t size = static_cast<std::int32_t>(size_bytes[0] | size_bytes[1] << 8 |
                                                          size_bytes[2] << 16 |
                                                          static_cast<std::uint32_t>(size_bytes[3]) << 24);
      const std::int64_t at = static_cast<std::int64_t>(file.tellg());
      if (size < 0 || at + size > static_cast<std::int64_t>(file_size))
        throw Error(Format(path, ": cannot read image: EXR header attribute '", name, "' (", type, ") declares ",
                           size, " bytes, more than the file holds (truncated or corrupt file)"));
      if (type == "chlist") {
        // OpenEXR parses a channel list by its content (names, each + 16 bytes, up to an empty
        // name), not by the declared size: a list that ends elsewhere than the size says leaves
        // its stream inside, or past, the next attribute (fuzz: a 1.6 GB allocation).
        std::string list(static_cast<size_t>(size), '\0');
        if (!file.read(list.data(), size)) return;
        std::int64_t pos = 0;
        bool terminated = false;
        while (pos < size) {
          const size_t nul = list.find('\0', static_cast<size_t>(pos));
          if (nul == std::string::npos) break;
          if (static_cast<std::int64_t>(nul) == pos) {  // the empty name: end of the list
            pos += 1;
            terminated = true;
            break;
          }
          pos = static_cast<std::int64_t>(nul) + 1 + 16;
        }
        if (!terminated || pos != size)
          throw Error(Format(path, ": cannot read image: EXR channel list '", name, "' does not match its declared ",
                             size, " bytes (corrupt file)"));
        continue;
      }
      file.seekg(size, std::ios::cur);
    }
    if (!file || !multipart || empty_header) return;
  }
}

std::unique_ptr<OIIO::ImageInput> Open(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw Error(Format(path, ": image file not found"));
  CheckExrAttributeSizes(path);
  auto input = OIIO::ImageInput::open(path);
  if (!input) throw Error(Format(path, ": cannot read image: ", OneLine(OIIO::geterror())));
  const OIIO::ImageSpec& spec = input->spec();
  if (spec.width <= 0 || spec.height <= 0 || spec.nchannels <= 0 || spec.nchannels > kMaxChannels ||
      static_cast<long long>(spec.width) * spec.height > kMaxPixels)
    throw Error(Format(path, ": image header claims ", spec.width, "x", spec.height, " pixels x ",
                       spec.nchannels, " channels; at most ", kMaxPixels, " pixels and ", kMaxChannels,
                       " channels are read (corrupt file?)"));
  return input;
}

Image ReadPixels(OIIO::ImageInput& input, const std::string& path) {
  const OIIO::ImageSpec& spec = input.spec();
  Image image(spec.width, spec.height, spec.nchannels);
  if (!input.read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, image.data()))
    throw Error(Format(path, ": cannot decode image: ", OneLine(input.geterror())));
  // libjpeg only warns about a truncated or corrupt stream and fills the rest with grey; OIIO
  // records the warning but read_image still succeeds (and has_error() says no in OIIO 2.4).
  const std::string warning = input.geterror();
  if (!warning.empty()) throw Error(Format(path, ": cannot decode image: ", OneLine(warning)));
  return image;
}

bool IsFloatFormat(const OIIO::TypeDesc& format) {
  return format.basetype == OIIO::TypeDesc::HALF || format.basetype == OIIO::TypeDesc::FLOAT ||
         format.basetype == OIIO::TypeDesc::DOUBLE;
}

}  // namespace

ImageHeader ReadImageHeader(const std::string& path) {
  auto input = Open(path);
  const OIIO::ImageSpec& spec = input->spec();
  ImageHeader header;
  header.width = spec.width;
  header.height = spec.height;
  header.channels = spec.nchannels;
  header.is_float = IsFloatFormat(spec.format);
  header.channel_names = spec.channelnames;
  return header;
}

LoadedImage ReadImageRgb(const std::string& path, ColorSpace integer_space, int expected_width,
                         int expected_height) {
  auto input = Open(path);
  const OIIO::ImageSpec& spec = input->spec();
  if (expected_width > 0 && expected_height > 0 &&
      (spec.width != expected_width || spec.height != expected_height))
    throw Error(Format(path, ": image is ", spec.width, "x", spec.height, " but its camera is ",
                       expected_width, "x", expected_height));
  const bool is_float = IsFloatFormat(spec.format);
  const Image raw = ReadPixels(*input, path);
  input->close();

  // Colour channels: R, G, B if present, else the first one replicated (grey, grey + alpha).
  const int source_channels = spec.nchannels >= 3 ? 3 : 1;
  LoadedImage out;
  out.rgb.Resize(spec.width, spec.height, 3);
  out.valid.Resize(spec.width, spec.height, 1, 1);
  for (int y = 0; y < spec.height; ++y)
    for (int x = 0; x < spec.width; ++x) {
      const float* p = raw.pixel(x, y);
      bool clipped = false, invalid = false;
      float rgb[3];
      for (int c = 0; c < 3; ++c) {
        float v = p[source_channels == 3 ? c : 0];
        if (!is_float) {
          // OIIO maps the integer range to [0, 1]: 1 is the format's maximum, i.e. clipped.
          clipped = clipped || v >= 1.0f;
          if (integer_space == ColorSpace::kSrgb) v = SrgbToLinear(v);
        }
        if (!std::isfinite(v) || v < 0.0f) {
          invalid = true;
          v = 0.0f;
        }
        rgb[c] = v;
      }
      for (int c = 0; c < 3; ++c) out.rgb.at(x, y, c) = rgb[c];
      if (clipped || invalid) out.valid.at(x, y) = 0;
      out.clipped += clipped ? 1 : 0;
      out.invalid += invalid ? 1 : 0;
    }
  return out;
}

Image ReadImageChannels(const std::string& path, std::vector<std::string>* channel_names) {
  auto input = Open(path);
  if (channel_names) *channel_names = input->spec().channelnames;
  Image image = ReadPixels(*input, path);
  input->close();
  return image;
}

void WriteImage(const std::string& path, const Image& image,
                const std::vector<std::string>& channel_names, bool half) {
  if (image.empty()) throw Error(Format(path, ": refusing to write an empty image"));
  if (!channel_names.empty() && static_cast<int>(channel_names.size()) != image.channels())
    throw InternalError(Format(path, ": ", channel_names.size(), " channel names for ",
                               image.channels(), " channels"));
  WriteAtomically(path, [&](const std::string& temporary) {
    auto output = OIIO::ImageOutput::create(temporary);
    if (!output) throw Error(Format(path, ": no image writer for this extension: ", OneLine(OIIO::geterror())));
    OIIO::ImageSpec spec(image.width(), image.height(), image.channels(),
                         half ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT);
    if (!channel_names.empty()) spec.channelnames = channel_names;
    spec.attribute("compression", "zip");
    // Same input, same bytes: OIIO would otherwise stamp the current time into the header (capDate).
    spec.attribute("DateTime", "");
    if (!output->open(temporary, spec))
      throw Error(Format(path, ": cannot open for writing: ", OneLine(output->geterror())));
    if (!output->write_image(OIIO::TypeDesc::FLOAT, image.data()) || !output->close())
      throw Error(Format(path, ": write failed: ", OneLine(output->geterror())));
  });
}

void WritePreviewPng(const std::string& path, const Image& linear_rgb) {
  if (linear_rgb.channels() != 3) throw InternalError("preview needs an RGB image");
  std::vector<uint8_t> bytes(linear_rgb.values().size());
  for (size_t i = 0; i < bytes.size(); ++i)
    bytes[i] = static_cast<uint8_t>(std::lround(LinearToSrgb(linear_rgb.values()[i]) * 255.0f));
  WriteAtomically(path, [&](const std::string& temporary) {
    auto output = OIIO::ImageOutput::create(temporary);
    if (!output) throw Error(Format(path, ": no PNG writer: ", OneLine(OIIO::geterror())));
    OIIO::ImageSpec spec(linear_rgb.width(), linear_rgb.height(), 3, OIIO::TypeDesc::UINT8);
    if (!output->open(temporary, spec) || !output->write_image(OIIO::TypeDesc::UINT8, bytes.data()) ||
        !output->close())
      throw Error(Format(path, ": write failed: ", OneLine(output->geterror())));
  });
}

}  // namespace sunshift
