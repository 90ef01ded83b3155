#include "app/workstation/core/view_render.h"

#include <chrono>
#include <cstdio>

#include "app/pipeline/compare.h"
#include "app/workstation/core/cut_away.h"
#include "render/image_io.h"
#include "render/util/error.h"

namespace echo4d::workstation {

const char* stage_name(Stage stage) {
  switch (stage) {
    case Stage::preview:
      return "preview";
    case Stage::refining:
      return "refining";
    case Stage::final:
      return "final";
  }
  return "?";
}

std::string mapping_key(const recon::EchoMapping& m) {
  char text[512];
  std::snprintf(text, sizeof text,
                "s%d l%.17g w%.17g T%.17g d%.17g a%.17g k%.17g s%.17g n%.17g L%.17g,%.17g,%.17g "
                "%s V%.17g,%.17g,%.17g",
                m.smoothing_passes, m.level, m.shell_width_mm, m.transparency, m.thickness_mm,
                m.ambient, m.diffuse, m.specular, m.shininess, m.light.x(), m.light.y(),
                m.light.z(), m.light_frame == recon::LightFrame::object ? "object" : "viewer",
                m.view.x(), m.view.y(), m.view.z());
  return text;
}

namespace {

// The part of the key that decides the volume the methods see.
std::string scene_key(const StudySource& source, const ViewSpec& view) {
  const std::string study = "study=" + std::to_string(source.id()) + "|";
  if (source.kind() == StudySource::Kind::vti) return study + "vti";
  std::string key =
      study + "phase=" + std::to_string(view.phase) + (view.mip ? "|mip|" : "|composite|");
  if (view.mip) {
    // The MIP volume is the speckle-reduced echo: only the smoothing reaches it.
    key += "smoothing=" + std::to_string(view.mapping.smoothing_passes);
  } else {
    key += mapping_key(view.mapping);
    if (app::mapping_depends_on_view(false, view.mapping)) key += "|camera=" + view.camera;
  }
  return key;
}

}  // namespace

std::string ViewSpec::key() const {
  char size[64];
  std::snprintf(size, sizeof size, "|%dx%d|rel=%.17g|", width, height, rel_tol);
  const std::string mapped =
      mip ? "mip smoothing=" + std::to_string(mapping.smoothing_passes) : mapping_key(mapping);
  std::string key = "phase=" + std::to_string(phase) + "|" + method + "|" + camera + size + mapped;
  if (clip.active()) key += "|clip=" + clip_key(clip);
  return key;
}

std::size_t ViewImage::bytes() const {
  return image.pixel_count() * image.layer_names().size() * sizeof(float) + sizeof(ViewImage);
}

SceneStore::SceneStore(std::size_t capacity_bytes) : cache_(capacity_bytes) {}

std::size_t SceneStore::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return cache_.bytes();
}

void SceneStore::clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  cache_.clear();
}

void SceneStore::set_capacity(std::size_t bytes) {
  std::lock_guard<std::mutex> lock(mutex_);
  cache_.set_capacity(bytes);
}

std::shared_ptr<const SceneStore::Entry> SceneStore::scene(const StudySource& source,
                                                           const ViewSpec& view,
                                                           const render::Camera& camera,
                                                           double* map_seconds,
                                                           const render::RenderControl& control) {
  const std::string key = scene_key(source, view);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (std::shared_ptr<const Entry> found = cache_.find(key)) return found;
  }
  auto entry = std::make_shared<Entry>();
  std::size_t bytes = sizeof(Entry);
  const auto start = std::chrono::steady_clock::now();
  if (source.kind() == StudySource::Kind::vti) {
    entry->scene = std::make_unique<methods::Scene>(source.rectilinear());
  } else {
    entry->mapped = std::make_unique<grid::CylindricalVolume>(
        app::map_for_view(source.echo(view.phase), view.mip, view.mapping, camera, control));
    entry->scene = std::make_unique<methods::Scene>(*entry->mapped);
    bytes += entry->mapped->grid().sample_count() *
             (static_cast<std::size_t>(entry->mapped->field_count()) * sizeof(float) + 1);
  }
  if (map_seconds)
    *map_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::lock_guard<std::mutex> lock(mutex_);
  cache_.insert(key, entry, bytes);
  return entry;
}

