#include "recon/mapping/echo_mapping.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <numbers>
#include <sstream>

#include "render/util/error.h"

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

// One [1 2 1]/4 pass along r (axis 0) or y (axis 1). At the ends the missing neighbour is
// replaced by the sample itself. The axis sample (i = 0) has the whole ring i = 1 as its radial
// neighbours: its r pass takes their mean on both sides (the same for every k, so the axis stays
// one point per j). Offsets are
// computed directly (r fastest, then y, then φ) because this loop runs up to ~70 times over a
// thesis-scale volume.
// `out` is scratch of the same size (kept across passes: a fresh 60 MB buffer per pass would be
// paid in page faults).
void smooth_axis(std::vector<float>& v, std::vector<float>& out, const grid::CylindricalGrid& g,
                 int axis) {
  out.resize(v.size());
  const std::size_t nr = static_cast<std::size_t>(g.nr);
  const std::size_t plane = nr * static_cast<std::size_t>(g.ny);
  std::vector<float> ring_mean;  // per j: mean over k of the samples at i = 1
  if (axis == 0 && g.nr >= 2) {
    ring_mean.assign(static_cast<std::size_t>(g.ny), 0.0f);
    for (int j = 0; j < g.ny; ++j) {
      double sum = 0;
      for (int k = 0; k < g.nphi; ++k) sum += v[static_cast<std::size_t>(k) * plane + j * nr + 1];
      ring_mean[static_cast<std::size_t>(j)] = static_cast<float>(sum / g.nphi);
    }
  }
#pragma omp parallel for schedule(static)
  for (int k = 0; k < g.nphi; ++k) {
    const std::size_t base = static_cast<std::size_t>(k) * plane;
    for (int j = 0; j < g.ny; ++j) {
      const std::size_t row = static_cast<std::size_t>(j) * nr;
      const std::size_t row_lo = static_cast<std::size_t>(std::max(j - 1, 0)) * nr;
      const std::size_t row_hi = static_cast<std::size_t>(std::min(j + 1, g.ny - 1)) * nr;
      for (std::size_t i = 0; i < nr; ++i) {
        const std::size_t n = base + row + i;
        std::size_t lo = n, hi = n;
        if (axis == 0 && i == 0 && nr >= 2) {
          out[n] = 0.5f * v[n] + 0.5f * ring_mean[static_cast<std::size_t>(j)];
          continue;
        }
        if (axis == 0 && i > 0) {
          lo = n - 1;
          hi = i + 1 < nr ? n + 1 : n;
        } else if (axis == 1) {
          lo = base + row_lo + i;
          hi = base + row_hi + i;
        }
        out[n] = 0.25f * v[lo] + 0.5f * v[n] + 0.25f * v[hi];
      }
    }
  }
  v.swap(out);
}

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

// Along φ the sample spacing is the arc r_i·Δφ, from far below a millimetre near the axis to
// several at the rim, so a fixed pass count in index space would leave neighbouring half-planes'
// independent speckle unsmoothed near the axis, where the tangential gradient (1/r)∂φ magnifies
// it into spurious surfaces. Each ring is instead convolved (circularly) with a Gaussian of the
// same standard deviation in millimetres of arc as the r and y filter, truncated at 3 sd and at
// half a turn; rings whose sd is below a quarter of a sample are left as they are.
void smooth_rings(std::vector<float>& v, const grid::CylindricalGrid& g, double sd_mm) {
  if (!(sd_mm > 0) || g.nphi < 3) return;
  const std::size_t nr = static_cast<std::size_t>(g.nr);
  const std::size_t plane = nr * static_cast<std::size_t>(g.ny);
#pragma omp parallel for schedule(dynamic, 1)
  for (int i = 1; i < g.nr; ++i) {
    const double sd = sd_mm / (g.r(i) * g.dphi());  // in samples along φ
    if (sd < 0.25) continue;
    const int half = std::min(static_cast<int>(std::ceil(3 * sd)), g.nphi / 2);
    std::vector<double> weight(static_cast<std::size_t>(2 * half + 1));
    double total = 0;
    for (int m = -half; m <= half; ++m)
      total += weight[static_cast<std::size_t>(m + half)] = std::exp(-0.5 * (m / sd) * (m / sd));
    // With an even nphi and half = nphi/2, offsets ±half are the same sample: count it once.
    if (2 * half == g.nphi) {
      total -= weight[0];
      weight[0] = 0;
    }
    std::vector<float> ring(static_cast<std::size_t>(g.nphi));
    for (int j = 0; j < g.ny; ++j) {
      const std::size_t at = static_cast<std::size_t>(j) * nr + static_cast<std::size_t>(i);
      for (int k = 0; k < g.nphi; ++k)
        ring[static_cast<std::size_t>(k)] = v[static_cast<std::size_t>(k) * plane + at];
      for (int k = 0; k < g.nphi; ++k) {
        double sum = 0;
        for (int m = -half; m <= half; ++m)
          sum += weight[static_cast<std::size_t>(m + half)] *
                 ring[static_cast<std::size_t>(((k + m) % g.nphi + g.nphi) % g.nphi)];
        v[static_cast<std::size_t>(k) * plane + at] = static_cast<float>(sum / total);
      }
    }
  }
}

}  // namespace

