#include "recon/methods/registry.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "recon/cylindrical/cyl_aeb.h"
#include "recon/cylindrical/cyl_field.h"
#include "recon/cylindrical/cyl_hierarchy.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/grid/limits.h"
#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_hierarchy.h"
#include "recon/rectilinear/rect_occupancy.h"
#include "recon/rectilinear/rect_pc.h"
#include "recon/rectilinear/rect_raycast.h"
#include "recon/resample/cyl_resample.h"
#include "recon/splat/cyl_splat.h"
#include "render/util/error.h"

namespace echo4d::methods {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// ---- knob schemas, shared by the methods that take the same knob ----

KnobSchema rel_tol_knob() {
  return {"rel-tol", KnobRange::open_unit, "the comparison's --rel-tol",
          "this method's tolerance relative to the reference's brightest pixel"};
}
KnobSchema spacing_knob() {
  return {"spacing", KnobRange::positive, "the radial spacing dr",
          "mm, the rectilinear grid's spacing along x, y, z"};
}
KnobSchema step_fraction_knob(const char* of) {
  return {"step", KnobRange::positive, "--pc-step", std::string("fraction of ") + of};
}

// ---- prepared data ----

// A rectilinear volume (a .vti, or a cylindrical one resampled) and what its methods build.
struct PreparedRect : Prepared {
  std::shared_ptr<const grid::RectVolume> owned;  // resample-*: the shared resampled grid
  const grid::RectVolume* volume = nullptr;
  std::unique_ptr<recon::RectOccupancy> occupancy;  // cp, pc
  std::optional<recon::FieldLimits> limits;         // cp: for single rays (one pass, not per ray)
  std::unique_ptr<recon::RectHierarchy> hierarchy;  // aeb, ftb
  double step = 0;                                  // pc: world step
};

// A cylindrical volume and what its methods build.
struct PreparedCyl : Prepared {
  const grid::CylindricalVolume* volume = nullptr;
  const recon::CylField* field = nullptr;
  std::unique_ptr<recon::CylHierarchy> hierarchy;  // cylaeb
  render::PcOptions pc;                            // cylpc; cylmip-steps: pc.step
  recon::SplatOptions splat;                       // splat
};

template <class T>
const T& as(const Prepared& p) {
  const T* t = dynamic_cast<const T*>(&p);
  ECHO4D_CHECK_MSG(t != nullptr, "a method was given another method's prepared data");
  return *t;
}

std::size_t cyl_bytes(const grid::CylindricalVolume& v) {
  return v.grid().sample_count() * 2 * sizeof(float);
}

double min_cyl_spacing(const grid::CylindricalVolume& v) {
  return std::min(v.grid().dr, v.grid().dy);
}

// A cylindrical step knob: a fraction of min(dr, dy), or the front end's world step.
double cyl_step(const MethodSpec& spec, const MethodDefaults& defaults,
                const grid::CylindricalVolume& volume) {
  if (!spec.has("step") && defaults.step_world > 0) return defaults.step_world;
  return spec.knob("step", defaults.step_fraction) * min_cyl_spacing(volume);
}

render::CertifiedRay uncertified(double intensity, double transparency) {
  render::CertifiedRay r;
  r.intensity.estimate = intensity;
  r.transparency.estimate = transparency;
  return r;
}

// A march of more than this many steps along one ray is refused before it starts (a step of
// 1e-17 mm would otherwise run for ever); docs/formats.md says so.
constexpr double kMaxStepsPerRay = 1e7;

// `step` (world units) against the longest path through the volume (`longest`).
void check_steps_per_ray(const Method& m, double step, double longest) {
  const double steps = longest / step;
  if (!(steps <= kMaxStepsPerRay)) {
    char text[160];
    std::snprintf(text, sizeof text, ": a step of %g takes up to %.3g steps per ray", step, steps);
    throw InputError(m.info().name + text +
                     " through this volume, more than the 1e7 echo4d marches");
  }
}

// The longest path through a cylindrical volume: the diagonal of its bounding cylinder.
double longest_path(const grid::CylindricalVolume& v) {
  const grid::CylindricalGrid& g = v.grid();
  return std::hypot(2 * (g.nr - 1) * g.dr, (g.ny - 1) * g.dy);
}

void check_tolerance(const Method& m, double tolerance) {
  if (!(tolerance > 0) || !std::isfinite(tolerance))
    throw InputError(m.info().name + ": the tolerance must be finite and > 0 (got " +
                     std::to_string(tolerance) + ")");
}

// Times a render.
template <class Render>
MethodImage timed(Render&& render) {
  const auto start = Clock::now();
  MethodImage out;
  out.image = render(out.stats);
  out.seconds = seconds_since(start);
  return out;
}

// ---- rectilinear methods: on a .vti volume, or on a resampled cylindrical one ----

// A rectilinear method's prepared data: the volume it renders (the scene's own, or its
// resampling for resample-*), then `build` (what the method builds on it), timed alone.
template <class Build>
std::unique_ptr<Prepared> prepare_rect(const Scene& scene, const MethodSpec& spec,
                                       const MethodDefaults& defaults, bool resampled,
                                       Build&& build) {
  auto p = std::make_unique<PreparedRect>();
  if (resampled) {
    const Scene::Resampled r = scene.resampled(spec.knob("spacing", defaults.resample_spacing_mm));
    p->owned = r.volume;
    p->volume = r.volume.get();
    p->setup_seconds = r.seconds;
  } else {
    p->volume = &scene.rectilinear();
  }
  p->memory_bytes = p->volume->sample_count() * 2 * sizeof(double);
  const auto start = Clock::now();
  build(*p);
  p->seconds = seconds_since(start);
  return p;
}

class CpMethod : public Method {
 public:
  CpMethod(MethodInfo info, bool resampled) : Method(std::move(info)), resampled_(resampled) {}
  std::unique_ptr<Prepared> prepare(const Scene& scene, const MethodSpec& spec,
                                    const MethodDefaults& defaults) const override {
    return prepare_rect(scene, spec, defaults, resampled_, [](PreparedRect& p) {
      p.occupancy = std::make_unique<recon::RectOccupancy>(*p.volume, recon::kCpSkipBlock);
      p.limits = recon::field_limits(*p.volume);
    });
  }
  MethodImage render(const Prepared& prepared, const RenderRequest& q) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(q.clip);
    check_tolerance(*this, q.tolerance);
    return timed([&](render::RenderStats& stats) {
      recon::CpOptions o{q.tolerance, q.rule};
      o.limits = p.limits;  // prepare's pass over the volume, not one per image
      o.clip = q.clip;
      return recon::render_cp(*p.volume, q.camera, q.width, q.height, o, &stats, q.control,
                              p.occupancy.get());
    });
  }
  using Method::cast;
  render::CertifiedRay cast(const Prepared& prepared, const render::Ray& ray, double tolerance,
                            render::Rule rule, const render::ClipRegion& clip) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(clip);
    check_tolerance(*this, tolerance);
    // The plain contract of `echo4d ray --method cp`: no occupancy, no emission bound (so no
    // early termination); the field limits are the volume's, computed once in prepare.
    recon::CpOptions o{tolerance, rule};
    o.limits = p.limits;
    o.clip = clip;
    return recon::cast_cp(*p.volume, ray, o);
  }
  double anchor_tolerance(const Prepared& prepared, const RenderRequest& q,
                          double relative) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(q.clip);
    return recon::relative_tolerance(*p.volume, q.camera, q.width, q.height, relative, q.rule, 16,
                                     q.clip);
  }

 private:
  bool resampled_;
};

