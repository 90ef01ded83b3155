#include "acquisition/phantom.h"

#include <cmath>
#include <numbers>

#include "render/util/error.h"

namespace echo4d::acquisition {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegree = kPi / 180.0;

double interpolate(double at_ed, double at_es, double contraction) {
  return at_ed + (at_es - at_ed) * contraction;
}

// f reduced into [0, 1). For a tiny negative f, f − floor(f) rounds to 1.0: that is phase 0.
double reduce_phase(double f) {
  const double reduced = f - std::floor(f);
  return reduced >= 1.0 ? 0.0 : reduced;
}

// A Gaussian bump made periodic by summing its neighbouring periods (the ones further away are
// below 1e-80 for the widths we accept, so this is periodic to rounding).
double periodic_bump(double f, double centre, double width) {
  double sum = 0.0;
  for (int period = -1; period <= 1; ++period) {
    const double z = (f - centre + period) / width;
    sum += std::exp(-0.5 * z * z);
  }
  return sum;
}

double cross_section_factor(double local_azimuth, double ellipticity) {
  return 1.0 + ellipticity * std::cos(2.0 * local_azimuth);
}

// < 1 strictly inside a twisted elliptical prolate surface of semi-axes (A, B), ≥ 1 outside.
double surface_level(double r, double local_azimuth, double u, double A, double B,
                     double ellipticity) {
  const double radial = r / (A * cross_section_factor(local_azimuth, ellipticity));
  const double axial = u / B;
  return radial * radial + axial * axial;
}

// Volume (mm³) of that surface from its tip (u = −B) up to u = u_cut.
double truncated_volume_mm3(double A, double B, double u_cut, double ellipticity) {
  const double area_factor = kPi * A * A * (1.0 + 0.5 * ellipticity * ellipticity);
  return area_factor * ((u_cut + B) - (u_cut * u_cut * u_cut + B * B * B) / (3.0 * B * B));
}

void require(bool ok, const char* name, const char* range) {
  if (!ok) throw InputError(std::string("phantom parameter '") + name + "' must be " + range);
}

}  // namespace

std::string to_string(Tissue tissue) {
  switch (tissue) {
    case Tissue::blood:
      return "blood";
    case Tissue::myocardium:
      return "myocardium";
    case Tissue::leaflet:
      return "leaflet";
    case Tissue::outside:
      return "outside";
  }
  return "unknown";
}

void PhantomParameters::validate() const {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  const auto unit = [](double v) { return std::isfinite(v) && v >= 0.0 && v <= 1.0; };
  require(std::isfinite(apex_depth_mm), "apex_depth_mm", "finite");
  require(positive(cavity_short_ed_mm), "cavity_short_ed_mm", "positive");
  require(positive(cavity_short_es_mm), "cavity_short_es_mm", "positive");
  require(positive(cavity_long_ed_mm), "cavity_long_ed_mm", "positive");
  require(positive(cavity_long_es_mm), "cavity_long_es_mm", "positive");
  require(positive(wall_ed_mm), "wall_ed_mm", "positive");
  require(positive(wall_es_mm), "wall_es_mm", "positive");
  require(std::isfinite(base_fraction) && base_fraction > 0.0 && base_fraction < 1.0,
          "base_fraction", "in (0, 1)");
  // k(ψ) must stay well away from 0 for the cross-section to be a convex-ish closed curve.
  require(std::isfinite(ellipticity) && ellipticity >= 0.0 && ellipticity < 0.5, "ellipticity",
          "in [0, 0.5)");
  require(std::isfinite(twist_apex_es_deg) && std::fabs(twist_apex_es_deg) <= 90.0,
          "twist_apex_es_deg", "within ±90");
  require(std::isfinite(twist_base_es_deg) && std::fabs(twist_base_es_deg) <= 90.0,
          "twist_base_es_deg", "within ±90");
  // g'(f) = 1 + skew·sin 2πf > 0 keeps the time warp monotone.
  require(std::isfinite(systolic_skew) && systolic_skew >= 0.0 && systolic_skew < 1.0,
          "systolic_skew", "in [0, 1)");
  require(positive(leaflet_thickness_mm), "leaflet_thickness_mm", "positive");
  require(std::isfinite(leaflet_open_deg) && leaflet_open_deg >= 0.0 && leaflet_open_deg <= 90.0,
          "leaflet_open_deg", "in [0, 90]");
  require(std::isfinite(early_filling_phase), "early_filling_phase", "finite");
  require(std::isfinite(atrial_kick_phase), "atrial_kick_phase", "finite");
  // Narrow enough that the bumps' periods two cycles away are negligible (see periodic_bump).
  require(positive(early_filling_width) && early_filling_width <= 0.15, "early_filling_width",
          "in (0, 0.15]");
  require(positive(atrial_kick_width) && atrial_kick_width <= 0.15, "atrial_kick_width",
          "in (0, 0.15]");
  require(unit(atrial_kick_amplitude), "atrial_kick_amplitude", "in [0, 1]");
  require(unit(blood_echo), "blood_echo", "in [0, 1]");
  require(unit(myocardium_echo), "myocardium_echo", "in [0, 1]");
  require(std::isfinite(myocardium_texture) && myocardium_texture >= 0.0 &&
              myocardium_echo * (1.0 + myocardium_texture) <= 1.0,
          "myocardium_texture", "≥ 0 with myocardium_echo·(1 + texture) ≤ 1");
  require(unit(leaflet_echo), "leaflet_echo", "in [0, 1]");
  require(unit(tissue_echo), "tissue_echo", "in [0, 1]");
  require(unit(pericardium_echo), "pericardium_echo", "in [0, 1]");
  require(std::isfinite(pericardium_mm) && pericardium_mm >= 0.0, "pericardium_mm", "≥ 0");
}

