// sunshift._native: the pipeline on numpy arrays, for the Blender add-on and Python scripts.
// Long calls release the GIL; a progress callable (stage: str, fraction: float) -> bool | None may
// return False to cancel, which raises sunshift._native.Cancelled.
#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <filesystem>

#include "core/error.h"
#include "core/image.h"
#include "core/progress.h"
#include "geometry/camera.h"
#include "geometry/mesh.h"
#include "geometry/normal_filter.h"
#include "geometry/proxy_refine.h"
#include "geometry/raytracer.h"
#include "geometry/view_maps.h"
#include "io/image_io.h"
#include "io/mesh_io.h"
#include "io/scene.h"
#include "lighting/solar_position.h"
#include "pipeline/decompose.h"
#include "pipeline/evaluate.h"
#include "pipeline/relight.h"
#include "pipeline/info.h"

namespace py = pybind11;
using namespace sunshift;

namespace {

using Points2d = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;
using Points3d = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

// A Python progress callable usable from C++ without the GIL held: the call and the final
// reference drop both take the GIL.
Progress ProgressFrom(const py::object& callback) {
  if (callback.is_none()) return Progress();
  auto holder = std::shared_ptr<py::object>(new py::object(callback), [](py::object* o) {
    py::gil_scoped_acquire gil;
    delete o;
  });
  return Progress([holder](const std::string& stage, double fraction) {
    py::gil_scoped_acquire gil;
    const py::object result = (*holder)(stage, fraction);
    return result.is_none() || result.cast<bool>();
  });
}

// Image (H, W, C) -> numpy; `squeeze` drops a single channel to (H, W).
template <typename T>
py::array_t<T> ToNumpy(const ImageT<T>& image, bool squeeze = false) {
  std::vector<py::ssize_t> shape = {image.height(), image.width()};
  if (!(squeeze && image.channels() == 1)) shape.push_back(image.channels());
  py::array_t<T> out(shape);
  std::copy(image.values().begin(), image.values().end(), out.mutable_data());
  return out;
}

// The same without a copy: numpy takes over the image's buffer (a 1-MP relight returns 16 MB
// per call; the copy cost a quarter of the recombination, measured).
template <typename T>
py::array_t<T> ToNumpy(ImageT<T>&& image, bool squeeze = false) {
  std::vector<py::ssize_t> shape = {image.height(), image.width()};
  if (!(squeeze && image.channels() == 1)) shape.push_back(image.channels());
  auto* owned = new ImageT<T>(std::move(image));
  py::capsule free(owned, [](void* p) { delete static_cast<ImageT<T>*>(p); });
  return py::array_t<T>(shape, owned->data(), free);
}

Image FromNumpy(const py::array_t<float, py::array::c_style | py::array::forcecast>& array) {
  if (array.ndim() != 2 && array.ndim() != 3)
    throw Error(Format("expected an array of shape (H, W) or (H, W, C), got ", array.ndim(), " dimensions"));
  const int h = static_cast<int>(array.shape(0)), w = static_cast<int>(array.shape(1));
  const int c = array.ndim() == 3 ? static_cast<int>(array.shape(2)) : 1;
  Image image(w, h, c);
  std::copy(array.data(), array.data() + array.size(), image.data());
  return image;
}

py::array_t<bool> ToBool(const std::vector<uint8_t>& flags) {
  py::array_t<bool> out(static_cast<py::ssize_t>(flags.size()));
  for (size_t i = 0; i < flags.size(); ++i) out.mutable_data()[i] = flags[i] != 0;
  return out;
}

ColorSpace ParseColorSpace(const std::string& name) {
  if (name == "srgb") return ColorSpace::kSrgb;
  if (name == "linear") return ColorSpace::kLinear;
  throw Error(Format("color_space must be 'srgb' or 'linear', got '", name, "'"));
}

Camera MakeCamera(const std::string& model, int width, int height, const std::vector<double>& params,
                  const Eigen::Vector4d& qvec, const Eigen::Vector3d& tvec) {
  return Camera(CameraModelFromName(model), width, height, params,
                Eigen::Quaterniond(qvec[0], qvec[1], qvec[2], qvec[3]), tvec);
}

RayBatch MakeBatch(const Points3f& origins, const Points3f& directions, float t_near, float t_far) {
  RayBatch rays;
  rays.origins = origins;
  rays.directions = directions;
  rays.t_near = t_near;
  rays.t_far = t_far;
  return rays;
}

SunRadiance SunRadianceFromName(const std::string& name) {
  if (name == "atmosphere") return SunRadiance::kAtmosphere;
  if (name == "fixed") return SunRadiance::kFixed;
  throw Error(Format("sun_radiance must be 'atmosphere' or 'fixed', not '", name, "'"));
}

// One relight with the GIL released: the Relighter methods' shared call.
RelightResult RelightWithoutGil(const ViewRelighter& r, const Eigen::Vector3d& sun, const std::string& radiance) {
  const SunRadiance model = SunRadianceFromName(radiance);
  py::gil_scoped_release release;
  return r.Relight(sun, model);
}

// max(0, n·ω') of pixel p with the normals Relight uses; 0 where the proxy does not cover.
float SunCosineAt(const RelightViewInputs& in, const Eigen::Vector3f& omega, size_t p) {
  if (!in.covered.values()[p]) return 0.0f;
  return std::max(0.0f, Eigen::Map<const Eigen::Vector3f>(in.normal_world.values().data() + 3 * p).dot(omega));
}

Eigen::Vector3f UnitSunOrThrow(const Eigen::Vector3d& sun) {
  if (!sun.allFinite() || sun.norm() <= 0.0) throw Error("sun_direction must be a finite non-zero vector");
  return sun.normalized().cast<float>();
}

// One row of an (H, W, 1 or 3) image as Blender's Image.pixels has it: RGBA, alpha 1 (a single
// channel goes to R, G and B).
void BlenderRow(const float* src, int channels, size_t width, float* dst) {
  for (size_t x = 0; x < width; ++x) {
    for (int c = 0; c < 3; ++c) dst[4 * x + c] = src[x * channels + (channels == 3 ? c : 0)];
    dst[4 * x + 3] = 1.0f;
  }
}

py::dict MeshStatsDict(const Mesh& mesh) {
  const MeshStats s = ComputeMeshStats(mesh);
  py::dict d;
  d["vertices"] = s.vertices;
  d["triangles"] = s.triangles;
  d["degenerate_triangles"] = s.degenerate_triangles;
  d["unreferenced_vertices"] = s.unreferenced_vertices;
  d["surface_area_m2"] = s.surface_area;
  d["bbox_min"] = s.bbox_min;
  d["bbox_max"] = s.bbox_max;
  return d;
}

}  // namespace