class PcMethod : public Method {
 public:
  PcMethod(MethodInfo info, bool resampled) : Method(std::move(info)), resampled_(resampled) {}
  std::unique_ptr<Prepared> prepare(const Scene& scene, const MethodSpec& spec,
                                    const MethodDefaults& defaults) const override {
    return prepare_rect(scene, spec, defaults, resampled_, [&](PreparedRect& p) {
      const double smallest = p.volume->spacing().minCoeff();
      // resample-pc's step is a fraction of the spacing; pc's a world length (the .vti's units,
      // as `echo4d render --step`).
      p.step = resampled_ ? spec.knob("step", defaults.step_fraction) * smallest
                          : spec.knob("step", defaults.step_fraction * smallest);
      check_steps_per_ray(*this, p.step, p.volume->bounds().diagonal().norm());
      p.occupancy = std::make_unique<recon::RectOccupancy>(*p.volume, recon::kPcSkipBlock);
    });
  }
  MethodImage render(const Prepared& prepared, const RenderRequest& q) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(q.clip);
    return timed([&](render::RenderStats&) {
      render::PcOptions o{p.step};
      o.clip = q.clip;
      return recon::render_pc(*p.volume, q.camera, q.width, q.height, o, q.control,
                              p.occupancy.get());
    });
  }
  using Method::cast;
  render::CertifiedRay cast(const Prepared& prepared, const render::Ray& ray, double, render::Rule,
                            const render::ClipRegion& clip) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(clip);
    render::PcOptions o{p.step};
    o.clip = clip;
    const render::PcResult r = recon::cast_pc(*p.volume, ray, o);
    return uncertified(r.intensity, r.transparency);
  }

 private:
  bool resampled_;
};

