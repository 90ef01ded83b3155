#include "recon/echo_mapping.h"

#include <algorithm>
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

// One [1 2 1]/4 pass along one axis. At the r and y ends the missing neighbour is replaced by
// the sample itself; φ wraps. Across the axis (i = 0) the r-neighbour is the opposite half-plane,
// which the r = 0 row already averages, so the axis row is only smoothed along y.
void smooth_axis(std::vector<float>& v, const grid::CylindricalGrid& g, int axis) {
  std::vector<float> out(v.size());
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        int i0 = i, i1 = i, j0 = j, j1 = j, k0 = k, k1 = k;
        if (axis == 0 && i > 0) {
          i0 = i - 1;
          i1 = std::min(i + 1, g.nr - 1);
        } else if (axis == 1) {
          j0 = std::max(j - 1, 0);
          j1 = std::min(j + 1, g.ny - 1);
        } else if (axis == 2 && i > 0) {
          k0 = k - 1;
          k1 = k + 1;
        }
        out[g.index(i, j, k)] = 0.25f * v[g.index(i0, j0, k0)] + 0.5f * v[g.index(i, j, k)] +
                                0.25f * v[g.index(i1, j1, k1)];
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

CylindricalVolume map_echo(const CylindricalVolume& echo, const EchoMapping& mapping) {
  mapping.validate();
  const grid::CylindricalGrid& g = echo.grid();
  const int fin = echo.field_index("intensity");

  // Speckle reduction works on a copy; the input is never modified.
  CylindricalVolume work(g, {"intensity"});
  {
    auto src = echo.field(fin);
    auto dst = work.field(0);
    std::vector<float> v(src.begin(), src.end());
    for (int pass = 0; pass < mapping.smoothing_passes; ++pass)
      for (int axis = 0; axis < 3; ++axis) smooth_axis(v, g, axis);
    std::copy(v.begin(), v.end(), dst.begin());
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
