#include "io/image_io.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <climits>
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

// OpenEXR 3.1 trusts its header: it allocates an attribute at the size the header declares, parses
// a channel list or a box by its content whatever size is declared (so a wrong size leaves the
// stream inside the next attribute), sizes its decompression buffers from the data window's width,
// and its offset table from the height, all before reading a pixel. Corrupt files of a few hundred
// bytes made it allocate 1.6 GB (found by fuzz_image). So walk the headers first (name NUL, type
// NUL, int32 size, value; an empty name ends a header; a multi-part file has several headers and
// then an empty one) and refuse what the file cannot hold. A header that runs off the end is left
// to OpenEXR, which reports it.
constexpr std::int64_t kMaxExrChunkBytes = 1LL << 28;  // one decoded chunk: 256 MB
constexpr std::int64_t kMaxExrCoordinate = INT32_MAX / 2;  // OpenEXR's own window bound

struct ExrWindow {
  std::int32_t min_x = 0, min_y = 0, max_x = 0, max_y = 0;
  std::int64_t width() const { return std::int64_t{max_x} - min_x + 1; }
  std::int64_t height() const { return std::int64_t{max_y} - min_y + 1; }
};

// What of one part's header decides OpenEXR's allocations.
struct ExrPart {
  bool has_data_window = false;
  ExrWindow data_window;
  int compression = 0;                 // 0 none ... 9 DWAB
  std::int64_t bytes_per_pixel = 0;    // summed over the channel list
  bool tiled = false;
  std::uint32_t tile_width = 0, tile_height = 0;
  std::int64_t chunk_count = -1;       // multi-part files store it; -1: not stored
  bool deep = false;
};

// Scan lines per chunk, by compression (OpenEXR's ImfCompression.h); 256 for an unknown code.
std::int64_t ExrLinesPerChunk(int compression) {
  switch (compression) {
    case 0: case 1: case 2: return 1;     // none, RLE, ZIPS
    case 3: case 5: return 16;            // ZIP, PXR24
    case 4: case 6: case 7: case 8: return 32;  // PIZ, B44, B44A, DWAA
    default: return 256;                  // DWAB
  }
}

// The value size OpenEXR reads for a fixed-size attribute type, or -1 when the size is free.
std::int64_t ExrFixedSize(const std::string& type) {
  static const std::pair<const char*, std::int64_t> kSizes[] = {
      {"box2i", 16}, {"box2f", 16}, {"compression", 1}, {"lineOrder", 1}, {"envmap", 1},
      {"deepImageState", 1}, {"int", 4}, {"float", 4}, {"double", 8}, {"v2i", 8}, {"v2f", 8},
      {"v2d", 16}, {"v3i", 12}, {"v3f", 12}, {"v3d", 24}, {"m33f", 36}, {"m33d", 72},
      {"m44f", 64}, {"m44d", 128}, {"tiledesc", 9}, {"chromaticities", 32}, {"keycode", 28},
      {"timecode", 8}, {"rational", 8}};
  for (const auto& [name, size] : kSizes)
    if (type == name) return size;
  return -1;
}

std::int32_t LittleInt32(const char* bytes) {
  const auto* b = reinterpret_cast<const unsigned char*>(bytes);
  return static_cast<std::int32_t>(b[0] | b[1] << 8 | b[2] << 16 | static_cast<std::uint32_t>(b[3]) << 24);
}

