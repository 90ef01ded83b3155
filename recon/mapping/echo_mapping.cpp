#include "recon/mapping/echo_mapping.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <memory>
#include <numbers>
#include <optional>
#include <span>
#include <sstream>

#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {

void EchoMapping::validate() const {
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw InputError("echo mapping: " + what);
  };
  need(smoothing_passes >= 0 && smoothing_passes <= 50, "smoothing passes must be 0..50");
  need(std::isfinite(level) && level >= 0 && level <= 1, "level must be in [0, 1]");
  need(std::isfinite(shell_width_mm) && shell_width_mm > 0, "shell width must be > 0 mm");
  need(std::isfinite(transparency) && transparency > 0 && transparency < 1,
       "transparency must be in (0, 1)");
  need(std::isfinite(thickness_mm) && thickness_mm > 0, "thickness must be > 0 mm");
  need(std::isfinite(ambient) && ambient >= 0 && std::isfinite(diffuse) && diffuse >= 0 &&
           std::isfinite(specular) && specular >= 0 && std::isfinite(shininess) && shininess >= 0,
       "Phong coefficients must be finite and >= 0");
  need(light.allFinite() && light.norm() > 0, "light direction must be a nonzero vector");
  need(view.allFinite() && view.norm() > 0, "view direction must be a nonzero vector");
}

std::string EchoMapping::to_string() const {
  std::ostringstream os;
  os << "level=" << level << " shell=" << shell_width_mm << "mm T=" << transparency << " through "
     << thickness_mm << "mm, smoothing=" << smoothing_passes << ", Phong " << ambient << "/"
     << diffuse << "/" << specular << "^" << shininess << ", light (" << light.x() << ", "
     << light.y() << ", " << light.z() << ") fixed to the "
     << (light_frame == LightFrame::object ? "object" : "viewer");
  return os.str();
}

const std::vector<std::string>& EchoMapping::preset_names() {
  static const std::vector<std::string> names = {"myocardium", "translucent", "bright"};
  return names;
}

EchoMapping EchoMapping::preset(std::string_view name) {
  EchoMapping m;
  if (name == "myocardium") return m;
  if (name == "translucent") {
    m.level = 0.3;
    m.shell_width_mm = 3.0;
    m.transparency = 0.5;
    m.thickness_mm = 2.0;
    m.ambient = 0.4;
    m.diffuse = 0.6;
    return m;
  }
  if (name == "bright") {
    m.level = 0.55;
    m.shell_width_mm = 2.0;
    m.thickness_mm = 1.0;
    return m;
  }
  std::string known;
  for (const std::string& n : preset_names()) known += (known.empty() ? "" : ", ") + n;
  throw InputError("echo mapping: unknown preset '" + std::string(name) + "' (known: " + known +
                   ")");
}

namespace {

double parse_mapping_number(std::string_view key, std::string_view text) {
  const std::string s(text);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
    std::string msg = "echo mapping: ";
    msg += key;
    msg += "=";
    msg += s;
    msg += ": not a number";
    throw InputError(msg);
  }
  return v;
}

}  // namespace