class BracketMethod : public Method {
 public:
  enum class Kind { aeb, ftb };
  BracketMethod(MethodInfo info, Kind kind, bool resampled)
      : Method(std::move(info)), kind_(kind), resampled_(resampled) {}
  std::unique_ptr<Prepared> prepare(const Scene& scene, const MethodSpec& spec,
                                    const MethodDefaults& defaults) const override {
    return prepare_rect(scene, spec, defaults, resampled_, [](PreparedRect& p) {
      p.hierarchy = std::make_unique<recon::RectHierarchy>(*p.volume);
      p.memory_bytes += p.hierarchy->memory_bytes();
    });
  }
  MethodImage render(const Prepared& prepared, const RenderRequest& q) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(q.clip);
    if (q.progressive && kind_ == Kind::aeb) {
      recon::ProgressiveOptions o;
      o.relative = q.progressive->relative;
      o.start_relative = q.progressive->start_relative;
      o.factor = q.progressive->factor;
      o.aeb.rule = q.rule;
      o.aeb.clip = q.clip;
      return timed([&](render::RenderStats& stats) {
        render::Image last = recon::render_progressive(
            *p.hierarchy, q.camera, q.width, q.height, o,
            [&](const render::Image& image, int pass, double tolerance,
                const render::RenderStats& pass_stats) {
              stats = pass_stats;
              return !q.progressive->on_pass ||
                     q.progressive->on_pass(image, pass, tolerance, pass_stats);
            },
            q.control);
        return last;
      });
    }
    check_tolerance(*this, q.tolerance);
    return timed([&](render::RenderStats& stats) {
      if (kind_ == Kind::ftb) {
        recon::FtbOptions f{q.tolerance};
        f.clip = q.clip;
        return recon::render_ftb(*p.hierarchy, q.camera, q.width, q.height, f, &stats, q.control);
      }
      recon::AebOptions o;
      o.tolerance = q.tolerance;
      o.rule = q.rule;
      o.clip = q.clip;
      return recon::render_aeb(*p.hierarchy, q.camera, q.width, q.height, o, &stats, q.control);
    });
  }
  using Method::cast;
  render::CertifiedRay cast(const Prepared& prepared, const render::Ray& ray, double tolerance,
                            render::Rule, const render::ClipRegion& clip) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(clip);
    check_tolerance(*this, tolerance);
    if (kind_ == Kind::ftb) {
      recon::FtbOptions f{tolerance};
      f.clip = clip;
      return recon::cast_ftb(*p.hierarchy, ray, f);
    }
    recon::AebOptions o;
    o.tolerance = tolerance;
    o.clip = clip;
    return recon::cast_aeb(*p.hierarchy, ray, o);
  }
  double anchor_tolerance(const Prepared& prepared, const RenderRequest& q,
                          double relative) const override {
    const auto& p = as<PreparedRect>(prepared);
    check_clip(q.clip);
    return recon::relative_tolerance(*p.volume, q.camera, q.width, q.height, relative, q.rule, 16,
                                     q.clip);
  }

 private:
  Kind kind_;
  bool resampled_;
};

