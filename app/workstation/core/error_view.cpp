#include "app/workstation/core/error_view.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "render/util/error.h"

namespace echo4d::workstation {

const char* panel_view_name(PanelView view) {
  switch (view) {
    case PanelView::image:
      return "image";
    case PanelView::width:
      return "width";
    case PanelView::difference:
      return "difference";
  }
  return "image";
}

double grey_level(double brightest) {
  return brightest > 0 ? brightest / 255.0 : 1.0;
}

ErrorSummary summarize_errors(std::vector<double> errors) {
  ErrorSummary s;
  if (errors.empty()) return s;
  double sum = 0;
  for (const double e : errors) sum += e;
  s.max = *std::max_element(errors.begin(), errors.end());
  s.mean = sum / static_cast<double>(errors.size());
  // compare.cpp's measure_errors: the k-th smallest, k = min(n − 1, ⌊0.99 n⌋).
  const std::size_t k = std::min(
      errors.size() - 1, static_cast<std::size_t>(0.99 * static_cast<double>(errors.size())));
  std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(k), errors.end());
  s.p99 = errors[k];
  return s;
}

namespace {

ErrorField summarized(ErrorField f) {
  const ErrorSummary s = summarize_errors(f.values);
  f.max = s.max;
  f.mean = s.mean;
  f.p99 = s.p99;
  return f;
}

}  // namespace

ErrorField width_field(const render::Image& image, double grey) {
  ECHO4D_CHECK(image.has_layer("lower") && image.has_layer("upper"));
  const auto& lo = image.layer("lower");
  const auto& hi = image.layer("upper");
  ErrorField f;
  f.kind = PanelView::width;
  f.width = image.width();
  f.height = image.height();
  f.grey = grey;
  f.values.resize(lo.size());
  for (std::size_t n = 0; n < lo.size(); ++n)
    f.values[n] = (static_cast<double>(hi[n]) - lo[n]) / grey;
  return summarized(std::move(f));
}

ErrorField difference_field(const render::Image& image, const render::Image& reference,
                            double grey) {
  ECHO4D_CHECK(image.width() == reference.width() && image.height() == reference.height());
  const auto& est = image.layer("estimate");
  const auto& ref = reference.layer("estimate");
  ErrorField f;
  f.kind = PanelView::difference;
  f.width = image.width();
  f.height = image.height();
  f.grey = grey;
  f.values.resize(est.size());
  // measure_errors' expression, term for term.
  for (std::size_t n = 0; n < est.size(); ++n)
    f.values[n] = std::fabs(static_cast<double>(est[n]) - ref[n]) / grey;
  return summarized(std::move(f));
}

const std::array<Rgb, 256>& error_colours() {
  // "Hot": black to red (r = 3i), red to yellow (g), yellow to white (b); every entry distinct.
  static const std::array<Rgb, 256> colours = [] {
    std::array<Rgb, 256> c{};
    for (int i = 0; i < 256; ++i) {
      const auto r = static_cast<std::uint8_t>(std::min(255, 3 * i));
      const auto g = static_cast<std::uint8_t>(std::clamp(3 * (i - 85), 0, 255));
      const auto b = static_cast<std::uint8_t>(std::clamp(3 * (i - 170), 0, 255));
      c[static_cast<std::size_t>(i)] = {r, g, b};
    }
    return c;
  }();
  return colours;
}

int error_colour_index(double value, double top) {
  if (!std::isfinite(value) || !(top > 0) || !std::isfinite(top)) return 0;
  return static_cast<int>(std::clamp(std::lround(255.0 * value / top), 0L, 255L));
}

std::optional<int> error_colour_inverse(Rgb colour) {
  const std::array<Rgb, 256>& c = error_colours();
  const auto it = std::find(c.begin(), c.end(), colour);
  if (it == c.end()) return std::nullopt;
  return static_cast<int>(it - c.begin());
}

double error_scale_top(const ErrorField& field) {
  return field.max > 0 && std::isfinite(field.max) ? field.max : 1.0;
}

PixelReadout read_pixel(const render::Image& image, int x, int y, double grey,
                        const ErrorField* field) {
  ECHO4D_CHECK(x >= 0 && y >= 0 && x < image.width() && y < image.height());
  PixelReadout r;
  r.x = x;
  r.y = y;
  r.grey = grey;
  r.estimate = image.at("estimate", x, y);
  if (image.has_layer("lower") && image.has_layer("upper")) {
    r.lower = image.at("lower", x, y);
    r.upper = image.at("upper", x, y);
  }
  if (field) {
    ECHO4D_CHECK(field->width == image.width() && field->height == image.height());
    r.kind = field->kind;
    r.error_grey = field->at(x, y);
  }
  return r;
}

std::string readout_text(const PixelReadout& r) {
  char text[400];
  int n = std::snprintf(text, sizeof text, "(%d, %d): estimate %.6g = %.4g grey", r.x, r.y,
                        r.estimate, r.estimate / r.grey);
  if (r.lower && r.upper && n > 0 && n < static_cast<int>(sizeof text))
    n += std::snprintf(text + n, sizeof text - static_cast<std::size_t>(n),
                       " in [%.6g, %.6g] = [%.4g, %.4g] grey", *r.lower, *r.upper,
                       *r.lower / r.grey, *r.upper / r.grey);
  if (r.error_grey && n > 0 && n < static_cast<int>(sizeof text))
    std::snprintf(text + n, sizeof text - static_cast<std::size_t>(n), "; %s %.4g grey (%.6g)",
                  r.kind == PanelView::width ? "width" : "|this - reference|", *r.error_grey,
                  *r.error_grey * r.grey);
  return text;
}

}  // namespace echo4d::workstation
