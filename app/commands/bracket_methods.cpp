#include "app/commands/bracket_methods.h"

#include <chrono>
#include <cstdio>

#include "app/commands/json_lines.h"
#include "recon/rectilinear/rect_raycast.h"
#include "render/util/error.h"

namespace echo4d::cli {
namespace {

const char* method_name(BracketMethod m) {
  return m == BracketMethod::aeb ? "aeb" : "ftb";
}

void report_hierarchy(BracketMethod method, const recon::RectHierarchy& hierarchy,
                      const grid::RectVolume& volume, double seconds) {
  std::fprintf(
      stderr, "render: %s hierarchy %.1f MB (%.2f bytes per voxel) built in %.2f s\n",
      method_name(method), static_cast<double>(hierarchy.memory_bytes()) / 1e6,
      static_cast<double>(hierarchy.memory_bytes()) / static_cast<double>(volume.sample_count()),
      seconds);
}

}  // namespace

std::optional<BracketMethod> parse_bracket_method(const std::string& name) {
  if (name == "aeb") return BracketMethod::aeb;
  if (name == "ftb") return BracketMethod::ftb;
  return std::nullopt;
}

BracketCaster::BracketCaster(const grid::RectVolume& volume, BracketMethod method, double tolerance)
    : hierarchy_(std::make_unique<recon::RectHierarchy>(volume)),
      method_(method),
      tolerance_(tolerance) {
  if (!(tolerance > 0)) throw InputError("--tol must be > 0");
}

BracketCaster::~BracketCaster() = default;

std::string BracketCaster::json_fields(const render::Ray& ray) const {
  render::CertifiedRay r;
  if (method_ == BracketMethod::aeb) {
    recon::AebOptions options;
    options.tolerance = tolerance_;
    r = recon::cast_aeb(*hierarchy_, ray, options);
  } else {
    r = recon::cast_ftb(*hierarchy_, ray, recon::FtbOptions{tolerance_});
  }
  return certified_ray_fields(r.intensity, r.transparency, r.met, r.quadratures, r.refinements);
}

render::Image render_bracketed(const grid::RectVolume& volume, const render::Camera& camera,
                               int width, int height, BracketMethod method, double tolerance,
                               double relative, render::Rule rule) {
  const auto start = std::chrono::steady_clock::now();
  const auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  const recon::RectHierarchy hierarchy(volume);
  report_hierarchy(method, hierarchy, volume, seconds());
  if (relative > 0) {
    tolerance = recon::relative_tolerance(volume, camera, width, height, relative, rule);
    if (!(tolerance > 0))
      throw InputError(
          "--rel-tol: no pixel is certifiably brighter than 0 (an empty view?); "
          "use --tol for an absolute tolerance");
    std::fprintf(stderr, "render: --rel-tol %g -> absolute tolerance %.6g (%.2f s)\n", relative,
                 tolerance, seconds());
  }
  render::RenderStats stats;
  render::Image image;
  render::RenderControl bar;
  bar.progress_bar = true;
  if (method == BracketMethod::aeb) {
    recon::AebOptions options;
    options.tolerance = tolerance;
    options.rule = rule;
    image = recon::render_aeb(hierarchy, camera, width, height, options, &stats, bar);
  } else {
    image = recon::render_ftb(hierarchy, camera, width, height, recon::FtbOptions{tolerance},
                              &stats, bar);
  }
  std::fprintf(stderr,
               "render: %s %dx%d tolerance %.6g: widest interval %.6g, %ld pixels not met, "
               "%ld quadratures, %ld refinements, brightest lower bound %.6g (%.2f s)\n",
               method_name(method), width, height, tolerance, stats.widest_error,
               stats.unmet_pixels, stats.quadratures, stats.refinements, stats.brightest_lower,
               seconds());
  return image;
}

render::Image render_bracketed_progressive(const grid::RectVolume& volume,
                                           const render::Camera& camera, int width, int height,
                                           double relative, double start_relative, double factor,
                                           render::Rule rule, const ProgressivePass& on_pass) {
  const auto start = std::chrono::steady_clock::now();
  const auto seconds = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  const recon::RectHierarchy hierarchy(volume);
  report_hierarchy(BracketMethod::aeb, hierarchy, volume, seconds());
  // render_progressive falls back to an absolute tolerance when no pixel is certifiably bright;
  // the command line promises a relative one, so refuse such a view up front (the check is a
  // pc pass and a few cp rays: small beside the image).
  if (!(recon::relative_tolerance(volume, camera, width, height, 1.0, rule) > 0))
    throw InputError(
        "--rel-tol: no pixel is certifiably brighter than 0 (an empty view?); "
        "use --tol for an absolute tolerance");
  recon::ProgressiveOptions options;
  options.relative = relative;
  options.start_relative = start_relative;
  options.factor = factor;
  options.aeb.rule = rule;
  return recon::render_progressive(
      hierarchy, camera, width, height, options,
      [&](const render::Image& pass_image, int pass, double tolerance,
          const render::RenderStats& stats) {
        std::fprintf(stderr,
                     "render: aeb pass %d tolerance %.17g: widest interval %.6g, %ld pixels not "
                     "met, %ld pixels refined (%ld resumed), %ld quadratures (%.2f s)\n",
                     pass, tolerance, stats.widest_error, stats.unmet_pixels, stats.rays,
                     stats.resumed, stats.quadratures, seconds());
        on_pass(pass_image, pass, tolerance);
        return true;
      });
}

}  // namespace echo4d::cli