// ---- cylindrical methods ----

std::unique_ptr<PreparedCyl> cyl_volume_of(const Scene& scene) {
  auto p = std::make_unique<PreparedCyl>();
  p->volume = &scene.cylindrical();
  p->field = &scene.field();
  p->memory_bytes = cyl_bytes(*p->volume);
  return p;
}

class CylMethod : public Method {
 public:
  enum class Kind { cylpc, cylcp, cylaeb, cylmip, cylmip_steps, splat };
  CylMethod(MethodInfo info, Kind kind) : Method(std::move(info)), kind_(kind) {}

  std::unique_ptr<Prepared> prepare(const Scene& scene, const MethodSpec& spec,
                                    const MethodDefaults& defaults) const override {
    auto p = cyl_volume_of(scene);
    const auto start = Clock::now();
    switch (kind_) {
      case Kind::cylpc:
        p->pc.step = cyl_step(spec, defaults, *p->volume);
        check_steps_per_ray(*this, p->pc.step, longest_path(*p->volume));
        p->pc.cutoff = spec.knob("cutoff", p->pc.cutoff);
        break;
      case Kind::cylmip_steps:
        p->pc.step = cyl_step(spec, defaults, *p->volume);
        check_steps_per_ray(*this, p->pc.step, longest_path(*p->volume));
        break;
      case Kind::cylaeb:
        p->hierarchy = std::make_unique<recon::CylHierarchy>(*p->volume);
        p->memory_bytes += p->hierarchy->memory_bytes();
        break;
      case Kind::splat:
        p->splat.overlap = spec.knob("overlap", p->splat.overlap);
        p->splat.hierarchical = spec.knob("hierarchical", p->splat.hierarchical ? 1 : 0) != 0;
        p->splat.merge_sd_px = spec.knob("merge", p->splat.merge_sd_px);
        p->splat.validate();
        break;
      case Kind::cylcp:
      case Kind::cylmip:
        break;
    }
    p->seconds = seconds_since(start);
    return p;
  }

  MethodImage render(const Prepared& prepared, const RenderRequest& q) const override {
    const auto& p = as<PreparedCyl>(prepared);
    check_clip(q.clip);  // every cylindrical method honours it
    if (info().certified) check_tolerance(*this, q.tolerance);
    render::PcOptions pc = p.pc;
    pc.clip = q.clip;
    return timed([&](render::RenderStats& stats) -> render::Image {
      const recon::CylField& f = *p.field;
      switch (kind_) {
        case Kind::cylpc:
          return recon::render_cylpc(f, q.camera, q.width, q.height, pc, q.control);
        case Kind::cylcp: {
          recon::CylCpOptions o;
          o.tolerance = q.tolerance;
          o.clip = q.clip;
          return recon::render_cylcp(f, q.camera, q.width, q.height, o, &stats, q.control);
        }
        case Kind::cylaeb: {
          recon::CylAebOptions o{q.tolerance};
          o.clip = q.clip;
          return recon::render_cylaeb(f, *p.hierarchy, q.camera, q.width, q.height, o, &stats,
                                      q.control);
        }
        case Kind::cylmip: {
          recon::CylMipOptions o;
          o.tolerance = q.tolerance;
          o.clip = q.clip;
          return recon::render_cylmip(f, q.camera, q.width, q.height, o, &stats, q.control);
        }
        case Kind::cylmip_steps:
          return recon::render_cylmip_steps(f, q.camera, q.width, q.height, p.pc.step, q.control,
                                            q.clip);
        case Kind::splat: {
          recon::SplatOptions o = p.splat;
          o.clip = q.clip;
          return recon::render_splat(*p.volume, q.camera, q.width, q.height, o, nullptr, q.control);
        }
      }
      throw InternalError("CylMethod: unknown kind");
    });
  }