double PhaseState::twist_rad(double y_mm) const {
  const double along = (y_mm - apex_y_mm) / (base_y_mm - apex_y_mm);
  return twist_apex_rad + (twist_base_rad - twist_apex_rad) * along;
}

Phantom::Phantom(PhantomParameters parameters) : parameters_(parameters) {
  parameters_.validate();
}

PhaseState Phantom::state(double phase) const {
  const PhantomParameters& p = parameters_;
  PhaseState s;
  s.phase = reduce_phase(phase);
  const double warped =
      s.phase + p.systolic_skew * (1.0 - std::cos(2.0 * kPi * s.phase)) / (2.0 * kPi);
  s.contraction = 0.5 * (1.0 - std::cos(2.0 * kPi * warped));
  const double c = s.contraction;

  s.cavity_short_mm = interpolate(p.cavity_short_ed_mm, p.cavity_short_es_mm, c);
  s.cavity_long_mm = interpolate(p.cavity_long_ed_mm, p.cavity_long_es_mm, c);
  s.wall_mm = interpolate(p.wall_ed_mm, p.wall_es_mm, c);
  s.outer_short_mm = s.cavity_short_mm + s.wall_mm;
  s.outer_long_mm = s.cavity_long_mm + s.wall_mm;
  s.apex_y_mm = p.apex_depth_mm;
  s.center_y_mm = p.apex_depth_mm + s.outer_long_mm;
  s.base_y_mm = s.center_y_mm + p.base_fraction * s.cavity_long_mm;
  s.twist_apex_rad = p.twist_apex_es_deg * kDegree * c;
  s.twist_base_rad = p.twist_base_es_deg * kDegree * c;

  const double opening =
      periodic_bump(s.phase, p.early_filling_phase, p.early_filling_width) +
      p.atrial_kick_amplitude * periodic_bump(s.phase, p.atrial_kick_phase, p.atrial_kick_width);
  s.leaflet_angle_rad = p.leaflet_open_deg * kDegree * opening;
  const double opening_radius =
      s.cavity_short_mm * std::sqrt(1.0 - p.base_fraction * p.base_fraction);
  s.leaflet_hinge_x_mm = -0.9 * opening_radius;
  s.leaflet_length_mm = 1.8 * opening_radius;
  return s;
}

bool Phantom::in_leaflet(const Eigen::Vector3d& p, const PhaseState& s) const {
  // Plate coordinates: u along the plate from the hinge, w across its thickness.
  const double qx = p.x() - s.leaflet_hinge_x_mm;
  const double qy = p.y() - s.base_y_mm;
  const double cos_a = std::cos(s.leaflet_angle_rad);
  const double sin_a = std::sin(s.leaflet_angle_rad);
  const double u = qx * cos_a - qy * sin_a;
  const double w = qx * sin_a + qy * cos_a;
  if (std::fabs(w) > 0.5 * parameters_.leaflet_thickness_mm) return false;
  const double half = 0.5 * s.leaflet_length_mm;
  const double du = u - half;
  return du * du + p.z() * p.z() <= half * half;
}

