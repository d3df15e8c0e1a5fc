#include "pipeline/evaluate.h"

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/metrics.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "io/image_io.h"

namespace sunshift {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kPendingProxyOnly = "pending (lighting stage, issue 4)";
constexpr const char* kPendingGtLayers = "pending (relighting stage, issue 6)";
constexpr const char* kMissing = "missing";

struct GtLayers {
  Image reflectance, sun_shading, sky_shading, indirect_shading;
  Image visibility;  // 1 channel
  Mask sky;          // 1 = sky pixel
};

Image ReadRgb(const std::string& path, int w, int h) {
  LoadedImage image = ReadImageRgb(path, ColorSpace::kLinear, w, h);
  return std::move(image.rgb);
}

Image ReadFirstChannel(const std::string& path, int w, int h) {
  const Image all = ReadImageChannels(path);
  if (all.width() != w || all.height() != h)
    throw Error(Format(path, ": image is ", all.width(), "x", all.height(), ", expected ", w, "x", h));
  Image out(w, h, 1);
  for (size_t i = 0; i < out.pixel_count(); ++i) out.values()[i] = all.values()[i * all.channels()];
  return out;
}

GtLayers ReadGt(const fs::path& dir, int w, int h) {
  GtLayers gt;
  gt.reflectance = ReadRgb((dir / "reflectance.exr").string(), w, h);
  gt.sun_shading = ReadRgb((dir / "sun_shading.exr").string(), w, h);
  gt.sky_shading = ReadRgb((dir / "sky_shading.exr").string(), w, h);
  gt.indirect_shading = ReadRgb((dir / "indirect_shading.exr").string(), w, h);
  gt.visibility = ReadFirstChannel((dir / "visibility.exr").string(), w, h);
  gt.sky.Resize(w, h, 1, 0);
  const fs::path sky_path = dir / "sky_mask.exr";
  if (fs::exists(sky_path)) {
    const Image sky = ReadFirstChannel(sky_path.string(), w, h);
    for (size_t i = 0; i < sky.pixel_count(); ++i) gt.sky.values()[i] = sky.values()[i] > 0.5f;
  }
  return gt;
}

// S = v·S_sun + S_sky + S_ind (DESIGN.md image model).
Image TotalShading(const Image& visibility, const Image& sun, const Image& sky, const Image& indirect) {
  Image total(sun.width(), sun.height(), 3);
  for (size_t p = 0; p < total.pixel_count(); ++p)
    for (int c = 0; c < 3; ++c)
      total.values()[p * 3 + c] = visibility.values()[p] * sun.values()[p * 3 + c] +
                                  sky.values()[p * 3 + c] + indirect.values()[p * 3 + c];
  return total;
}

Mask ShadowMask(const Image& visibility) {
  Mask shadow(visibility.width(), visibility.height(), 1, 0);
  for (size_t i = 0; i < shadow.pixel_count(); ++i) shadow.values()[i] = visibility.values()[i] < 0.5f;
  return shadow;  // DESIGN.md: shadow = v_sun < 0.5
}

// Layers written by decompose: out/layers/<name>.exr with named channels.
struct EstimatedLayers {
  Image reflectance, shading, visibility;
};

std::optional<EstimatedLayers> ReadEstimate(const fs::path& path, int w, int h) {
  if (!fs::exists(path)) return std::nullopt;
  std::vector<std::string> names;
  const Image all = ReadImageChannels(path.string(), &names);
  if (all.width() != w || all.height() != h)
    throw Error(Format(path.string(), ": layers are ", all.width(), "x", all.height(), ", expected ", w, "x", h));
  auto channel = [&](const std::string& name) {
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end()) throw Error(Format(path.string(), ": missing channel '", name, "'"));
    return static_cast<int>(it - names.begin());
  };
  auto extract = [&](const std::string& layer, int channels) {
    Image out(w, h, channels);
    static const char* kRgb[] = {"R", "G", "B"};
    for (int c = 0; c < channels; ++c) {
      const int source = channel(channels == 1 ? layer + ".V" : layer + "." + kRgb[c]);
      for (size_t p = 0; p < out.pixel_count(); ++p)
        out.values()[p * channels + c] = all.values()[p * all.channels() + source];
    }
    return out;
  };
  EstimatedLayers e;
  e.reflectance = extract("reflectance", 3);
  e.visibility = extract("visibility", 1);
  e.shading = TotalShading(e.visibility, extract("sun_shading", 3), extract("sky_shading", 3),
                           extract("indirect_shading", 3));
  return e;
}