  using Method::cast;
  render::CertifiedRay cast(const Prepared& prepared, const render::Ray& ray, double tolerance,
                            render::Rule, const render::ClipRegion& clip) const override {
    const auto& p = as<PreparedCyl>(prepared);
    check_clip(clip);
    if (info().certified) check_tolerance(*this, tolerance);
    const recon::CylField& f = *p.field;
    switch (kind_) {
      case Kind::cylpc: {
        render::PcOptions o = p.pc;
        o.clip = clip;
        const render::PcResult r = recon::cast_cylpc(f, ray, o);
        return uncertified(r.intensity, r.transparency);
      }
      case Kind::cylcp: {
        recon::CylCpOptions o;
        o.tolerance = tolerance;
        o.clip = clip;
        return recon::cast_cylcp(f, ray, o);
      }
      case Kind::cylaeb: {
        recon::CylAebOptions o{tolerance};
        o.clip = clip;
        return recon::cast_cylaeb(f, *p.hierarchy, ray, o);
      }
      case Kind::cylmip: {
        recon::CylMipOptions o;
        o.tolerance = tolerance;
        o.clip = clip;
        return recon::cast_cylmip(f, ray, o);
      }
      case Kind::cylmip_steps:
        return uncertified(recon::cast_cylmip_steps(f, ray, p.pc.step, clip), 1);
      case Kind::splat:
        break;
    }
    throw InputError(info().name + " renders whole images only (no single rays)");
  }

  double anchor_tolerance(const Prepared& prepared, const RenderRequest& q,
                          double relative) const override {
    const auto& p = as<PreparedCyl>(prepared);
    check_clip(q.clip);
    if (kind_ == Kind::cylmip)
      return recon::cylmip_relative_tolerance(*p.field, q.camera, q.width, q.height, relative,
                                              q.control, q.clip);
    if (kind_ == Kind::cylcp || kind_ == Kind::cylaeb)
      // Both anchor on cylcp: the comparison's references share one tolerance rule.
      return recon::cylcp_relative_tolerance(*p.field, q.camera, q.width, q.height, relative,
                                             q.control, q.clip);
    return Method::anchor_tolerance(prepared, q, relative);
  }

 private:
  Kind kind_;
};

MethodInfo info(std::string name, std::string family, std::string summary, GridKind grid, Mode mode,
                std::string certified_for, std::vector<KnobSchema> knobs, bool clips = false) {
  MethodInfo i;
  i.clips = clips;
  i.name = std::move(name);
  i.family = std::move(family);
  i.summary = std::move(summary);
  i.grid = grid;
  i.mode = mode;
  i.certified = !certified_for.empty();
  i.certified_for = std::move(certified_for);
  i.knobs = std::move(knobs);
  // Ray by ray: the rectilinear casters and the native cylindrical ones (resampling and
  // splatting are whole-image methods; MIP has no ray contract on the command line).
  i.single_rays = grid == GridKind::rectilinear || i.family == "native cylindrical ray casting";
  return i;
}