PYBIND11_MODULE(_native, m) {
  m.doc() = "Sunshift native core: scenes, cameras, proxy ray casting, images.";
  m.attr("__version__") = SUNSHIFT_VERSION;
  py::register_exception<Cancelled>(m, "Cancelled", PyExc_RuntimeError);

  // --- cameras -------------------------------------------------------------------------------
  py::class_<Camera>(m, "Camera", "COLMAP camera: x_cam = R(qvec) x_world + tvec; +z forward, y down.")
      .def(py::init(&MakeCamera), py::arg("model"), py::arg("width"), py::arg("height"),
           py::arg("params"), py::arg("qvec") = Eigen::Vector4d(1, 0, 0, 0),
           py::arg("tvec") = Eigen::Vector3d::Zero())
      .def_property_readonly("model", [](const Camera& c) { return CameraModelName(c.model()); })
      .def_property_readonly("width", &Camera::width)
      .def_property_readonly("height", &Camera::height)
      .def_property_readonly("params", &Camera::params)
      .def_property_readonly("qvec", [](const Camera& c) {
        const Eigen::Quaterniond q = c.camera_from_world_quaternion();
        return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
      })
      .def_property_readonly("tvec", &Camera::camera_from_world_translation)
      .def_property_readonly("rotation", &Camera::camera_from_world_rotation)
      .def_property_readonly("center", &Camera::center_world)
      .def("project", [](const Camera& c, const Points3d& points) {
             Points2d pixels = Points2d::Zero(points.rows(), 2);
             std::vector<uint8_t> valid(points.rows(), 0);
             for (Eigen::Index i = 0; i < points.rows(); ++i)
               if (const auto p = c.ImageFromWorld(points.row(i).transpose())) {
                 pixels.row(i) = p->transpose();
                 valid[i] = 1;
               }
             return py::make_tuple(pixels, ToBool(valid));
           }, py::arg("points_world"), "(N,3) world points -> ((N,2) pixels, (N,) in-front flags)")
      .def("unproject", [](const Camera& c, const Points2d& pixels) {
             Points3d rays = Points3d::Zero(pixels.rows(), 3);
             std::vector<uint8_t> valid(pixels.rows(), 0);
             for (Eigen::Index i = 0; i < pixels.rows(); ++i)
               if (const auto r = c.WorldRayFromImage(pixels.row(i).transpose())) {
                 rays.row(i) = r->transpose();
                 valid[i] = 1;
               }
             return py::make_tuple(rays, ToBool(valid));
           }, py::arg("pixels"), "(N,2) pixels -> ((N,3) unit world ray directions, (N,) flags)")
      .def("distort", [](const Camera& c, const Points2d& p) {
             Points2d out(p.rows(), 2);
             for (Eigen::Index i = 0; i < p.rows(); ++i) out.row(i) = c.Distort(p.row(i).transpose()).transpose();
             return out;
           }, py::arg("normalized"))
      .def("undistort", [](const Camera& c, const Points2d& p) {
             Points2d out = Points2d::Zero(p.rows(), 2);
             std::vector<uint8_t> valid(p.rows(), 0);
             for (Eigen::Index i = 0; i < p.rows(); ++i)
               if (const auto u = c.Undistort(p.row(i).transpose())) {
                 out.row(i) = u->transpose();
                 valid[i] = 1;
               }
             return py::make_tuple(out, ToBool(valid));
           }, py::arg("normalized"));

  m.def("qvec_from_rotation", [](const Eigen::Matrix3d& r) {
          if (!r.allFinite() || std::abs(r.determinant() - 1.0) > 1e-6 ||
              (r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6)
            throw Error("qvec_from_rotation: the matrix is not a rotation (orthonormal, det +1)");
          const Eigen::Quaterniond q(r);
          return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
        }, py::arg("rotation"), "3x3 rotation -> COLMAP (QW, QX, QY, QZ), robust for any angle");

  // --- meshes and ray casting ----------------------------------------------------------------
  py::class_<Mesh>(m, "Mesh")
      .def(py::init([](const Points3f& vertices, const Triangles& triangles, const std::optional<Points3f>& colors) {
             Mesh mesh{vertices, triangles, colors ? *colors : Points3f(0, 3)};
             ValidateMesh(mesh, "Mesh()");
             return mesh;
           }), py::arg("vertices"), py::arg("triangles"), py::arg("colors") = py::none())
      .def_readonly("vertices", &Mesh::vertices)
      .def_readonly("triangles", &Mesh::triangles)
      .def_readonly("colors", &Mesh::colors)
      .def("stats", &MeshStatsDict);
  m.def("read_mesh", &ReadMesh, py::arg("path"), py::call_guard<py::gil_scoped_release>());
  m.def("write_ply", &WritePly, py::arg("path"), py::arg("mesh"), py::call_guard<py::gil_scoped_release>());

  py::class_<RayTracer>(m, "RayTracer", "Embree BVH over a mesh; batched, multi-threaded queries.")
      .def(py::init<const Mesh&>(), py::arg("mesh"), py::call_guard<py::gil_scoped_release>())
      .def("intersect", [](const RayTracer& tracer, const Points3f& origins, const Points3f& directions,
                           float t_near, float t_far) {
             HitBatch hits;
             {
               py::gil_scoped_release release;
               hits = tracer.Intersect(MakeBatch(origins, directions, t_near, t_far));
             }
             py::dict d;
             d["t"] = py::array_t<float>(hits.t.size(), hits.t.data());
             d["triangle"] = py::array_t<int32_t>(hits.triangle.size(), hits.triangle.data());
             d["barycentric"] = hits.barycentric;
             return d;
           }, py::arg("origins"), py::arg("directions"), py::arg("t_near") = 0.0f,
           py::arg("t_far") = std::numeric_limits<float>::infinity(),
           "closest hits: dict(t=+inf on miss, triangle=-1 on miss, barycentric)")
      .def("occluded", [](const RayTracer& tracer, const Points3f& origins, const Points3f& directions,
                          float t_near, float t_far) {
             std::vector<uint8_t> flags;
             {
               py::gil_scoped_release release;
               flags = tracer.Occluded(MakeBatch(origins, directions, t_near, t_far));
             }
             return ToBool(flags);
           }, py::arg("origins"), py::arg("directions"), py::arg("t_near") = 0.0f,
           py::arg("t_far") = std::numeric_limits<float>::infinity());

  m.def("render_view_maps", [](const RayTracer& tracer, const Camera& camera, const py::object& progress) {
          ViewMaps maps;
          {
            py::gil_scoped_release release;
            maps = RenderViewMaps(tracer, camera, ProgressFrom(progress));
          }
          py::dict d;
          d["depth_m"] = ToNumpy(maps.depth_m, true);
          d["normal_world"] = ToNumpy(maps.normal_world);
          d["triangle_id"] = ToNumpy(maps.triangle_id, true);
          d["barycentric"] = ToNumpy(maps.barycentric);
          return d;
        }, py::arg("tracer"), py::arg("camera"), py::arg("progress") = py::none(),
        "per-pixel proxy depth (camera z, 0 on miss), world normal, triangle id (-1), barycentrics");

  // --- images --------------------------------------------------------------------------------
  m.def("read_image", [](const std::string& path, const std::string& color_space) {
          LoadedImage image;
          {
            py::gil_scoped_release release;
            image = ReadImageRgb(path, ParseColorSpace(color_space));
          }
          return py::make_tuple(ToNumpy(image.rgb), ToNumpy(image.valid, true).attr("astype")("bool"));
        }, py::arg("path"), py::arg("color_space") = "srgb",
        "linear RGB (H,W,3) float32 and valid mask (H,W); integer formats decoded with color_space");
  m.def("read_channels", [](const std::string& path) {
          std::vector<std::string> names;
          Image image;
          {
            py::gil_scoped_release release;
            image = ReadImageChannels(path, &names);
          }
          return py::make_tuple(ToNumpy(image), names);
        }, py::arg("path"), "all channels (H,W,C) float32 and their names");
  m.def("write_image", [](const std::string& path, const py::array_t<float, py::array::c_style | py::array::forcecast>& a,
                          const std::vector<std::string>& channel_names, bool half) {
          const Image image = FromNumpy(a);
          py::gil_scoped_release release;
          WriteImage(path, image, channel_names, half);
        }, py::arg("path"), py::arg("array"), py::arg("channel_names") = std::vector<std::string>{},
        py::arg("half") = true);

  // --- scenes --------------------------------------------------------------------------------
  py::class_<View>(m, "View")
      .def_readonly("name", &View::name)
      .def_readonly("image_path", &View::image_path)
      .def_readonly("camera", &View::camera)
      .def_property_readonly("image", [](const View& v) { return ToNumpy(v.image.rgb); })
      .def_property_readonly("valid", [](const View& v) { return ToNumpy(v.image.valid, true).attr("astype")("bool"); });
  py::class_<Scene>(m, "Scene")
      .def_readonly("root", &Scene::root)
      .def_readonly("views", &Scene::views)
      .def_readonly("proxy", &Scene::proxy)
      .def_readonly("proxy_path", &Scene::proxy_path)
      .def_readonly("up", &Scene::up)
      .def_readonly("sun_direction", &Scene::sun_direction)
      .def_readonly("gt_path", &Scene::gt_path)
      .def_property_readonly("color_space", [](const Scene& s) {
        return s.integer_color_space == ColorSpace::kSrgb ? "srgb" : "linear";
      }, "how PNG/JPEG/TIFF photos are decoded (EXR is always linear)");
  m.def("proxy_vertex_normals", [](const Mesh& mesh, int filter_iterations) {
          NormalFilterOptions options;
          options.iterations = filter_iterations;
          return VertexNormals(mesh, options);
        }, py::arg("mesh"), py::arg("filter_iterations") = 0,
        "the proxy's vertex normals as decompose computes them (geometry/normal_filter.h), (N, 3) float32");
  m.def("solar_position", [](double latitude, double longitude, const std::string& time, double pressure_mbar,
                             double temperature_c) {
          const SolarPosition p = ComputeSolarPosition(latitude, longitude, time, pressure_mbar, temperature_c);
          py::dict d;
          d["zenith_deg"] = p.zenith_deg;
          d["azimuth_deg"] = p.azimuth_deg;
          d["elevation_deg"] = p.elevation_deg;
          return d;
        }, py::arg("latitude"), py::arg("longitude"), py::arg("time"), py::arg("pressure_mbar") = 1010.0,
        py::arg("temperature_c") = 10.0,
        "PSA solar position + refraction; time ISO-8601 with offset; azimuth eastward from north");
  m.def("sun_direction", [](double latitude, double longitude, const std::string& time, const Eigen::Vector3d& up,
                            const Eigen::Vector3d& north) {
          return SunDirectionFromPosition(ComputeSolarPosition(latitude, longitude, time), up, north);
        }, py::arg("latitude"), py::arg("longitude"), py::arg("time"), py::arg("up") = Eigen::Vector3d::UnitZ(),
        py::arg("north") = Eigen::Vector3d::UnitY(), "unit vector towards the sun in the scene frame");
  m.def("load_scene", [](const std::string& folder, bool load_images, const py::object& progress) {
          SceneLoadOptions options;
          options.load_images = load_images;
          const Progress p = ProgressFrom(progress);
          py::gil_scoped_release release;
          return LoadScene(folder, options, p);
        }, py::arg("folder"), py::arg("load_images") = true, py::arg("progress") = py::none());
  m.def("refine_proxy", [](const Scene& scene, double max_offset_m, double step_m, int rounds, double smoothness,
                           int patch_radius, double discontinuity_ratio) {
          ProxyRefineOptions options;
          options.enabled = true;
          options.max_offset_m = max_offset_m;
          options.step_m = step_m;
          options.rounds = rounds;
          options.smoothness = smoothness;
          options.patch_radius = patch_radius;
          options.visibility.discontinuity_ratio = discontinuity_ratio;
          ProxyRefineResult r;
          {
            py::gil_scoped_release release;
            r = RefineProxy(scene.proxy, scene.views, options);
          }
          py::list rounds_out;
          for (const ProxyRefineRound& q : r.rounds)
            rounds_out.append(py::dict(py::arg("searched_vertices") = q.searched_vertices,
                                       py::arg("mean_cost_at_zero") = q.mean_cost_at_zero,
                                       py::arg("mean_cost_at_best") = q.mean_cost_at_best,
                                       py::arg("mean_abs_offset_m") = q.mean_abs_offset_m,
                                       py::arg("cg_iterations") = q.cg_iterations, py::arg("cg_residual") = q.cg_residual));
          return py::dict(py::arg("mesh") = r.mesh,
                          py::arg("offset_m") = py::array_t<float>(r.offset_m.size(), r.offset_m.data()),
                          py::arg("rounds") = rounds_out);
        }, py::arg("scene"), py::arg("max_offset_m") = ProxyRefineOptions().max_offset_m,
        py::arg("step_m") = ProxyRefineOptions().step_m, py::arg("rounds") = ProxyRefineOptions().rounds,
        py::arg("smoothness") = ProxyRefineOptions().smoothness, py::arg("patch_radius") = ProxyRefineOptions().patch_radius,
        py::arg("discontinuity_ratio") = GatherOptions().discontinuity_ratio,
        "geometry/proxy_refine.h on a loaded scene: dict(mesh, offset_m, rounds); the scene is not changed");
  m.def("decompose", [](const Scene& scene, const std::string& out_dir, int rays_per_vertex, bool label_shadows,
                        const py::object& progress) {
          const Progress p = ProgressFrom(progress);
          DecomposeOptions options;
          options.out_dir = out_dir;
          options.irradiance.rays_per_vertex = rays_per_vertex;
          options.label_shadows = label_shadows;
          std::string text;
          {
            py::gil_scoped_release release;
            text = Decompose(scene, options, p).dump();
          }
          return py::module_::import("json").attr("loads")(text);
        }, py::arg("scene"), py::arg("out_dir"), py::arg("rays_per_vertex") = 256, py::arg("label_shadows") = true,
        py::arg("progress") = py::none(), "runs `sunshift decompose`; returns the lighting.json report as a dict");
  m.def("vertex_lighting", [](const Scene& scene, int rays_per_vertex, const py::object& env_radiance,
                              const py::object& env_sky, bool attenuate_indirect, const std::string& unseen_sky) {
          // Stages 1-3 as decompose runs them; env_radiance (H, W, 3) [+ env_sky (H, W) bool]
          // replaces the estimated environment map (same frame and size), e.g. by a ground truth.
          DecomposeOptions options;
          options.irradiance.rays_per_vertex = rays_per_vertex;
          options.irradiance.attenuate_indirect = attenuate_indirect;
          if (unseen_sky != "atmosphere" && unseen_sky != "preetham")
            throw Error(Format("vertex_lighting: unseen_sky must be 'atmosphere' or 'preetham', got '", unseen_sky, "'"));
          options.environment.unseen_sky = unseen_sky == "preetham" ? EnvMapOptions::UnseenSky::kPreetham
                                                                    : EnvMapOptions::UnseenSky::kAtmosphere;
          py::gil_scoped_release release;
          const RayTracer tracer(scene.proxy);
          std::vector<ViewMaps> maps;
          for (const View& view : scene.views) maps.push_back(RenderViewMaps(tracer, view.camera));
          const VertexRadiance gathered = GatherVertexRadiance(scene.proxy, scene.views, maps, options.gather);
          const MainPlane plane = FindMainPlane(scene.proxy, scene.up, options.main_plane);
          EnvironmentMap env = BuildEnvironmentMap(scene.views, maps, scene.sun_direction, plane.normal, options.environment);
          if (!env_radiance.is_none()) {
            py::gil_scoped_acquire gil;
            const Image radiance = FromNumpy(env_radiance.cast<py::array_t<float, py::array::c_style | py::array::forcecast>>());
            if (radiance.width() != env.width || radiance.height() != env.height || radiance.channels() != 3)
              throw Error(Format("env_radiance must be ", env.height, "x", env.width, "x3"));
            env.radiance = radiance;
            if (!env_sky.is_none()) {
              const Image sky = FromNumpy(env_sky.cast<py::array_t<float, py::array::c_style | py::array::forcecast>>());
              if (sky.width() != env.width || sky.height() != env.height || sky.channels() != 1)
                throw Error(Format("env_sky must be ", env.height, "x", env.width));
              for (size_t t = 0; t < sky.pixel_count(); ++t) env.sky.values()[t] = sky.values()[t] > 0.5f;
            }
          }
          const VertexIrradiance irradiance = ComputeVertexIrradiance(
              tracer, gathered.normals, gathered.median_radiance, gathered.view_count, env, scene.sun_direction,
              options.irradiance);
          // Stage 4 on these shadings (eq. 3.5), as decompose runs it.
          std::vector<PixelLighting> pixels;
          std::vector<SunColorView> inputs;
          for (size_t k = 0; k < scene.views.size(); ++k)
            pixels.push_back(SplatVertexLighting(tracer, scene.views[k].camera, maps[k], gathered.normals, irradiance,
                                                 scene.sun_direction, options.pixels));
          for (size_t k = 0; k < scene.views.size(); ++k)
            inputs.push_back({&scene.views[k].image.rgb, &scene.views[k].image.valid, &maps[k], &pixels[k]});
          const SunColorEstimate sun = EstimateSunColor(inputs, options.sun_color);
          py::gil_scoped_acquire gil;
          py::dict d;
          d["sun_color"] = sun.color;
          d["sun_color_pairs"] = sun.pairs;
          d["normals"] = gathered.normals;
          d["median_radiance"] = gathered.median_radiance;
          d["view_count"] = gathered.view_count;
          py::list samples;
          for (const auto& view : gathered.view_samples) {
            py::array_t<int> vertex(static_cast<py::ssize_t>(view.size()));
            py::array_t<float> pixel({static_cast<py::ssize_t>(view.size()), py::ssize_t{2}});
            for (size_t i = 0; i < view.size(); ++i) {
              vertex.mutable_data()[i] = view[i].vertex;
              pixel.mutable_data()[2 * i] = view[i].pixel.x();
              pixel.mutable_data()[2 * i + 1] = view[i].pixel.y();
            }
            samples.append(py::make_tuple(vertex, pixel));
          }
          d["view_samples"] = samples;
          d["sky_shading"] = irradiance.sky_shading;
          d["indirect_shading"] = irradiance.indirect_shading;
          d["sun_visibility"] = irradiance.sun_visibility;
          d["sun_cosine"] = irradiance.sun_cosine;
          d["env_frame"] = env.frame;
          d["env_radiance"] = ToNumpy(env.radiance);
          d["env_sky"] = ToNumpy(env.sky, true);
          d["env_observed"] = ToNumpy(env.observed, true);
          d["sky_turbidity"] = env.sky_fit.turbidity;
          d["sky_scale"] = env.sky_fit.scale;
          d["sky_residual"] = env.sky_fit.rms_relative_residual;
          d["atmosphere_used"] = env.atmosphere_used;
          d["atmosphere_aerosol"] = env.atmosphere_fit.aerosol_density;
          d["atmosphere_scale"] = env.atmosphere_fit.scale;
          d["atmosphere_residual"] = env.atmosphere_fit.rms_relative_residual;
          return d;
        }, py::arg("scene"), py::arg("rays_per_vertex") = 256, py::arg("env_radiance") = py::none(),
        py::arg("env_sky") = py::none(), py::arg("attenuate_indirect") = IrradianceOptions().attenuate_indirect,
        py::arg("unseen_sky") = "atmosphere",
        "stages 1-4 (per-vertex shadings, sun colour) for bench/lighting.py; optionally with a given environment map");
  m.def("evaluate", [](const Scene& scene, const std::string& out_dir, const py::object& progress) {
          const Progress p = ProgressFrom(progress);
          std::string text;
          {
            py::gil_scoped_release release;
            text = Evaluate(scene, {out_dir}, p).dump();
          }
          return py::module_::import("json").attr("loads")(text);
        }, py::arg("scene"), py::arg("out_dir"), py::arg("progress") = py::none(),
        "the `sunshift eval` report as a dict (scene loaded with images)");
  // Stage 9: relight the decomposed views for a new sun.
  m.def("relight", [](const std::string& out_dir, const std::optional<Eigen::Vector3d>& sun_direction,
                                       const std::optional<std::string>& time, const std::string& tag,
                                       const std::string& scene_dir, const std::string& sun_radiance, bool previews,
                                       const py::object& progress) {
          RelightOptions options;
          options.out_dir = out_dir;
          options.sun_direction = sun_direction;
          options.time = time;
          options.tag = tag;
          options.scene_dir = scene_dir;
          options.sun_radiance = SunRadianceFromName(sun_radiance);
          options.previews = previews;
          const Progress p = ProgressFrom(progress);
          std::string text;
          {
            py::gil_scoped_release release;
            text = RelightViews(options, p).dump();
          }
          return py::module_::import("json").attr("loads")(text);
        }, py::arg("out_dir"), py::arg("sun_direction") = py::none(), py::arg("time") = py::none(),
        py::arg("tag") = "", py::arg("scene_dir") = "", py::arg("sun_radiance") = "atmosphere",
        py::arg("previews") = true, py::arg("progress") = py::none(),
        "runs `sunshift relight`: writes out/relit/<tag>/; returns the relight.json report as a dict");
  auto weights_dict = [](const RelightWeights& w, const std::string& why) {
    py::dict d;
    d["sun"] = py::make_tuple(w.sun.x(), w.sun.y(), w.sun.z());
    d["sky"] = py::make_tuple(w.sky.x(), w.sky.y(), w.sky.z());
    d["indirect"] = py::make_tuple(w.indirect.x(), w.indirect.y(), w.indirect.z());
    d["why"] = why;
    return d;
  };
  py::class_<ViewRelighter>(m, "Relighter",
                            "one decomposed view, relit interactively for any sun (prepared once, ~one shadow query per sun)")
      .def(py::init([](const std::string& out_dir, const std::string& view, const std::string& scene_dir,
                       const py::object& progress) {
             const Progress p = ProgressFrom(progress);
             py::gil_scoped_release release;
             return RelightSession(out_dir, scene_dir, p).MakeViewRelighter(view);
           }), py::arg("out_dir"), py::arg("view"), py::arg("scene_dir") = "", py::arg("progress") = py::none())
      .def_property_readonly("name", &ViewRelighter::name)
      .def_property_readonly("width", &ViewRelighter::width)
      .def_property_readonly("height", &ViewRelighter::height)
      .def_property_readonly("sun_direction", [](const ViewRelighter& r) { return r.model().sun_direction; },
                             "the photographed sun (unit, scene frame)")
      .def_property_readonly("sun_color", [](const ViewRelighter& r) { return r.model().sun_color; })
      .def("relight", [](const ViewRelighter& r, const Eigen::Vector3d& sun, const std::string& radiance) {
             return ToNumpy(std::move(RelightWithoutGil(r, sun, radiance).radiance));
           }, py::arg("sun_direction"), py::arg("sun_radiance") = "atmosphere", "relit linear RGB (H, W, 3) float32")
      .def("relight_with_visibility", [](const ViewRelighter& r, const Eigen::Vector3d& sun,
                                         const std::string& radiance) {
             RelightResult result = RelightWithoutGil(r, sun, radiance);
             return py::make_tuple(ToNumpy(std::move(result.radiance)), ToNumpy(std::move(result.visibility), true));
           }, py::arg("sun_direction"), py::arg("sun_radiance") = "atmosphere",
           "(relit RGB (H, W, 3), v' (H, W)) from one shadow query: what a live relight needs")
      .def("relight_timings", [](const ViewRelighter& r, const Eigen::Vector3d& sun, const std::string& radiance) {
             const RelightResult result = RelightWithoutGil(r, sun, radiance);
             const RelightTimings& t = result.timings;
             const NewSunStats& v = t.visibility;
             py::dict d;
             auto phase = [&](const char* name, double ms, double cpu_ms) {
               d[name] = py::make_tuple(ms, cpu_ms);
             };
             phase("rays", v.rays_ms, v.rays_cpu_ms);
             phase("morphology", v.morphology_ms, v.morphology_cpu_ms);
             phase("blur", v.blur_ms, v.blur_cpu_ms);
             phase("proxy_blend", v.proxy_ms, v.proxy_cpu_ms);
             phase("visibility", t.visibility_ms, t.visibility_cpu_ms);
             phase("recombine", t.recombine_ms, t.recombine_cpu_ms);
             phase("sky", t.sky_ms, t.sky_cpu_ms);
             phase("total", t.total_ms, t.total_cpu_ms);
             d["domain_pixels"] = v.domain_pixels;
             d["rays_traced"] = v.rays;
             d["proxy_rays_traced"] = v.proxy_rays;
             d["caster_weight"] = v.caster_weight;
             return d;
           }, py::arg("sun_direction"), py::arg("sun_radiance") = "atmosphere",
           "one relight's phases as {name: (wall ms, process CPU ms)} (rays, morphology, blur, proxy_blend, "
           "visibility, recombine, sky, total), the ray counts of the caster and of the blended proxy and the "
           "blend's caster weight: for bench/relight_speed.py")
      .def("visibility", [](const ViewRelighter& r, const Eigen::Vector3d& sun) {
             Image v;
             {
               py::gil_scoped_release release;
               v = r.Visibility(sun);
             }
             return ToNumpy(std::move(v), true);
           }, py::arg("sun_direction"), "v' (H, W) in [0, 1]")
      // For the Blender compositor group, which recombines the layers itself: the per-pixel cosine
      // max(0, n·ω') of S_sun' = L_sun · cosine, with the normals Relight uses; 0 where not covered.
      .def("sun_cosine", [](const ViewRelighter& r, const Eigen::Vector3d& sun) {
             const Eigen::Vector3f omega = UnitSunOrThrow(sun);
             Image cosine(r.width(), r.height(), 1, 0.0f);
             for (size_t p = 0; p < cosine.pixel_count(); ++p) cosine.values()[p] = SunCosineAt(r.inputs(), omega, p);
             return ToNumpy(std::move(cosine), true);
           }, py::arg("sun_direction"), "max(0, n·ω') (H, W), 0 where the proxy does not cover")
      .def_property_readonly("covered", [](const ViewRelighter& r) {
             return ToNumpy(r.inputs().covered, true).attr("astype")("bool");
           }, "(H, W) bool: pixels the proxy covers (the others keep the photo, sky pixels recoloured)")
      .def("weights", [weights_dict](const ViewRelighter& r, const Eigen::Vector3d& sun,
                                     const std::string& radiance) {
             std::string why;
             const RelightWeights w = r.Weights(sun, SunRadianceFromName(radiance), &why);
             return weights_dict(w, why);
           }, py::arg("sun_direction"), py::arg("sun_radiance") = "atmosphere",
           "w_sun, w_sky, w_ind (per channel) and how they were derived")
      // The live relight's hand-over: the relit image, v' and (for the compositor) S_sun' straight
      // into Blender's Image.pixels layout in one native pass, instead of numpy arrays that
      // blender_pixels then converts one by one (and S_sun' built in numpy from sun_cosine).
      .def("blender_images", [](const ViewRelighter& r, const Eigen::Vector3d& sun, const std::string& radiance,
                                bool sun_shading) {
             const RelightResult result = RelightWithoutGil(r, sun, radiance);  // checks the sun
             const Eigen::Vector3f omega = sun.normalized().cast<float>();
             const size_t w = static_cast<size_t>(r.width()), h = static_cast<size_t>(r.height());
             py::array_t<float> relit(static_cast<py::ssize_t>(w * h * 4));
             py::array_t<float> visibility(static_cast<py::ssize_t>(w * h * 4));
             py::object shading = py::none();
             float* shading_out = nullptr;
             if (sun_shading) {
               py::array_t<float> a(static_cast<py::ssize_t>(w * h * 4));
               shading_out = a.mutable_data();
               shading = a;
             }
             const Eigen::Vector3f sun_color = r.model().sun_color.cast<float>();
             const RelightViewInputs& in = r.inputs();
             float* relit_out = relit.mutable_data();
             float* visibility_out = visibility.mutable_data();
             {
               py::gil_scoped_release release;
               tbb::parallel_for(tbb::blocked_range<size_t>(0, h, 16), [&](const tbb::blocked_range<size_t>& rows) {
                 for (size_t y = rows.begin(); y < rows.end(); ++y) {
                   const size_t row = (h - 1 - y) * w * 4;  // Blender's rows go bottom-up
                   BlenderRow(result.radiance.values().data() + y * w * 3, 3, w, relit_out + row);
                   BlenderRow(result.visibility.values().data() + y * w, 1, w, visibility_out + row);
                   if (!shading_out) continue;
                   for (size_t x = 0; x < w; ++x) {  // S_sun' = L_sun · max(0, n·ω')
                     const float cosine = SunCosineAt(in, omega, y * w + x);
                     float* dst = shading_out + row + 4 * x;
                     for (int c = 0; c < 3; ++c) dst[c] = cosine * sun_color[c];
                     dst[3] = 1.0f;
                   }
                 }
               });
             }
             return py::make_tuple(relit, visibility, shading);
           }, py::arg("sun_direction"), py::arg("sun_radiance") = "atmosphere", py::arg("sun_shading") = true,
           "(relit, v', S_sun' or None) as flat float32 RGBA, rows bottom-up (Blender's Image.pixels), from one "
           "relight: what the live relight hands to Blender");
  // The live relight hands 1-MP images to Blender on every turn of the lamp: one parallel pass
  // here instead of numpy's strided RGB -> RGBA copy and flip (20 ms for RGB, measured).
  m.def("blender_pixels", [](const py::array_t<float, py::array::c_style | py::array::forcecast>& array) {
          const int channels = array.ndim() == 3 ? static_cast<int>(array.shape(2)) : 1;
          if ((array.ndim() != 2 && array.ndim() != 3) || (channels != 1 && channels != 3))
            throw Error(Format("blender_pixels: expected an array of shape (H, W) or (H, W, 3), got ", array.ndim(),
                               " dimensions"));
          const size_t h = static_cast<size_t>(array.shape(0)), w = static_cast<size_t>(array.shape(1));
          py::array_t<float> out(static_cast<py::ssize_t>(h * w * 4));
          const float* in = array.data();
          float* o = out.mutable_data();
          {
            py::gil_scoped_release release;
            tbb::parallel_for(tbb::blocked_range<size_t>(0, h, 16), [=](const tbb::blocked_range<size_t>& rows) {
              for (size_t y = rows.begin(); y < rows.end(); ++y)  // Blender's rows go bottom-up
                BlenderRow(in + y * w * channels, channels, w, o + (h - 1 - y) * w * 4);
            });
          }
          return out;
        }, py::arg("array"), "(H, W) or (H, W, 3) float32 -> flat RGBA (alpha 1), rows bottom-up: Blender's Image.pixels");
  m.def("relight_view_names", [](const std::string& out_dir) {
          std::vector<std::string> names;
          const std::filesystem::path layers = std::filesystem::path(out_dir) / "layers";
          std::error_code ec;
          if (!std::filesystem::is_directory(layers, ec))
            throw Error(Format(layers.string(), ": not found (run `sunshift decompose` first)"));
          for (const auto& entry : std::filesystem::directory_iterator(layers))
            if (entry.path().extension() == ".exr") names.push_back(entry.path().stem().string());
          std::sort(names.begin(), names.end());
          return names;
        }, py::arg("out_dir"), "the views decompose wrote layers for (sorted)");
  m.def("describe_scene", [](const Scene& scene, bool json, const py::object& progress) {
          const Progress p = ProgressFrom(progress);
          py::gil_scoped_release release;
          return json ? DescribeSceneJson(scene, p) : DescribeSceneText(scene, p);
        }, py::arg("scene"), py::arg("json") = false, py::arg("progress") = py::none());
}