void EchoMapping::apply(std::string_view spec) {
  std::size_t start = 0;
  while (start <= spec.size()) {
    const std::size_t end = std::min(spec.find(';', start), spec.size());
    const std::string_view pair = spec.substr(start, end - start);
    start = end + 1;
    if (pair.empty()) continue;
    const std::size_t eq = pair.find('=');
    if (eq == std::string_view::npos) {
      std::string msg = "echo mapping: '";
      msg += pair;
      msg += "' is not key=value";
      throw InputError(msg);
    }
    const std::string_view key = pair.substr(0, eq), value = pair.substr(eq + 1);
    auto number = [&] { return parse_mapping_number(key, value); };
    if (key == "level") {
      level = number();
    } else if (key == "shell") {
      shell_width_mm = number();
    } else if (key == "transparency") {
      transparency = number();
    } else if (key == "thickness") {
      thickness_mm = number();
    } else if (key == "smoothing") {
      const double v = number();
      if (v != std::floor(v) || v < 0 || v > 50)
        throw InputError("echo mapping: smoothing must be a whole number of passes 0..50");
      smoothing_passes = static_cast<int>(v);
    } else if (key == "ambient") {
      ambient = number();
    } else if (key == "diffuse") {
      diffuse = number();
    } else if (key == "specular") {
      specular = number();
    } else if (key == "shininess") {
      shininess = number();
    } else if (key == "light") {
      Eigen::Vector3d v;
      std::size_t from = 0;
      for (int c = 0; c < 3; ++c) {
        const std::size_t comma = value.find(',', from);
        const bool last = c == 2;
        if (last != (comma == std::string_view::npos))
          throw InputError("echo mapping: light must be x,y,z");
        v[c] = parse_mapping_number(key, value.substr(from, last ? value.npos : comma - from));
        from = comma + 1;
      }
      light = v;
    } else if (key == "lights") {
      if (value == "object") {
        light_frame = LightFrame::object;
      } else if (value == "viewer") {
        light_frame = LightFrame::viewer;
      } else {
        throw InputError("echo mapping: lights must be object or viewer");
      }
    } else {
      std::string msg = "echo mapping: unknown key '";
      msg += key;
      msg +=
          "' (known: level, shell, transparency, thickness, smoothing, ambient, diffuse, "
          "specular, shininess, light, lights)";
      throw InputError(msg);
    }
  }
  validate();
}

EchoMapping EchoMapping::for_view(const render::Camera& camera) const {
  EchoMapping m = *this;
  const Eigen::Vector3d towards_viewer = -camera.forward();
  if (light_frame == LightFrame::viewer)
    m.light = light.x() * camera.right() + light.y() * camera.up() + light.z() * towards_viewer;
  m.light_frame = LightFrame::object;
  m.view = towards_viewer;
  return m;
}

namespace {

using grid::CylindricalVolume;

// Levoy's isosurface opacity: 1 on the level set, falling linearly to 0 at a distance of
// shell_width (in mm, estimated as |f − level| / |∇f|) from it.
double levoy_opacity(double f, double gradient_norm, double level, double shell_width) {
  // Intensities are stored as float: a difference below float resolution of the normalised
  // scale is "on the level" (Levoy's f = f_v case), else a flat region would flicker to 0.
  constexpr double kOnLevel = 1e-6;
  const double df = std::fabs(f - level);
  if (gradient_norm <= 0) return df <= kOnLevel ? 1.0 : 0.0;
  const double a = 1.0 - df / (shell_width * gradient_norm);
  return a > 0 ? a : 0.0;
}

}  // namespace

Eigen::Vector3d cylindrical_gradient(const CylindricalVolume& volume, int f, int i, int j, int k) {
  const grid::CylindricalGrid& g = volume.grid();
  auto v = [&](int ii, int jj, int kk) { return static_cast<double>(volume.at(f, ii, jj, kk)); };
  const int j0 = std::max(j - 1, 0), j1 = std::min(j + 1, g.ny - 1);
  const double gy = j1 > j0 ? (v(i, j1, k) - v(i, j0, k)) / ((j1 - j0) * g.dy) : 0.0;
  if (g.nr < 2) return {0.0, gy, 0.0};
  if (i == 0) {
    // Least squares: f(dr, φ_k) − f(0) ≈ dr·(gx cos φ_k + gz sin φ_k) over the ring. With the
    // φ_k uniform over the full turn the normal equations are diagonal (for nphi >= 3).
    double sx = 0, sz = 0;
    for (int kk = 0; kk < g.nphi; ++kk) {
      const double d = v(1, j, kk) - v(0, j, kk), p = g.phi(kk);
      sx += d * std::cos(p);
      sz += d * std::sin(p);
    }
    const double scale = g.nphi >= 3 ? 2.0 / (g.nphi * g.dr) : 0.0;
    return {sx * scale, gy, sz * scale};
  }
  const int i1 = std::min(i + 1, g.nr - 1);
  const double gr = (v(i1, j, k) - v(i - 1, j, k)) / ((i1 - (i - 1)) * g.dr);
  const double gphi = (v(i, j, k + 1) - v(i, j, k - 1)) / (2.0 * g.dphi() * g.r(i));
  const double p = g.phi(k), c = std::cos(p), s = std::sin(p);
  // Radial unit vector (cos φ, 0, sin φ), tangential (−sin φ, 0, cos φ).
  return {gr * c - gphi * s, gy, gr * s + gphi * c};
}