MethodRegistry make_builtin() {
  MethodRegistry r;
  const auto cyl = GridKind::cylindrical, rect = GridKind::rectilinear;
  const auto comp = Mode::composite, mip = Mode::mip;
  using CK = CylMethod::Kind;
  // The comparison's methods, in the order it lists them.
  r.add(std::make_unique<CpMethod>(
      info("resample-cp", "resampling", "resample onto a rectilinear grid, then certified cp", cyl,
           comp, "resampled", {spacing_knob(), rel_tol_knob()}, true),
      true));
  r.add(std::make_unique<BracketMethod>(
      info("resample-aeb", "resampling",
           "resample onto a rectilinear grid, then certified adaptive error bracketing", cyl, comp,
           "resampled", {spacing_knob(), rel_tol_knob()}, true),
      BracketMethod::Kind::aeb, true));
  r.add(std::make_unique<PcMethod>(
      info("resample-pc", "resampling", "resample onto a rectilinear grid, then plain pc", cyl,
           comp, "", {spacing_knob(), step_fraction_knob("the spacing")}, true),
      true));
  r.add(std::make_unique<CylMethod>(
      info("splat", "splatting", "elliptical Gaussian splatting of the cylindrical samples", cyl,
           comp, "",
           {{"overlap", KnobRange::overlap, "0.6", "kernel overlap fraction"},
            {"hierarchical", KnobRange::boolean, "0", "merge distant kernels"},
            {"merge", KnobRange::positive, "0.5", "hierarchical: largest merged footprint, px"}},
           true),
      CK::splat));
  r.add(std::make_unique<CylMethod>(
      info("cylpc", "native cylindrical ray casting",
           "even steps, trilinear (r, y, phi) samples, exact empty-space skipping", cyl, comp, "",
           {step_fraction_knob("min(dr, dy)"),
            {"cutoff", KnobRange::half_open_unit, "0 (never)",
             "early ray termination below this transparency"}},
           true),
      CK::cylpc));
  r.add(std::make_unique<CylMethod>(
      info("cylcp", "native cylindrical ray casting",
           "certified per cell piece (Taylor models and the certified rules)", cyl, comp,
           "cylindrical", {rel_tol_knob()}, true),
      CK::cylcp));
  r.add(std::make_unique<CylMethod>(
      info("cylaeb", "native cylindrical ray casting",
           "certified adaptive error bracketing over a hierarchy of the cylindrical cells", cyl,
           comp, "cylindrical", {rel_tol_knob()}, true),
      CK::cylaeb));
  r.add(std::make_unique<CylMethod>(
      info("cylmip", "maximum-intensity projection",
           "certified maximum of the speckle-reduced echo along each ray", cyl, mip, "cylindrical",
           {rel_tol_knob()}, true),
      CK::cylmip));
  r.add(std::make_unique<CylMethod>(info("cylmip-steps", "maximum-intensity projection",
                                         "largest value at the midpoints of even steps", cyl, mip,
                                         "", {step_fraction_knob("min(dr, dy)")}, true),
                                    CK::cylmip_steps));
  // Rectilinear volumes (.vti).
  r.add(std::make_unique<CpMethod>(
      info("cp", "rectilinear ray casting",
           "controlled precision: every cell segment certified, the exact ray's interval", rect,
           comp, "rectilinear", {rel_tol_knob()}, true),
      false));
  auto aeb = info("aeb", "rectilinear ray casting",
                  "certified adaptive error bracketing over a hierarchy of the volume", rect, comp,
                  "rectilinear", {rel_tol_knob()}, true);
  aeb.progressive = true;
  r.add(std::make_unique<BracketMethod>(aeb, BracketMethod::Kind::aeb, false));
  r.add(std::make_unique<BracketMethod>(
      info("ftb", "rectilinear ray casting",
           "certified front-to-back over the hierarchy (the thesis's baseline)", rect, comp,
           "rectilinear", {rel_tol_knob()}, true),
      BracketMethod::Kind::ftb, false));
  r.add(std::make_unique<PcMethod>(
      info("pc", "rectilinear ray casting", "plain piecewise-constant marching", rect, comp, "",
           {{"step", KnobRange::positive, "half the smallest grid spacing", "world step length"}},
           true),
      false));
  return r;
}

}  // namespace

// ---- Scene ----

Scene::Scene(const grid::CylindricalVolume& volume) : cylindrical_(&volume) {}
Scene::Scene(const grid::RectVolume& volume) : rectilinear_(&volume) {}
Scene::~Scene() = default;

const grid::CylindricalVolume& Scene::cylindrical() const {
  ECHO4D_CHECK_MSG(cylindrical_ != nullptr, "a cylindrical method was given a rectilinear volume");
  return *cylindrical_;
}

const grid::RectVolume& Scene::rectilinear() const {
  ECHO4D_CHECK_MSG(rectilinear_ != nullptr, "a rectilinear method was given a cylindrical volume");
  return *rectilinear_;
}

Eigen::AlignedBox3d Scene::bounds() const {
  return cylindrical_ ? recon::cylindrical_bounds(cylindrical_->grid()) : rectilinear_->bounds();
}

const recon::CylField& Scene::field() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!field_) field_ = std::make_unique<recon::CylField>(cylindrical());
  return *field_;
}

Scene::Resampled Scene::resampled(double spacing_mm) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = resampled_.find(spacing_mm);
  if (it == resampled_.end()) {
    const auto start = Clock::now();
    Resampled r;
    r.volume = std::make_shared<const grid::RectVolume>(
        recon::resample_to_rectilinear(cylindrical(), recon::ResampleOptions{spacing_mm}));
    r.seconds = seconds_since(start);
    it = resampled_.emplace(spacing_mm, std::move(r)).first;
  }
  return it->second;
}