std::shared_ptr<const methods::Prepared> SceneStore::Entry::prepare(
    const methods::Method& method, const methods::MethodSpec& spec) const {
  std::lock_guard<std::mutex> lock(mutex);
  auto it = prepared.find(spec.text);
  if (it != prepared.end()) return it->second;
  std::shared_ptr<const methods::Prepared> p =
      method.prepare(*scene, spec, methods::MethodDefaults{});
  prepared.emplace(spec.text, p);
  return p;
}

std::pair<const methods::Method*, methods::MethodSpec> parse_view_method(const std::string& text,
                                                                         methods::GridKind grid,
                                                                         bool mip) {
  const methods::MethodRegistry& registry = methods::MethodRegistry::builtin();
  const std::vector<std::string> names = view_method_names(grid, mip);
  const std::string family = text.substr(0, text.find(':'));
  const methods::Method* found = registry.find(family == "resample" ? "resample-cp" : family);
  if (!found || found->info().grid != grid || (found->info().mode == methods::Mode::mip) != mip)
    throw InputError("method '" + text + "': not one of this view's methods (" +
                     methods::join_names(names) + ")");
  return registry.parse(text);
}

std::string cut_away_refusal(const ViewSpec& view, methods::GridKind grid) {
  if (!view.clip.active()) return {};
  try {
    const methods::Method* method = parse_view_method(view.method, grid, view.mip).first;
    if (method->info().clips) return {};
    return method->info().name + ": no cut-away support";
  } catch (const InputError&) {
    return {};
  }
}

std::vector<std::string> view_method_names(methods::GridKind grid, bool mip) {
  return methods::MethodRegistry::builtin().names(
      grid, mip ? methods::Mode::mip : methods::Mode::composite);
}

ViewImage render_view(const StudySource& source, SceneStore& scenes, const ViewSpec& view,
                      const render::RenderControl& control,
                      const std::function<void(const ViewImage&)>& on_pass) {
  const auto [method, spec] = parse_view_method(view.method, source.grid_kind(), view.mip);
  // Never the whole volume for a cut-away the method would not honour.
  if (const std::string refusal = cut_away_refusal(view, source.grid_kind()); !refusal.empty())
    throw InputError(refusal);
  const double aspect = static_cast<double>(view.width) / view.height;
  const render::Camera camera = app::comparison_camera(view.camera, source.bounds(), aspect);
  control.check();
  ViewImage out;
  out.view = view;
  out.certified = method->info().certified;
  out.certified_for = method->info().certified_for;
  const auto start = std::chrono::steady_clock::now();
  const std::shared_ptr<const SceneStore::Entry> scene =
      scenes.scene(source, view, camera, &out.map_seconds, control);
  control.check();
  const std::shared_ptr<const methods::Prepared> prepared = scene->prepare(*method, spec);
  control.check();

  methods::RenderRequest request(camera, view.width, view.height);
  request.control = control;
  request.clip = view.clip;
  const double relative = spec.knob("rel-tol", view.rel_tol);
  methods::MethodImage result;
  if (out.certified && method->info().progressive && on_pass) {
    // Coarse to fine: each pass certifies the pixels still too wide to a tighter tolerance.
    methods::RenderRequest::Progressive passes;
    passes.relative = relative;
    passes.on_pass = [&](const render::Image& image, int pass, double tolerance,
                         const render::RenderStats& stats) {
      ViewImage partial = out;
      partial.image = image;
      partial.stats = stats;
      partial.tolerance = tolerance;
      partial.pass = pass;
      partial.brightest = render::brightest(partial.image, "estimate");
      partial.seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      on_pass(partial);
      out.tolerance = tolerance;
      out.pass = pass;
      return true;
    };
    if (method->anchor_tolerance(*prepared, request, 1.0) > 0) {
      request.progressive = &passes;
    } else {
      request.tolerance = 1e-9;  // an empty view: anything certifies it
    }
    result = method->render(*prepared, request);
  } else {
    if (out.certified) {
      out.tolerance = app::anchored_view_tolerance(*method, *prepared, request, relative);
      request.tolerance = out.tolerance;
    }
    result = method->render(*prepared, request);
  }
  out.image = std::move(result.image);
  out.stats = result.stats;
  out.brightest = render::brightest(out.image, "estimate");
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() -
                out.map_seconds;
  return out;
}

}  // namespace echo4d::workstation