json Figure(const json& sunshift_value, double identity, bool has_gt_layers_bound = false) {
  json f = {{"sunshift", sunshift_value}, {"identity", identity}, {"proxy_only", kPendingProxyOnly}};
  if (has_gt_layers_bound) f["gt_layers"] = kPendingGtLayers;
  return f;
}

// Mean over views of every numeric leaf; a leaf that is a string in any view stays that string.
json Summarise(const std::vector<json>& views) {
  json summary = json::object();
  std::function<void(const json&, json&, int)> add = [&](const json& v, json& acc, int depth) {
    for (auto it = v.begin(); it != v.end(); ++it) {
      if (depth == 0 && (it.key() == "name" || it.key() == "valid_pixels")) continue;
      if (it->is_object()) {
        add(*it, acc[it.key()], depth + 1);
      } else if (it->is_number()) {
        json& slot = acc[it.key()];
        if (slot.is_null()) slot = {{"sum", 0.0}, {"n", 0}};
        if (slot.is_object()) {
          slot["sum"] = slot["sum"].get<double>() + it->get<double>();
          slot["n"] = slot["n"].get<int>() + 1;
        }
      } else {
        acc[it.key()] = *it;
      }
    }
  };
  for (const json& v : views) add(v, summary, 0);
  std::function<void(json&)> finish = [&](json& node) {
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (it->is_object() && it->contains("sum") && it->contains("n") && it->size() == 2) {
        const int n = (*it)["n"].get<int>();
        *it = n > 0 ? json((*it)["sum"].get<double>() / n) : json(nullptr);
      } else if (it->is_object()) {
        finish(*it);
      }
    }
  };
  finish(summary);
  return summary;
}

std::map<std::string, fs::path> RelitTags(const fs::path& gt_dir) {
  std::map<std::string, fs::path> tags;  // sorted: deterministic report order
  const fs::path relit = gt_dir / "relit";
  std::error_code ec;
  if (!fs::is_directory(relit, ec)) return tags;
  for (const auto& entry : fs::directory_iterator(relit))
    if (entry.is_directory() && fs::exists(entry.path() / "sun.json"))
      tags[entry.path().filename().string()] = entry.path();
  return tags;
}

std::optional<Eigen::Vector3d> ReadColor(const fs::path& path, const std::vector<std::string>& keys) {
  std::ifstream file(path);
  if (!file) return std::nullopt;
  json doc;
  try {
    doc = json::parse(file);
  } catch (const json::parse_error& e) {
    throw Error(Format(path.string(), ": invalid JSON: ", e.what()));
  }
  const json* node = &doc;
  for (const std::string& key : keys) {
    if (!node->is_object() || !node->contains(key)) return std::nullopt;
    node = &(*node)[key];
  }
  if (!node->is_array() || node->size() != 3)
    throw Error(Format(path.string(), ": '", keys.back(), "' must be an array of 3 numbers"));
  return Eigen::Vector3d((*node)[0].get<double>(), (*node)[1].get<double>(), (*node)[2].get<double>());
}

}  // namespace