Tissue Phantom::tissue_at(const Eigen::Vector3d& p, const PhaseState& s) const {
  if (in_leaflet(p, s)) return Tissue::leaflet;
  if (p.y() > s.base_y_mm) return Tissue::outside;
  const double r = std::hypot(p.x(), p.z());
  const double local_azimuth = std::atan2(p.z(), p.x()) - s.twist_rad(p.y());
  const double u = p.y() - s.center_y_mm;
  const double e = parameters_.ellipticity;
  if (surface_level(r, local_azimuth, u, s.outer_short_mm, s.outer_long_mm, e) >= 1.0)
    return Tissue::outside;
  if (surface_level(r, local_azimuth, u, s.cavity_short_mm, s.cavity_long_mm, e) < 1.0)
    return Tissue::blood;
  return Tissue::myocardium;
}

double Phantom::echo_mean(const Eigen::Vector3d& p, const PhaseState& s) const {
  const PhantomParameters& q = parameters_;
  const Tissue tissue = tissue_at(p, s);
  if (tissue == Tissue::blood) return q.blood_echo;
  if (tissue == Tissue::leaflet) return q.leaflet_echo;
  const double local_azimuth = std::atan2(p.z(), p.x()) - s.twist_rad(p.y());
  if (tissue == Tissue::myocardium)
    return q.myocardium_echo * (1.0 + q.myocardium_texture * std::cos(4.0 * local_azimuth));
  if (p.y() <= s.base_y_mm) {
    // The pericardial band: a thin layer of the level set just outside the epicardium.
    const double band = 1.0 + q.pericardium_mm / s.outer_short_mm;
    const double level =
        surface_level(std::hypot(p.x(), p.z()), local_azimuth, p.y() - s.center_y_mm,
                      s.outer_short_mm, s.outer_long_mm, q.ellipticity);
    if (level < band * band) return q.pericardium_echo;
  }
  return q.tissue_echo;
}

bool Phantom::inside_cavity(const Eigen::Vector3d& p, double phase) const {
  const PhaseState s = state(phase);
  if (p.y() > s.base_y_mm) return false;
  const double local_azimuth = std::atan2(p.z(), p.x()) - s.twist_rad(p.y());
  return surface_level(std::hypot(p.x(), p.z()), local_azimuth, p.y() - s.center_y_mm,
                       s.cavity_short_mm, s.cavity_long_mm, parameters_.ellipticity) < 1.0;
}

Tissue Phantom::tissue_at(const Eigen::Vector3d& p, double phase) const {
  return tissue_at(p, state(phase));
}

double Phantom::echo_mean(const Eigen::Vector3d& p, double phase) const {
  return echo_mean(p, state(phase));
}

namespace {
std::optional<double> surface_radius(const PhaseState& s, double y, double azimuth, double A,
                                     double B, double ellipticity) {
  if (y > s.base_y_mm) return std::nullopt;
  const double u = (y - s.center_y_mm) / B;
  const double q = 1.0 - u * u;
  if (q < 0.0) return std::nullopt;
  return A * cross_section_factor(azimuth - s.twist_rad(y), ellipticity) * std::sqrt(q);
}
}  // namespace

std::optional<double> Phantom::inner_radius_mm(double y_mm, double azimuth_rad,
                                               double phase) const {
  const PhaseState s = state(phase);
  return surface_radius(s, y_mm, azimuth_rad, s.cavity_short_mm, s.cavity_long_mm,
                        parameters_.ellipticity);
}

std::optional<double> Phantom::outer_radius_mm(double y_mm, double azimuth_rad,
                                               double phase) const {
  const PhaseState s = state(phase);
  return surface_radius(s, y_mm, azimuth_rad, s.outer_short_mm, s.outer_long_mm,
                        parameters_.ellipticity);
}

double Phantom::cavity_volume_ml(double phase) const {
  const PhaseState s = state(phase);
  const double u_cut = s.base_y_mm - s.center_y_mm;
  return truncated_volume_mm3(s.cavity_short_mm, s.cavity_long_mm, u_cut, parameters_.ellipticity) /
         1000.0;
}

double Phantom::myocardium_volume_ml(double phase) const {
  const PhaseState s = state(phase);
  const double u_cut = s.base_y_mm - s.center_y_mm;
  const double outer =
      truncated_volume_mm3(s.outer_short_mm, s.outer_long_mm, u_cut, parameters_.ellipticity);
  return outer / 1000.0 - cavity_volume_ml(phase);
}

}  // namespace echo4d::acquisition