// The checks on one part once its header is read; adds its offset table's entries to `chunks`.
void CheckExrPart(const std::string& path, const ExrPart& part, std::int64_t* chunks) {
  if (!part.has_data_window) return;  // OpenEXR reports a missing data window
  const ExrWindow& w = part.data_window;
  const std::int64_t width = w.width(), height = w.height();
  if (width * height > kMaxPixels)  // width, height >= 1: checked with the window
    throw Error(Format(path, ": image header claims ", width, "x", height, " pixels (EXR data window (", w.min_x, ",",
                       w.min_y, ")-(", w.max_x, ",", w.max_y, ")); at most ", kMaxPixels,
                       " pixels are read (corrupt file?)"));
  // Deep parts: OpenEXR sizes their buffers from the sample counts it reads. Tiled without 'tiles':
  // OpenEXR reports it.
  if (part.deep || (part.tiled && (part.tile_width == 0 || part.tile_height == 0))) return;
  if (part.tiled && (part.tile_width > kMaxPixels || part.tile_height > kMaxPixels))
    throw Error(Format(path, ": cannot read image: EXR tiles are ", part.tile_width, "x", part.tile_height,
                       " pixels (corrupt file?)"));
  // OpenEXR's codecs allocate a whole block of lines however few the image has.
  const std::int64_t chunk_pixels = part.tiled ? std::int64_t{part.tile_width} * part.tile_height
                                               : width * ExrLinesPerChunk(part.compression);
  if (chunk_pixels > kMaxExrChunkBytes || chunk_pixels * part.bytes_per_pixel > kMaxExrChunkBytes)
    throw Error(Format(path, ": cannot read image: EXR ", part.tiled ? "tiles" : "scan line chunks", " of ",
                       chunk_pixels, " pixels x ", part.bytes_per_pixel, " bytes are more than ",
                       kMaxExrChunkBytes, " bytes (corrupt file?)"));
  if (part.chunk_count >= 0) {
    *chunks += part.chunk_count;
  } else if (part.tiled) {  // the full-resolution level: a lower bound for mipmaps and ripmaps
    *chunks += ((width + part.tile_width - 1) / part.tile_width) * ((height + part.tile_height - 1) / part.tile_height);
  } else {
    const std::int64_t lines = ExrLinesPerChunk(part.compression);
    *chunks += (height + lines - 1) / lines;
  }
}