json Evaluate(const Scene& scene, const EvaluateOptions& options, const Progress& progress) {
  if (!scene.gt_path) throw Error(Format(scene.root, ": scene.json has no 'gt' folder: nothing to evaluate against"));
  const fs::path gt_dir(*scene.gt_path), out_dir(options.out_dir);
  std::error_code ec;
  if (!fs::is_directory(gt_dir, ec)) throw Error(Format(gt_dir.string(), ": ground-truth folder not found"));
  if (!fs::is_directory(out_dir, ec)) throw Error(Format(out_dir.string(), ": output folder not found"));
  const std::map<std::string, fs::path> tags = RelitTags(gt_dir);
  const RayTracer tracer(scene.proxy);

  std::vector<json> views;
  for (size_t i = 0; i < scene.views.size(); ++i) {
    const View& view = scene.views[i];
    progress.Report("eval", static_cast<double>(i) / scene.views.size());
    const int w = view.camera.width(), h = view.camera.height();
    if (view.image.rgb.empty()) throw InternalError("Evaluate needs the scene's images loaded");
    const GtLayers gt = ReadGt(gt_dir / view.name, w, h);
    const ViewMaps maps = RenderViewMaps(tracer, view.camera);

    // Valid pixels: the proxy covers them, they are not sky, the input is not clipped there.
    Mask valid(w, h, 1, 0);
    size_t valid_count = 0;
    for (size_t p = 0; p < valid.pixel_count(); ++p) {
      valid.values()[p] = maps.triangle_id.values()[p] >= 0 && !gt.sky.values()[p] && view.image.valid.values()[p];
      valid_count += valid.values()[p];
    }
    const Image gt_shading = TotalShading(gt.visibility, gt.sun_shading, gt.sky_shading, gt.indirect_shading);
    const Mask gt_shadow = ShadowMask(gt.visibility);
    const Image flat(w, h, 3, 1.0f);
    const Mask no_shadow(w, h, 1, 0);

    const std::optional<EstimatedLayers> estimate = ReadEstimate(out_dir / "layers" / (view.name + ".exr"), w, h);
    auto method = [&](auto score) -> json { return estimate ? json(score(*estimate)) : json(kMissing); };

    const MaskScores identity_shadow = ScoreMasks(no_shadow, gt_shadow, valid);
    std::optional<MaskScores> shadow;
    if (estimate) shadow = ScoreMasks(ShadowMask(estimate->visibility), gt_shadow, valid);
    auto shadow_figure = [&](double MaskScores::*field) {
      return Figure(shadow ? json((*shadow).*field) : json(kMissing), identity_shadow.*field);
    };

    json v;
    v["name"] = view.name;
    v["valid_pixels"] = valid_count;
    v["reflectance"]["lmse"] = Figure(method([&](const EstimatedLayers& e) { return Lmse(e.reflectance, gt.reflectance, valid); }),
                                      Lmse(view.image.rgb, gt.reflectance, valid));
    v["reflectance"]["si_mse"] = Figure(method([&](const EstimatedLayers& e) { return ScaleInvariantMse(e.reflectance, gt.reflectance, valid); }),
                                        ScaleInvariantMse(view.image.rgb, gt.reflectance, valid));
    v["shading"]["lmse"] = Figure(method([&](const EstimatedLayers& e) { return Lmse(e.shading, gt_shading, valid); }),
                                  Lmse(flat, gt_shading, valid));
    v["shading"]["si_mse"] = Figure(method([&](const EstimatedLayers& e) { return ScaleInvariantMse(e.shading, gt_shading, valid); }),
                                    ScaleInvariantMse(flat, gt_shading, valid));
    v["shadow"]["precision"] = shadow_figure(&MaskScores::precision);
    v["shadow"]["recall"] = shadow_figure(&MaskScores::recall);
    v["shadow"]["f1"] = shadow_figure(&MaskScores::f1);
    v["shadow"]["iou"] = shadow_figure(&MaskScores::iou);
    v["shadow"]["gt_shadow_fraction"] = valid_count ? static_cast<double>(identity_shadow.false_negative) / valid_count : 0.0;

    for (const auto& [tag, dir] : tags) {
      const Image truth = ReadRgb((dir / (view.name + ".exr")).string(), w, h);
      const fs::path relit_path = out_dir / "relit" / tag / (view.name + ".exr");
      std::optional<Image> relit;
      if (fs::exists(relit_path)) relit = ReadRgb(relit_path.string(), w, h);
      for (const bool srgb : {false, true})
        v["relit"][tag][srgb ? "psnr_srgb" : "psnr_linear"] =
            Figure(relit ? json(Psnr(*relit, truth, valid, srgb)) : json(kMissing),
                   Psnr(view.image.rgb, truth, valid, srgb), true);
    }
    views.push_back(std::move(v));
  }
  progress.Report("eval", 1.0);

  json report;
  report["format"] = "sunshift-eval/1";
  report["scene"] = scene.root;
  report["out"] = options.out_dir;
  report["valid_pixels"] = "proxy-covered, non-sky, unclipped input";
  report["relit_tags"] = json::array();
  for (const auto& [tag, dir] : tags) report["relit_tags"].push_back(tag);
  const std::optional<Eigen::Vector3d> gt_color = ReadColor(gt_dir / "lighting.json", {"sun_color"});
  const std::optional<Eigen::Vector3d> color = ReadColor(out_dir / "lighting.json", {"sun", "color"});
  if (gt_color) {
    json& sun = report["sun_color"];
    sun["gt"] = {gt_color->x(), gt_color->y(), gt_color->z()};
    if (color) {
      const ColorError error = CompareColors(*color, *gt_color);
      sun["relative_error"] = {{"sunshift", error.relative}, {"proxy_only", kPendingProxyOnly}};
      sun["angle_deg"] = {{"sunshift", error.angle_deg}, {"proxy_only", kPendingProxyOnly}};
    } else {
      sun["relative_error"] = {{"sunshift", kMissing}, {"proxy_only", kPendingProxyOnly}};
      sun["angle_deg"] = {{"sunshift", kMissing}, {"proxy_only", kPendingProxyOnly}};
    }
  }
  report["summary"] = Summarise(views);
  report["views"] = views;
  return report;
}