// ---- Method ----

MethodSpec Method::parse(const std::string& text) const {
  return parse_knobs(text, info_.name, info_.knobs);
}

void Method::check_clip(const render::ClipRegion& clip) const {
  if (clip.active() && !info_.clips)
    throw InputError(info_.name + " does not support a cut-away (--crop, --clip)");
}

double Method::anchor_tolerance(const Prepared&, const RenderRequest&, double) const {
  throw InternalError(info_.name + " is not certified: it has no tolerance to anchor");
}

// ---- MethodRegistry ----

const MethodRegistry& MethodRegistry::builtin() {
  static const MethodRegistry registry = make_builtin();
  return registry;
}

void MethodRegistry::add(std::unique_ptr<Method> method) {
  ECHO4D_CHECK_MSG(find(method->info().name) == nullptr,
                   "method " << method->info().name << " registered twice");
  methods_.push_back(std::move(method));
}

const Method* MethodRegistry::find(const std::string& name) const {
  for (const auto& m : methods_)
    if (m->info().name == name) return m.get();
  return nullptr;
}

std::pair<const Method*, MethodSpec> MethodRegistry::parse(const std::string& text) const {
  std::string family = text.substr(0, text.find(':'));
  // `resample` alone (the thesis's name for method 1) means resampling then the certified
  // rectilinear caster; the spec keeps its text for labels and file names.
  if (family == "resample") family = "resample-cp";
  const Method* m = find(family);
  if (!m) {
    std::vector<std::string> all;
    for (const auto& method : methods_) all.push_back(method->info().name);
    throw InputError("method '" + text + "': unknown method '" + family +
                     "' (known: " + join_names(all) + ")");
  }
  MethodSpec spec = m->parse(text);
  spec.family = family;
  return {m, spec};
}

std::vector<const Method*> MethodRegistry::methods() const {
  std::vector<const Method*> out;
  for (const auto& m : methods_) out.push_back(m.get());
  return out;
}

std::vector<const Method*> MethodRegistry::methods(GridKind grid, Mode mode) const {
  std::vector<const Method*> out;
  for (const auto& m : methods_)
    if (m->info().grid == grid && m->info().mode == mode) out.push_back(m.get());
  return out;
}

std::vector<std::string> MethodRegistry::names(GridKind grid, Mode mode) const {
  std::vector<std::string> out;
  for (const Method* m : methods(grid, mode)) out.push_back(m->info().name);
  return out;
}

std::string MethodRegistry::help(GridKind grid) const {
  std::string out;
  for (const auto& m : methods_) {
    const MethodInfo& i = m->info();
    if (i.grid != grid) continue;
    out += "  " + i.name + (i.mode == Mode::mip ? " (mip mode)" : "") + ": " + i.summary +
           (i.certified ? " [certified]" : "") + "\n";
    for (const KnobSchema& k : i.knobs)
      out += "      " + k.name + "=VALUE  " + k.help + k.range_text() + "; default " +
             k.default_text + "\n";
  }
  return out;
}

render::Ray user_ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) {
  for (int a = 0; a < 3; ++a)
    if (!(std::fabs(origin[a]) <= grid::kMaxCoordinate))
      throw InputError("\"origin\"[" + std::to_string(a) + "] must be a finite number within ±" +
                       grid::kMaxCoordinateText + " (the coordinate limit of every volume)");
  const double largest = direction.cwiseAbs().maxCoeff();
  if (!(largest > 0) || !std::isfinite(largest))
    throw InputError("\"direction\" must be a finite non-zero vector");
  int exponent = 0;
  std::frexp(largest, &exponent);
  const Eigen::Vector3d scaled(std::ldexp(direction[0], -exponent),
                               std::ldexp(direction[1], -exponent),
                               std::ldexp(direction[2], -exponent));
  render::Ray ray;
  ray.origin = origin;
  ray.direction = scaled / scaled.norm();
  return ray;
}

std::string join_names(const std::vector<std::string>& names) {
  std::string list;
  for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
  return list;
}

}  // namespace echo4d::methods