void CheckExrHeader(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  char start[8];
  if (!file.read(start, 8) || std::memcmp(start, "\x76\x2f\x31\x01", 4) != 0) return;
  const unsigned char flags = static_cast<unsigned char>(start[5]);  // version bits 8..15
  const bool single_tiled = (flags & 0x02) != 0, deep_file = (flags & 0x08) != 0, multipart = (flags & 0x10) != 0;
  const std::int64_t file_size = static_cast<std::int64_t>(std::filesystem::file_size(path));
  const auto read_name = [&](std::string& name) {  // false at the end of the file
    name.clear();
    for (char c; file.get(c);) {
      if (c == '\0') return true;
      if (name.size() >= 255) {  // not a name: leave the file to OpenEXR
        file.setstate(std::ios::failbit);
        return false;
      }
      name.push_back(c);
    }
    return false;
  };
  std::string name, type, value;
  std::int64_t chunks = 0;  // the offset tables' entries, 8 bytes each
  for (int headers = 0; headers < 10000; ++headers) {
    ExrPart part;
    part.tiled = !multipart && single_tiled;
    part.deep = !multipart && deep_file;
    bool empty_header = true;
    while (read_name(name) && !name.empty()) {
      empty_header = false;
      char size_bytes[4];
      if (!read_name(type) || !file.read(size_bytes, 4)) return;
      const std::int64_t size = LittleInt32(size_bytes);
      const std::int64_t at = static_cast<std::int64_t>(file.tellg());
      if (size < 0 || at + size > file_size)
        throw Error(Format(path, ": cannot read image: EXR header attribute '", name, "' (", type, ") declares ",
                           size, " bytes, more than the file holds (truncated or corrupt file)"));
      const std::int64_t fixed = ExrFixedSize(type);
      if (fixed >= 0 && size != fixed)
        throw Error(Format(path, ": cannot read image: EXR header attribute '", name, "' (", type, ") declares ",
                           size, " bytes; a ", type, " has ", fixed, " (corrupt file)"));
      value.assign(static_cast<size_t>(size), '\0');
      if (!file.read(value.data(), size)) return;
      if (type == "chlist") {
        // Channels: name NUL, int32 pixel type, 4 bytes, int32 x and y sampling; an empty name
        // ends the list, which must end exactly at the declared size.
        std::int64_t pos = 0, bytes_per_pixel = 0;
        bool terminated = false;
        while (pos < size) {
          const size_t nul = value.find('\0', static_cast<size_t>(pos));
          if (nul == std::string::npos) break;
          if (static_cast<std::int64_t>(nul) == pos) {  // the empty name: end of the list
            pos += 1;
            terminated = true;
            break;
          }
          pos = static_cast<std::int64_t>(nul) + 1 + 16;
          if (pos <= size) bytes_per_pixel += LittleInt32(value.data() + nul + 1) == 1 ? 2 : 4;  // half : uint, float
        }
        if (!terminated || pos != size)
          throw Error(Format(path, ": cannot read image: EXR channel list '", name, "' does not match its declared ",
                             size, " bytes (corrupt file)"));
        part.bytes_per_pixel = bytes_per_pixel;
      } else if (type == "box2i" && (name == "dataWindow" || name == "displayWindow")) {
        const ExrWindow window{LittleInt32(&value[0]), LittleInt32(&value[4]), LittleInt32(&value[8]),
                               LittleInt32(&value[12])};
        const auto out_of_range = [](std::int32_t v) { return v <= -kMaxExrCoordinate || v >= kMaxExrCoordinate; };
        if (window.min_x > window.max_x || window.min_y > window.max_y || out_of_range(window.min_x) ||
            out_of_range(window.min_y) || out_of_range(window.max_x) || out_of_range(window.max_y))
          throw Error(Format(path, ": cannot read image: EXR ", name, " (", window.min_x, ",", window.min_y, ")-(",
                             window.max_x, ",", window.max_y, ") is not a window (min must be <= max, within +-",
                             kMaxExrCoordinate, "; corrupt file)"));
        if (name == "dataWindow") {
          part.has_data_window = true;
          part.data_window = window;
        }
      } else if (type == "compression") {
        part.compression = static_cast<unsigned char>(value[0]);
      } else if (type == "tiledesc" && name == "tiles") {
        part.tile_width = static_cast<std::uint32_t>(LittleInt32(&value[0]));
        part.tile_height = static_cast<std::uint32_t>(LittleInt32(&value[4]));
        if (part.tile_width == 0 || part.tile_height == 0)
          throw Error(Format(path, ": cannot read image: EXR tiles are ", part.tile_width, "x", part.tile_height,
                             " pixels (corrupt file)"));
      } else if (type == "int" && name == "chunkCount") {
        part.chunk_count = LittleInt32(&value[0]);
        if (part.chunk_count < 0)
          throw Error(Format(path, ": cannot read image: EXR chunkCount is ", part.chunk_count, " (corrupt file)"));
      } else if (type == "string" && name == "type") {
        part.tiled = value == "tiledimage";
        part.deep = value.rfind("deep", 0) == 0;
      } else if (type == "preview" && size >= 8) {
        // OpenEXR allocates width x height x 4 bytes for a preview, whatever size is declared.
        const std::int64_t pixels = std::int64_t{static_cast<std::uint32_t>(LittleInt32(&value[0]))} *
                                    static_cast<std::uint32_t>(LittleInt32(&value[4]));
        if (8 + 4 * pixels != size)
          throw Error(Format(path, ": cannot read image: EXR preview image does not match its declared ", size,
                             " bytes (corrupt file)"));
      }
    }
    if (!empty_header) CheckExrPart(path, part, &chunks);
    if (!file || !multipart || empty_header) break;
  }
  if (!file) return;
  const std::int64_t after_headers = static_cast<std::int64_t>(file.tellg());
  if (chunks > (file_size - after_headers) / 8)
    throw Error(Format(path, ": cannot read image: EXR offset table needs ", chunks, " entries (", chunks * 8,
                       " bytes) but the file has ", file_size - after_headers,
                       " bytes after its header (truncated or corrupt file)"));
}

std::unique_ptr<OIIO::ImageInput> Open(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw Error(Format(path, ": image file not found"));
  CheckExrHeader(path);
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

void WriteImage(const std::string& path, const Image& image, const std::vector<std::string>& channel_names,
                bool half, ExrCompression compression) {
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
    spec.attribute("compression", compression == ExrCompression::kZipS ? "zips" : "zip");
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