std::array<int, 3> speckle_passes(const grid::CylindricalGrid& grid, int passes) {
  // n passes of [1 2 1]/4 have variance n/2 samples²: the same physical variance on a grid of
  // spacing Δ takes n·(reference/Δ)² passes.
  auto scaled = [&](double spacing) {
    const double n = passes * (kSpeckleReferenceMm / spacing) * (kSpeckleReferenceMm / spacing);
    return static_cast<int>(std::lround(std::min(n, 4096.0)));
  };
  return {scaled(grid.dr), scaled(grid.dy), passes};
}

namespace {

// The stages of a map share one progress total: each stage's loop reports its rows offset by the
// rows of the stages before it, to the caller's callback and to one bar for the whole map.
class Stages {
 public:
  Stages(const render::RenderControl& control, std::size_t total)
      : control_(control), total_(total) {
    if (control.progress_bar && Progress::enabled()) bar_.emplace(control.label, total);
  }
  // The control for a stage whose first row is row `offset` of the whole (its own bar off).
  render::RenderControl stage(std::size_t offset) {
    render::RenderControl c = control_.quiet();
    c.label = control_.label;
    if (control_.progress || bar_) {
      c.progress = [this, offset](std::size_t done, std::size_t) {
        if (bar_) bar_->advance();
        if (control_.progress) control_.progress(offset + done, total_);
      };
    }
    return c;
  }
  // A stage with nothing to do (no smoothing): its `rows` rows, which end at row `end`, count
  // as done.
  void skip(std::size_t end, std::size_t rows) {
    if (bar_) bar_->advance(rows);
    if (control_.progress) control_.progress(end, total_);
  }
  void finish() {
    if (bar_) bar_->finish();
  }
  const render::RenderControl& control() const { return control_; }