std::vector<float> speckle_reduced(const CylindricalVolume& echo, int passes) {
  // Works on a copy; the input is never modified.
  auto src = echo.field(echo.field_index("intensity"));
  std::vector<float> v(src.begin(), src.end());
  const std::array<int, 3> n = speckle_passes(echo.grid(), passes);
  std::vector<float> scratch;
  // r and y in turn, one pass each (the filters along different axes commute).
  for (int pass = 0; pass < std::max(n[0], n[1]); ++pass)
    for (int axis = 0; axis < 2; ++axis)
      if (pass < n[axis]) smooth_axis(v, scratch, echo.grid(), axis);
  smooth_rings(v, echo.grid(), kSpeckleReferenceMm * std::sqrt(0.5 * passes));
  return v;
}

CylindricalVolume map_echo(const CylindricalVolume& echo, const EchoMapping& mapping) {
  mapping.validate();
  const grid::CylindricalGrid& g = echo.grid();

  CylindricalVolume work(g, {"intensity"});
  {
    const std::vector<float> v = speckle_reduced(echo, mapping.smoothing_passes);
    std::copy(v.begin(), v.end(), work.field(0).begin());
  }

  CylindricalVolume out(g, {"absorption", "emission"});
  std::copy(echo.coverage().begin(), echo.coverage().end(), out.coverage().begin());
  const double sigma_max = -std::log(mapping.transparency) / mapping.thickness_mm;
  // A viewer-fixed light has no world direction until a camera is chosen (for_view).
  ECHO4D_CHECK(mapping.light_frame == LightFrame::object);
  const Eigen::Vector3d light = mapping.light.normalized();
  const Eigen::Vector3d view = mapping.view.normalized();
  const Eigen::Vector3d half = (light + view).normalized();
  auto sigma = out.field(0);
  auto emission = out.field(1);
#pragma omp parallel for schedule(static)
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const std::size_t n = g.index(i, j, k);
        if (echo.coverage()[n] == grid::kNotData) continue;
        const Eigen::Vector3d grad = cylindrical_gradient(work, 0, i, j, k);
        const double norm = grad.norm();
        const double alpha =
            levoy_opacity(work.field(0)[n], norm, mapping.level, mapping.shell_width_mm);
        if (alpha <= 0) continue;
        double shade = mapping.ambient;
        if (norm > 0) {
          const Eigen::Vector3d normal = grad / norm;
          shade += mapping.diffuse * std::fabs(normal.dot(light));
          if (mapping.specular > 0)
            shade += mapping.specular * std::pow(std::fabs(normal.dot(half)), mapping.shininess);
        }
        sigma[n] = static_cast<float>(alpha * sigma_max);
        emission[n] = static_cast<float>(alpha * sigma_max * shade);
      }
  return out;
}

}  // namespace echo4d::recon
