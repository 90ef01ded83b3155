#include "recon/grid/cylindrical.h"

#include <cmath>
#include <numbers>
#include <sstream>

#include "recon/grid/limits.h"
#include "render/util/error.h"

namespace echo4d::grid {

double CylindricalGrid::dphi() const {
  return 2.0 * std::numbers::pi / nphi;
}

double CylindricalGrid::phi(int k) const {
  return phi0 + k * dphi();
}

std::size_t CylindricalGrid::sample_count() const {
  return static_cast<std::size_t>(nr) * static_cast<std::size_t>(ny) *
         static_cast<std::size_t>(nphi);
}

int CylindricalGrid::wrap_k(int k) const {
  const int m = k % nphi;
  return m < 0 ? m + nphi : m;
}

std::size_t CylindricalGrid::index(int i, int j, int k) const {
  return static_cast<std::size_t>(i) +
         static_cast<std::size_t>(nr) *
             (static_cast<std::size_t>(j) +
              static_cast<std::size_t>(ny) * static_cast<std::size_t>(wrap_k(k)));
}

Eigen::Vector3d CylindricalGrid::to_index(double r, double y, double phi_) const {
  double pk = std::fmod((phi_ - phi0) / dphi(), static_cast<double>(nphi));
  if (pk < 0) pk += nphi;
  // fmod of a value just below 0 can round up to exactly nphi after the addition.
  if (pk >= nphi) pk -= nphi;
  return {r / dr, (y - y0) / dy, pk};
}

Eigen::Vector3d CylindricalGrid::to_world(const Eigen::Vector3d& index) const {
  return {index.x() * dr, y0 + index.y() * dy, phi0 + index.z() * dphi()};
}

Eigen::Vector3d CylindricalGrid::cartesian(int i, int j, int k) const {
  const double rr = r(i), p = phi(k);
  return {rr * std::cos(p), y(j), rr * std::sin(p)};
}

bool CylindricalGrid::contains_index(double ri, double yj) const {
  return ri >= 0 && ri <= nr - 1 && yj >= 0 && yj <= ny - 1;
}

void CylindricalGrid::validate(const std::string& what) const {
  auto fail = [&](const std::string& problem) { throw InputError(what + ": " + problem); };
  if (nr < 1 || ny < 1 || nphi < 1) fail("grid sizes must be positive, got " + to_string());
  // Each spacing named on its own: a zero or subnormal dr would otherwise surface later as a
  // zero step or an empty march, far from the field at fault.
  for (const auto& [name, value] : {std::pair{"dr", dr}, std::pair{"dy", dy}}) {
    if (!(std::isfinite(value) && value > 0))
      fail(std::string("grid spacing ") + name + " must be finite and positive, got " +
           to_string());
    // Geometry whose arithmetic cannot overflow nor lose the spacing (recon/grid/limits.h).
    if (value < kMinSpacing)
      fail(std::string("grid spacing ") + name + " must be at least " + kMinSpacingText +
           " mm, got " + to_string());
  }
  if (!std::isfinite(y0) || !std::isfinite(phi0)) fail("y0 and phi0 must be finite");
  const double r_max = (nr - 1) * dr, y_first = y0, y_last = y0 + (ny - 1) * dy;
  if (!(r_max <= kMaxCoordinate) || !(std::fabs(y_first) <= kMaxCoordinate) ||
      !(std::fabs(y_last) <= kMaxCoordinate))
    fail("the grid reaches beyond " + std::string(kMaxCoordinateText) +
         " mm from the axis or the origin: " + to_string());
}

std::string CylindricalGrid::to_string() const {
  std::ostringstream os;
  os << "CylindricalGrid{nr=" << nr << " ny=" << ny << " nphi=" << nphi << " dr=" << dr
     << "mm y0=" << y0 << "mm dy=" << dy << "mm phi0=" << phi0 * 180.0 / std::numbers::pi << "deg}";
  return os.str();
}

Eigen::Vector3d cylindrical_from_cartesian(const Eigen::Vector3d& xyz) {
  double p = std::atan2(xyz.z(), xyz.x());
  if (p < 0) p += 2.0 * std::numbers::pi;
  return {std::hypot(xyz.x(), xyz.z()), xyz.y(), p};
}

CylindricalVolume::CylindricalVolume(const CylindricalGrid& grid,
                                     std::vector<std::string> field_names)
    : grid_(grid), names_(std::move(field_names)) {
  grid_.validate("cylindrical volume");
  ECHO4D_CHECK_MSG(!names_.empty(), "a volume needs at least one field");
  check_volume_size("cylindrical volume " + grid_.to_string(), static_cast<std::size_t>(grid_.nr),
                    static_cast<std::size_t>(grid_.ny), static_cast<std::size_t>(grid_.nphi),
                    names_.size() * sizeof(float) + 1, 1);
  // Each field zero-filled in place (assign(n, vector) would fill a temporary, then copy it).
  fields_.resize(names_.size());
  for (auto& f : fields_) f.assign(grid_.sample_count(), 0.0f);
  coverage_.assign(grid_.sample_count(), kNotData);
}

int CylindricalVolume::field_index(const std::string& name) const {
  std::string have;
  for (std::size_t f = 0; f < names_.size(); ++f) {
    if (names_[f] == name) return static_cast<int>(f);
    have += (have.empty() ? "" : ",") + names_[f];
  }
  throw InputError((source_.empty() ? "" : source_ + ": ") + "volume has no field '" + name +
                   "' (it has: " + have + ")");
}

std::span<float> CylindricalVolume::field(int f) {
  ECHO4D_CHECK_MSG(f >= 0 && f < field_count(), "field " << f);
  return fields_[f];
}

std::span<const float> CylindricalVolume::field(int f) const {
  ECHO4D_CHECK_MSG(f >= 0 && f < field_count(), "field " << f);
  return fields_[f];
}

namespace {

// The two lattice indices around a coordinate and the weight of the upper one. At the last
// sample the upper index is clamped (its weight is 0 there).
struct Bracket {
  int lo, hi;
  double w;
};

Bracket bracket(double x, int n) {
  int lo = static_cast<int>(std::floor(x));
  if (lo >= n - 1) lo = n - 1;
  if (lo < 0) lo = 0;
  const double w = x - lo;
  return {lo, lo + 1 < n ? lo + 1 : lo, w};
}

Bracket bracket_periodic(double x) {
  const int lo = static_cast<int>(std::floor(x));
  return {lo, lo + 1, x - lo};  // CylindricalGrid::index wraps both
}

}  // namespace

double CylindricalVolume::sample(int f, double ri, double yj, double pk) const {
  ECHO4D_CHECK_MSG(grid_.contains_index(ri, yj), "sample outside the grid at index ("
                                                     << ri << ", " << yj << ") of "
                                                     << grid_.to_string());
  const std::vector<float>& v = fields_[f];
  const Bracket a = bracket(ri, grid_.nr), b = bracket(yj, grid_.ny);
  const Bracket c = bracket_periodic(pk);
  auto at_ = [&](int i, int j, int k) { return static_cast<double>(v[grid_.index(i, j, k)]); };
  auto lerp = [](double p, double q, double w) { return p + w * (q - p); };
  auto plane = [&](int k) {
    return lerp(lerp(at_(a.lo, b.lo, k), at_(a.hi, b.lo, k), a.w),
                lerp(at_(a.lo, b.hi, k), at_(a.hi, b.hi, k), a.w), b.w);
  };
  return lerp(plane(c.lo), plane(c.hi), c.w);
}

bool CylindricalVolume::covered(double ri, double yj, double pk) const {
  if (!grid_.contains_index(ri, yj)) return false;
  const Bracket a = bracket(ri, grid_.nr), b = bracket(yj, grid_.ny);
  const Bracket c = bracket_periodic(pk);
  for (int dk = 0; dk < 2; ++dk) {
    if (dk == 1 && c.w == 0) break;
    for (int dj = 0; dj < 2; ++dj) {
      if (dj == 1 && b.w == 0) break;
      for (int di = 0; di < 2; ++di) {
        if (di == 1 && a.w == 0) break;
        const int i = di ? a.hi : a.lo, j = dj ? b.hi : b.lo, k = dk ? c.hi : c.lo;
        if (coverage_[grid_.index(i, j, k)] == kNotData) return false;
      }
    }
  }
  return true;
}

void CylindricalVolume::unify_axis() {
  for (int j = 0; j < grid_.ny; ++j) {
    // The axis takes the best coverage any k has, and the mean over the k that have it: measured
    // slices outweigh gap fills, which are themselves interpolations of measured slices.
    std::uint8_t best = kNotData;
    for (int k = 0; k < grid_.nphi; ++k) {
      const std::uint8_t c = coverage_[grid_.index(0, j, k)];
      if (c == kMeasured || (c == kGapFilled && best == kNotData)) best = c;
    }
    for (auto& v : fields_) {
      double sum = 0;
      int count = 0;
      for (int k = 0; k < grid_.nphi; ++k) {
        if (coverage_[grid_.index(0, j, k)] != best) continue;
        sum += v[grid_.index(0, j, k)];
        ++count;
      }
      const float mean = static_cast<float>(sum / count);
      for (int k = 0; k < grid_.nphi; ++k) v[grid_.index(0, j, k)] = mean;
    }
    for (int k = 0; k < grid_.nphi; ++k) coverage_[grid_.index(0, j, k)] = best;
  }
}

}  // namespace echo4d::grid