 private:
  const render::RenderControl& control_;
  std::size_t total_;
  std::optional<Progress> bar_;
};

// The speckle filter's passes of [1 2 1]/4 along r and y run one half-plane (nr × ny samples,
// r fastest) at a time, each half-plane's whole sequence of passes while it is in cache: every
// pass stays inside its half-plane except the axis sample's r pass, which averages the whole
// ring i = 1 (over every k). Those ring means are computed first (axis_ring_means), so the
// half-planes are then independent. Every sample goes through exactly the float expressions, in
// the order, of the pass-by-pass filter over the whole volume, so the result is the same to the
// bit.

// One r pass over a row of `count` samples from `a` to `o`: at the ends the missing neighbour is
// replaced by the sample itself; the axis sample (i = 0) has the whole ring i = 1 as its radial
// neighbours: 0.5·v + 0.5·ring_mean (the same for every k, so the axis stays one point per j).
// `count` < 2 only on a grid with a single radius.
void r_row(const float* a, float* o, std::size_t count, float ring_mean) {
  if (count < 2) {
    o[0] = 0.25f * a[0] + 0.5f * a[0] + 0.25f * a[0];
    return;
  }
  o[0] = 0.5f * a[0] + 0.5f * ring_mean;
  for (std::size_t i = 1; i + 1 < count; ++i)
    o[i] = 0.25f * a[i - 1] + 0.5f * a[i] + 0.25f * a[i + 1];
  o[count - 1] = 0.25f * a[count - 2] + 0.5f * a[count - 1] + 0.25f * a[count - 1];
}

// One pass index of the filter on one half-plane, in place: the r pass (if do_r; axis means
// ring_mean[j]) and then the y pass (if do_y) of `ny` rows of `count` samples, `stride` apart.
// One sweep over the rows through three row buffers (`rows`): row j of the y pass needs the
// r-filtered rows j − 1, j and j + 1, and the plane's row j + 1 is still unfiltered when row j
// is written. At the ends of y the missing neighbour is the row itself.
void sweep(float* plane, std::size_t count, std::size_t stride, std::size_t ny, bool do_r,
           bool do_y, const float* ring_mean, std::vector<float>& rows) {
  rows.resize(3 * count);
  auto filtered = [&](std::size_t j, float* to) {
    const float* from = plane + j * stride;
    if (do_r)
      r_row(from, to, count, ring_mean ? ring_mean[j] : 0.0f);
    else
      std::copy(from, from + count, to);
  };
  if (!do_y) {
    for (std::size_t j = 0; j < ny; ++j) {
      filtered(j, rows.data());
      std::copy(rows.data(), rows.data() + count, plane + j * stride);
    }
    return;
  }
  float* prev = rows.data();  // row j − 1 (row 0 itself at j = 0)
  float* cur = rows.data();
  float* next = rows.data() + count;
  float* spare = rows.data() + 2 * count;
  filtered(0, cur);
  for (std::size_t j = 0; j < ny; ++j) {
    const bool last = j + 1 == ny;
    if (!last) filtered(j + 1, next);
    const float* hi = last ? cur : next;
    float* o = plane + j * stride;
    for (std::size_t i = 0; i < count; ++i) o[i] = 0.25f * prev[i] + 0.5f * cur[i] + 0.25f * hi[i];
    if (!last) {
      float* freed = prev == cur ? spare : prev;
      prev = cur;
      cur = next;
      next = freed;
    }
  }
}

// The whole pass sequence on one half-plane of nr × ny samples, in place: r and y in turn, one
// pass each (the filters along different axes commute), r pass p taking its axis means from
// ring_means[p·ny ...] (null when there is no ring).
void plane_passes(float* plane, std::size_t nr, std::size_t ny, const std::array<int, 3>& n,
                  const float* ring_means, std::vector<float>& rows) {
  for (int pass = 0; pass < std::max(n[0], n[1]); ++pass)
    sweep(plane, nr, nr, ny, pass < n[0], pass < n[1],
          ring_means && pass < n[0] ? ring_means + static_cast<std::size_t>(pass) * ny : nullptr,
          rows);
}

// The mean over k of the samples at i = 1 before each r pass p (ring_means[p·ny + j]: the sum
// in k order in double, divided by nphi, rounded to float). Column 1 after p r passes depends
// on columns up to p + 1 only, so the passes run on a copy of the first columns alone, one
// column fewer each pass (r pass p on min(nr, n_r + 1 − p) columns, whose last one alone it gets
// wrong), one thread, k by k: a small fraction of the filter's work. Empty when there is no r
// pass or no ring. `control` is checked before every pass.
std::vector<float> axis_ring_means(std::span<const float> src, const grid::CylindricalGrid& g,
                                   const std::array<int, 3>& n,
                                   const render::RenderControl& control) {
  if (g.nr < 2 || n[0] == 0) return {};
  const std::size_t nr = static_cast<std::size_t>(g.nr), ny = static_cast<std::size_t>(g.ny);
  const std::size_t nphi = static_cast<std::size_t>(g.nphi);
  const std::size_t width = std::min(nr, static_cast<std::size_t>(n[0]) + 1);
  const std::size_t sub_plane = width * ny, plane = nr * ny;
  std::vector<float> sub(sub_plane * nphi), rows;
  for (std::size_t k = 0; k < nphi; ++k)
    for (std::size_t j = 0; j < ny; ++j) {
      const float* from = src.data() + k * plane + j * nr;
      std::copy(from, from + width, sub.data() + k * sub_plane + j * width);
    }
  std::vector<float> means(static_cast<std::size_t>(n[0]) * ny);
  for (int pass = 0; pass < n[0]; ++pass) {
    control.check();
    float* mean = means.data() + static_cast<std::size_t>(pass) * ny;
    for (std::size_t j = 0; j < ny; ++j) {
      double sum = 0;
      for (std::size_t k = 0; k < nphi; ++k) sum += sub[k * sub_plane + j * width + 1];
      mean[j] = static_cast<float>(sum / g.nphi);
    }
    if (pass + 1 == n[0]) break;  // no later r pass needs a mean
    const std::size_t count = std::min(nr, static_cast<std::size_t>(n[0] + 1 - pass));
    for (std::size_t k = 0; k < nphi; ++k)
      sweep(sub.data() + k * sub_plane, count, width, ny, true, pass < n[1], mean, rows);
  }
  return means;
}

// Along φ the sample spacing is the arc r_i·Δφ, from far below a millimetre near the axis to
// several at the rim, so a fixed pass count in index space would leave neighbouring half-planes'
// independent speckle unsmoothed near the axis, where the tangential gradient (1/r)∂φ magnifies
// it into spurious surfaces. Each ring is instead convolved (circularly) with a Gaussian of the
// same standard deviation in millimetres of arc as the r and y filter, truncated at 3 sd and at
// half a turn; rings whose sd is below a quarter of a sample are left as they are.
struct RingKernel {
  bool active = false;
  int half = 0;
  double total = 0;
  std::vector<double> weight;  // offsets −half..half
};

std::vector<RingKernel> ring_kernels(const grid::CylindricalGrid& g, double sd_mm) {
  std::vector<RingKernel> kernels(static_cast<std::size_t>(g.nr));
  for (int i = 1; i < g.nr; ++i) {
    RingKernel& kernel = kernels[static_cast<std::size_t>(i)];
    const double sd = sd_mm / (g.r(i) * g.dphi());  // in samples along φ
    if (sd < 0.25) continue;
    kernel.active = true;
    const int half = kernel.half = std::min(static_cast<int>(std::ceil(3 * sd)), g.nphi / 2);
    std::vector<double>& weight = kernel.weight;
    weight.resize(static_cast<std::size_t>(2 * half + 1));
    double total = 0;
    for (int m = -half; m <= half; ++m)
      total += weight[static_cast<std::size_t>(m + half)] = std::exp(-0.5 * (m / sd) * (m / sd));
    // With an even nphi and half = nphi/2, offsets ±half are the same sample: count it once.
    if (2 * half == g.nphi) {
      total -= weight[0];
      weight[0] = 0;
    }
    kernel.total = total;
  }
  return kernels;
}

struct RingScratch {
  std::vector<float> rings;  // one depth: nr rings of nphi samples
  std::vector<double> extended;
};

constexpr std::size_t kBlock = 8;  // outputs of a ring summed together

// The φ filter, one depth j at a time (the rings of different depths are independent): the
// depth's rings are gathered (ring i contiguous in k), each is extended circularly by `half` on
// both sides, and every output sums weight·sample over the offsets −half..half in that order,
// in double, as the filter is defined; then divided by the kernel's total and rounded to float.
void smooth_rings(float* v, const grid::CylindricalGrid& g, double sd_mm,
                  const render::RenderControl& control) {
  if (!(sd_mm > 0) || g.nphi < 3) return;
  const std::vector<RingKernel> kernels = ring_kernels(g, sd_mm);
  const std::size_t nr = static_cast<std::size_t>(g.nr), nphi = static_cast<std::size_t>(g.nphi);
  const std::size_t plane = nr * static_cast<std::size_t>(g.ny);
  render::for_each_row<RingScratch>(g.ny, control, [&](int j, RingScratch& s) {
    const std::size_t at = static_cast<std::size_t>(j) * nr;
    s.rings.resize(nr * nphi);
    for (std::size_t k = 0; k < nphi; ++k) {
      const float* row = v + k * plane + at;
      for (std::size_t i = 0; i < nr; ++i) s.rings[i * nphi + k] = row[i];
    }
    for (std::size_t i = 1; i < nr; ++i) {
      const RingKernel& kernel = kernels[i];
      if (!kernel.active) continue;
      float* ring = s.rings.data() + i * nphi;
      const int half = kernel.half;
      // extended[half + k] = ring[k mod nphi] for k in [−half, nphi + half) (half <= nphi/2).
      const std::size_t h = static_cast<std::size_t>(half);
      s.extended.resize(nphi + 2 * h);
      double* extended = s.extended.data();
      for (std::size_t q = 0; q < h; ++q) extended[q] = ring[nphi - h + q];
      for (std::size_t k = 0; k < nphi; ++k) extended[h + k] = ring[k];
      for (std::size_t q = 0; q < h; ++q) extended[h + nphi + q] = ring[q];
      // Eight outputs at a time, their sums in registers over all the offsets (each output's
      // sum still runs over m in order), then the remaining outputs one by one.
      const std::size_t taps = kernel.weight.size();
      const double* weight = kernel.weight.data();
      std::size_t k0 = 0;
      for (; k0 + kBlock <= nphi; k0 += kBlock) {
        double sum[kBlock] = {};
        for (std::size_t m = 0; m < taps; ++m) {
          const double w = weight[m];
          const double* sample = extended + k0 + m;  // offset m − half from each k
          for (std::size_t t = 0; t < kBlock; ++t) sum[t] += w * sample[t];
        }
        for (std::size_t t = 0; t < kBlock; ++t)
          ring[k0 + t] = static_cast<float>(sum[t] / kernel.total);
      }
      for (; k0 < nphi; ++k0) {
        double sum = 0;
        for (std::size_t m = 0; m < taps; ++m) sum += weight[m] * extended[k0 + m];
        ring[k0] = static_cast<float>(sum / kernel.total);
      }
    }
    for (std::size_t k = 0; k < nphi; ++k) {
      float* row = v + k * plane + at;
      for (std::size_t i = 0; i < nr; ++i) row[i] = s.rings[i * nphi + k];
    }
  });
}

struct PlaneScratch {
  std::vector<float> rows;
};

// Runs a() and b() at the same time, as two OpenMP sections (one after the other when there is
// one thread); an exception of either is rethrown once both are done (a's first).
template <class A, class B>
void side_by_side(A&& a, B&& b) {
  std::exception_ptr failure_a, failure_b;
#pragma omp parallel sections
  {
#pragma omp section
    {
      try {
        a();
      } catch (...) {
        failure_a = std::current_exception();
      }
    }
#pragma omp section
    {
      try {
        b();
      } catch (...) {
        failure_b = std::current_exception();
      }
    }
  }
  if (failure_a) std::rethrow_exception(failure_a);
  if (failure_b) std::rethrow_exception(failure_b);
}

// Rows of progress of speckle_filter: one per half-plane (r, y passes), one per depth (φ).
std::size_t speckle_rows(const grid::CylindricalGrid& g) {
  return static_cast<std::size_t>(g.nphi) + static_cast<std::size_t>(g.ny);
}

// Field `intensity` of `echo` (never modified) after the speckle filter of `passes`, into `v`
// (sample_count floats, the volume's order; stages' rows 0 .. speckle_rows). `beside` runs on a
// second thread during the filter's one serial part (the axis ring means): map_echo allocates
// its output volume there.
template <class Beside>
void speckle_filter(const CylindricalVolume& echo, int passes, float* v, Stages& stages,
                    Beside&& beside) {
  const auto src = echo.field(echo.field_index("intensity"));
  const grid::CylindricalGrid& g = echo.grid();
  const std::array<int, 3> n = speckle_passes(g, passes);
  const std::size_t nr = static_cast<std::size_t>(g.nr), ny = static_cast<std::size_t>(g.ny);
  const std::size_t plane = nr * ny;
  stages.control().check();
  std::vector<float> means;
  side_by_side([&] { means = axis_ring_means(src, g, n, stages.control()); }, beside);
  render::for_each_row<PlaneScratch>(g.nphi, stages.stage(0), [&](int k, PlaneScratch& s) {
    const float* from = src.data() + static_cast<std::size_t>(k) * plane;
    float* to = v + static_cast<std::size_t>(k) * plane;
    std::copy(from, from + plane, to);
    plane_passes(to, nr, ny, n, means.empty() ? nullptr : means.data(), s.rows);
  });
  const double sd_mm = kSpeckleReferenceMm * std::sqrt(0.5 * passes);
  if (sd_mm > 0 && g.nphi >= 3)
    smooth_rings(v, g, sd_mm, stages.stage(static_cast<std::size_t>(g.nphi)));
  else
    stages.skip(speckle_rows(g), static_cast<std::size_t>(g.ny));
}

}  // namespace