std::string FormatEvaluationTable(const json& report) {
  std::ostringstream out;
  const std::vector<std::string> methods = {"sunshift", "identity", "proxy_only", "gt_layers"};
  out << std::left << std::setw(34) << "figure (mean over views)";
  for (const std::string& m : methods) out << std::setw(12) << m;
  out << "\n";
  auto cell = [](const json& figure, const std::string& m) -> std::string {
    if (!figure.contains(m)) return "-";
    const json& value = figure[m];
    if (value.is_number()) {
      std::ostringstream s;
      s << std::fixed << std::setprecision(4) << value.get<double>();
      return s.str();
    }
    const std::string text = value.is_string() ? value.get<std::string>() : "-";
    return text.rfind("pending", 0) == 0 ? "pending" : text;
  };
  std::function<void(const json&, const std::string&)> walk = [&](const json& node, const std::string& prefix) {
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (!it->is_object()) continue;
      const std::string name = prefix.empty() ? it.key() : prefix + " " + it.key();
      if (it->contains("identity")) {
        out << std::left << std::setw(34) << name;
        for (const std::string& m : methods) out << std::setw(12) << cell(*it, m);
        out << "\n";
      } else {
        walk(*it, name);
      }
    }
  };
  walk(report.at("summary"), "");
  if (report.contains("sun_color"))
    for (const char* key : {"relative_error", "angle_deg"}) {
      out << std::left << std::setw(34) << (std::string("sun colour ") + key);
      for (const std::string& m : methods) out << std::setw(12) << cell(report["sun_color"][key], m);
      out << "\n";
    }
  return out.str();
}

}  // namespace sunshift
