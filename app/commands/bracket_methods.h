// Issue 5's certified hierarchical methods for the `ray` and `render` commands: `aeb` (adaptive
// error bracketing) and `ftb` (the certified front-to-back baseline), with the same contract as
// `cp` (--tol absolute, or --rel-tol for images). The commands parse their options and call
// these; the hierarchy over the volume is built once per invocation.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "recon/grid/rect_volume.h"
#include "recon/rectilinear/rect_aeb.h"
#include "render/camera.h"
#include "render/image.h"

namespace echo4d::cli {

enum class BracketMethod { aeb, ftb };

// "aeb" or "ftb"; nullopt for any other method name.
std::optional<BracketMethod> parse_bracket_method(const std::string& name);

class BracketCaster {
 public:
  // The volume must outlive the caster. tolerance > 0 (absolute).
  BracketCaster(const grid::RectVolume& volume, BracketMethod method, double tolerance);
  ~BracketCaster();
  // The JSON fields after the id for one ray, starting with ", ": estimate, lower, upper,
  // transparency (+ _lower, _upper), met, quadratures (rule applications), segments
  // (refinements: splits and quadrature steps). Thread-safe.
  std::string json_fields(const render::Ray& ray) const;

 private:
  std::unique_ptr<recon::RectHierarchy> hierarchy_;
  BracketMethod method_;
  double tolerance_;
};

// Renders with aeb or ftb to `tolerance` (absolute), or, if relative > 0, to relative × a
// certified lower bound of the brightest pixel (as `render --method cp --rel-tol`). Prints the
// tolerance and statistics to stderr. Throws InputError if relative > 0 and no pixel is
// certifiably bright.
render::Image render_bracketed(const grid::RectVolume& volume, const render::Camera& camera,
                               int width, int height, BracketMethod method, double tolerance,
                               double relative, render::Rule rule);

// Progressive aeb (recon::render_progressive, the interactive preview): pass 0 certifies every
// pixel to start_relative × the brightest pixel, each later pass divides the tolerance by
// `factor` and refines only the pixels still too wide, down to `relative`. After each pass
// `on_pass(image, pass, absolute tolerance)` gets the complete certified image; progress lines
// go to stderr. Returns the last pass's image. Throws InputError as render_bracketed.
using ProgressivePass = std::function<void(const render::Image&, int pass, double tolerance)>;
render::Image render_bracketed_progressive(const grid::RectVolume& volume,
                                           const render::Camera& camera, int width, int height,
                                           double relative, double start_relative, double factor,
                                           render::Rule rule, const ProgressivePass& on_pass);

}  // namespace echo4d::cli