std::vector<float> speckle_reduced(const CylindricalVolume& echo, int passes,
                                   const render::RenderControl& control) {
  Stages stages(control, speckle_rows(echo.grid()));
  std::vector<float> v(echo.grid().sample_count());
  speckle_filter(echo, passes, v.data(), stages, [] {});
  stages.finish();
  return v;
}

CylindricalVolume map_echo(const CylindricalVolume& echo, const EchoMapping& mapping,
                           const render::RenderControl& control) {
  mapping.validate();
  // A viewer-fixed light has no world direction until a camera is chosen (for_view).
  ECHO4D_CHECK(mapping.light_frame == LightFrame::object);
  const grid::CylindricalGrid& g = echo.grid();
  Stages stages(control, speckle_rows(g) + static_cast<std::size_t>(g.nphi));
  // The filtered echo: every sample is written by the filter (no zero fill of 60 MB first).
  const std::unique_ptr<float[]> filtered =
      std::make_unique_for_overwrite<float[]>(g.sample_count());
  const float* v = filtered.get();
  std::optional<CylindricalVolume> result;
  speckle_filter(echo, mapping.smoothing_passes, filtered.get(), stages, [&] {
    control.check();
    result.emplace(g, std::vector<std::string>{"absorption", "emission"});
    std::copy(echo.coverage().begin(), echo.coverage().end(), result->coverage().begin());
  });
  CylindricalVolume& out = *result;
  const double sigma_max = -std::log(mapping.transparency) / mapping.thickness_mm;
  const Eigen::Vector3d light = mapping.light.normalized();
  const Eigen::Vector3d view = mapping.view.normalized();
  const Eigen::Vector3d half = (light + view).normalized();

  // What cylindrical_gradient computes per sample, tabulated once: cos φ_k and sin φ_k, the
  // radial and tangential denominators per ring, and at the axis the ring fit per depth (the
  // same for every k). Every value is the same expression as there, so the same double.
  const std::size_t nr = static_cast<std::size_t>(g.nr), ny = static_cast<std::size_t>(g.ny);
  const std::size_t plane = nr * ny;
  std::vector<double> cos_phi(static_cast<std::size_t>(g.nphi)),
      sin_phi(static_cast<std::size_t>(g.nphi));
  for (int k = 0; k < g.nphi; ++k) {
    const double p = g.phi(k);
    cos_phi[static_cast<std::size_t>(k)] = std::cos(p);
    sin_phi[static_cast<std::size_t>(k)] = std::sin(p);
  }
  std::vector<double> r_denominator(nr), phi_denominator(nr);
  for (int i = 1; i < g.nr; ++i) {
    const int i1 = std::min(i + 1, g.nr - 1);
    r_denominator[static_cast<std::size_t>(i)] = (i1 - (i - 1)) * g.dr;
    phi_denominator[static_cast<std::size_t>(i)] = 2.0 * g.dphi() * g.r(i);
  }
  std::vector<double> axis_x(ny), axis_z(ny);
  if (g.nr >= 2) {
    const double scale = g.nphi >= 3 ? 2.0 / (g.nphi * g.dr) : 0.0;
    for (std::size_t j = 0; j < ny; ++j) {
      double sx = 0, sz = 0;
      for (std::size_t k = 0; k < static_cast<std::size_t>(g.nphi); ++k) {
        const std::size_t n = k * plane + j * nr;
        const double d = static_cast<double>(v[n + 1]) - static_cast<double>(v[n]);
        sx += d * cos_phi[k];
        sz += d * sin_phi[k];
      }
      axis_x[j] = sx * scale;
      axis_z[j] = sz * scale;
    }
  }

  auto sigma = out.field(0);
  auto emission = out.field(1);
  const std::span<const std::uint8_t> coverage = echo.coverage();
  render::for_each_row<render::NoScratch>(
      g.nphi, stages.stage(speckle_rows(g)), [&](int k, render::NoScratch&) {
        const std::size_t base = static_cast<std::size_t>(k) * plane;
        const float* f = v + base;
        const float* f_next = v + static_cast<std::size_t>(g.wrap_k(k + 1)) * plane;
        const float* f_prev = v + static_cast<std::size_t>(g.wrap_k(k - 1)) * plane;
        const double c = cos_phi[static_cast<std::size_t>(k)];
        const double s = sin_phi[static_cast<std::size_t>(k)];
        for (int j = 0; j < g.ny; ++j) {
          const int j0 = std::max(j - 1, 0), j1 = std::min(j + 1, g.ny - 1);
          const double y_denominator = (j1 - j0) * g.dy;
          const std::size_t row = static_cast<std::size_t>(j) * nr;
          const float* lo = f + static_cast<std::size_t>(j0) * nr;
          const float* hi = f + static_cast<std::size_t>(j1) * nr;
          for (std::size_t i = 0; i < nr; ++i) {
            const std::size_t n = row + i;
            if (coverage[base + n] == grid::kNotData) continue;
            const double gy =
                j1 > j0 ? (static_cast<double>(hi[i]) - static_cast<double>(lo[i])) / y_denominator
                        : 0.0;
            Eigen::Vector3d grad;
            if (nr < 2) {
              grad = {0.0, gy, 0.0};
            } else if (i == 0) {
              grad = {axis_x[static_cast<std::size_t>(j)], gy, axis_z[static_cast<std::size_t>(j)]};
            } else {
              const std::size_t i1 = std::min(i + 1, nr - 1);
              const double gr = (static_cast<double>(f[row + i1]) - static_cast<double>(f[n - 1])) /
                                r_denominator[i];
              const double gphi =
                  (static_cast<double>(f_next[n]) - static_cast<double>(f_prev[n])) /
                  phi_denominator[i];
              grad = {gr * c - gphi * s, gy, gr * s + gphi * c};
            }
            const double norm = grad.norm();
            const double alpha = levoy_opacity(f[n], norm, mapping.level, mapping.shell_width_mm);
            if (alpha <= 0) continue;
            double shade = mapping.ambient;
            if (norm > 0) {
              const Eigen::Vector3d normal = grad / norm;
              shade += mapping.diffuse * std::fabs(normal.dot(light));
              if (mapping.specular > 0)
                shade +=
                    mapping.specular * std::pow(std::fabs(normal.dot(half)), mapping.shininess);
            }
            sigma[base + n] = static_cast<float>(alpha * sigma_max);
            emission[base + n] = static_cast<float>(alpha * sigma_max * shade);
          }
        }
      });
  stages.finish();
  return std::move(out);
}

}  // namespace echo4d::recon
