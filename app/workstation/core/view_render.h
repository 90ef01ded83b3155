// One panel's image, rendered off the GUI thread: the view (phase, method spec, camera, size,
// mode and echo mapping) in, the method's float image and its certificate out. The same library
// calls as `echo4d compare` (app/pipeline/compare.h: the mapping for the view, the anchored
// tolerance, the registry's prepare and render), so a panel's image is the comparison's image
// for the same camera and method — tests/workstation holds them equal.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "app/workstation/core/lru_cache.h"
#include "app/workstation/core/study_source.h"
#include "recon/mapping/echo_mapping.h"
#include "recon/methods/registry.h"
#include "render/clip_region.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/ray_result.h"

namespace echo4d::workstation {

// What a panel shows: a quick preview while the view changes, passes of a certified method
// refining, the final image.
enum class Stage { preview, refining, final };
const char* stage_name(Stage stage);
// Previews render at 1/kPreviewDivisor of the panel's size in each direction (a quarter of the
// rays) and are scaled up to it.
inline constexpr int kPreviewDivisor = 2;

struct ViewSpec {
  int phase = 0;
  std::string method = "cylcp";  // a registry spec: "cylpc:step=0.25"
  std::string camera;            // render::Camera::to_string text (empty: the default view)
  int width = 256, height = 256;
  bool mip = false;
  recon::EchoMapping mapping;
  double rel_tol = 0.002;  // certified methods without a rel-tol knob: relative tolerance
  // The study's cut-away (CutAway::region): the render's RenderRequest::clip. The mapped volume
  // and the methods' prepared data do not depend on it, only the render does.
  render::ClipRegion clip;
  // Everything the image depends on, as text: the cache key. The mapping is in it (a changed
  // mapping never serves an old image) but only the parts that reach the method's volume; the
  // clip region only when active (an inactive one is the unclipped image).
  std::string key() const;
};

struct ViewImage {
  ViewSpec view;
  render::Image image;  // estimate; certified: lower, upper, error
  bool certified = false;
  std::string certified_for;
  render::RenderStats stats;
  double tolerance = 0;    // certified: the absolute tolerance asked
  double seconds = 0;      // the render (with the method's preparation when it ran now)
  double map_seconds = 0;  // the echo mapping, when this render had to map the phase
  int pass = -1;           // progressive methods: the pass
  double brightest = 0;    // render::brightest of the estimate (computed off the GUI thread)
  std::size_t bytes() const;
};

// Every parameter of a mapping at full precision (its to_string is for people).
std::string mapping_key(const recon::EchoMapping& mapping);

// The volumes the methods render from, per (phase, mode, mapping[, camera when the mapping
// depends on the view]): the mapped σ, ε (or MIP) volume with its methods::Scene and each
// method's prepared data, least recently used out first beyond `capacity` bytes. Thread-safe.
class SceneStore {
 public:
  explicit SceneStore(std::size_t capacity_bytes = std::size_t{1} << 30);
  struct Entry;
  // The scene for this view, mapped now if it is not held (the mapping is cancellable through
  // `control`: render::Cancelled, nothing kept).
  std::shared_ptr<const Entry> scene(const StudySource& source, const ViewSpec& view,
                                     const render::Camera& camera, double* map_seconds,
                                     const render::RenderControl& control = {});
  std::size_t bytes() const;
  void clear();
  void set_capacity(std::size_t bytes);

 private:
  mutable std::mutex mutex_;
  LruCache<Entry> cache_;
};

struct SceneStore::Entry {
  std::unique_ptr<grid::CylindricalVolume> mapped;  // cylindrical sources
  std::unique_ptr<methods::Scene> scene;
  // Each method's prepared data (hierarchy, occupancy, resampled grid), by spec text.
  mutable std::mutex mutex;
  mutable std::map<std::string, std::shared_ptr<const methods::Prepared>> prepared;
  std::shared_ptr<const methods::Prepared> prepare(const methods::Method& method,
                                                   const methods::MethodSpec& spec) const;
};

// Parses a panel's method spec for a source and mode (InputError naming the spec and listing
// the methods this panel may use: the registry's methods of the source's grid and the mode).
std::pair<const methods::Method*, methods::MethodSpec> parse_view_method(const std::string& text,
                                                                         methods::GridKind grid,
                                                                         bool mip);
// Why this view cannot be rendered as asked: its method does not honour a cut-away
// (MethodInfo::clips) and the view's region is active, "cylpc: no cut-away support". Empty when
// it can (or when the spec does not parse: the render then fails with the parser's message).
// The window shows this instead of an image rather than the whole volume.
std::string cut_away_refusal(const ViewSpec& view, methods::GridKind grid);
// The methods a panel may choose (registry order).
std::vector<std::string> view_method_names(methods::GridKind grid, bool mip);

// Renders one view. `control` cancels (render::Cancelled: nothing is returned). `on_pass`, when
// set and the method is progressive, receives each refining pass (Stage::refining) before the
// final image is returned.
ViewImage render_view(const StudySource& source, SceneStore& scenes, const ViewSpec& view,
                      const render::RenderControl& control,
                      const std::function<void(const ViewImage&)>& on_pass = {});

}  // namespace echo4d::workstation
