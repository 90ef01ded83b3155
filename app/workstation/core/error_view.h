// Where each method is wrong (issue 16): a panel's error view. For a certified image its width
// (upper − lower per pixel: where the certificate is loose), for any image its distance to the
// reference panel's (|estimate − reference estimate| per pixel), both in grey levels of the
// reference's scale — one grey level is the reference image's brightest estimate / 255, the unit
// of `echo4d compare`'s report.json (app/pipeline/compare.cpp: PhaseOutcome::grey_level and
// measure_errors, whose numbers these are: the same arithmetic in the same order, so a panel's
// maximum and 99th percentile are the report's max_error_grey and p99_error_grey). The colour
// map the window paints an error field with, and the readout under the cursor, are here too:
// pure functions of finished images, tested without widgets.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "render/image.h"

namespace echo4d::workstation {

// What a panel shows: its image, the width of its certified intervals, or its difference to the
// reference panel's image.
enum class PanelView { image, width, difference };
const char* panel_view_name(PanelView view);  // "image", "width", "difference"

// The intensity of one grey level for a reference whose brightest estimate is `brightest`
// (render::brightest): brightest / 255, or 1 when the reference has no positive pixel
// (compare_phase's rule).
double grey_level(double brightest);

// A field of errors in grey levels, row by row, with its summary (compare's measure_errors:
// max, mean, and the 99th percentile as the k-th smallest, k = min(n − 1, ⌊0.99 n⌋)).
struct ErrorField {
  PanelView kind = PanelView::width;
  int width = 0, height = 0;
  double grey = 1;             // the intensity of one grey level the values are measured in
  std::vector<double> values;  // grey levels, width × height, row by row
  double max = 0, mean = 0, p99 = 0;
  double at(int x, int y) const {
    return values[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                  static_cast<std::size_t>(x)];
  }
};

struct ErrorSummary {
  double max = 0, mean = 0, p99 = 0;
};
// Of any non-empty list of errors (all zero for an empty one).
ErrorSummary summarize_errors(std::vector<double> errors);

// (upper − lower) / grey per pixel. The image must have layers "lower" and "upper"
// (ECHO4D_CHECK).
ErrorField width_field(const render::Image& image, double grey);
// |estimate − reference estimate| / grey per pixel; the images must be of one size
// (ECHO4D_CHECK).
ErrorField difference_field(const render::Image& image, const render::Image& reference,
                            double grey);

// The colour map of the error view: 256 colours from black through red and yellow to white
// (each distinct, brighter as the error grows), index = round(255 · value / top) clamped to
// [0, 255] (non-finite: 0), so a value is read back from a pixel's colour to within top / 510.
struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb&) const = default;
};
const std::array<Rgb, 256>& error_colours();
int error_colour_index(double value, double top);
// The index whose colour this is, if any.
std::optional<int> error_colour_inverse(Rgb colour);
// The value shown at the top of the colour bar: the field's maximum (1 grey level for a field of
// zeros, so the bar still has a scale).
double error_scale_top(const ErrorField& field);

// The values under the cursor: a pixel's estimate, its interval where the image is certified,
// and the error there when an error field is shown, raw and in grey levels.
struct PixelReadout {
  int x = 0, y = 0;
  double estimate = 0;
  std::optional<double> lower, upper;
  std::optional<double> error_grey;  // the error field's value there (grey levels)
  PanelView kind = PanelView::image;
  double grey = 1;  // one grey level of the reference's scale
};
// `field`, when given, must be of the image's size. (x, y) must be inside the image.
PixelReadout read_pixel(const render::Image& image, int x, int y, double grey,
                        const ErrorField* field = nullptr);
// "(x, y): estimate 0.0123 = 45.6 grey in [0.012, 0.0125] = [44.9, 46.1] grey; width 1.2 grey
// (0.000324)".
std::string readout_text(const PixelReadout& readout);

}  // namespace echo4d::workstation
