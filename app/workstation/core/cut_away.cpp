#include "app/workstation/core/cut_away.h"

#include <algorithm>
#include <cstdio>

namespace echo4d::workstation {

CutAway CutAway::whole(const Eigen::AlignedBox3d& bounds) {
  CutAway c;
  c.bounds = bounds;
  c.crop = bounds;
  return c;
}

CutAway CutAway::from_region(const Eigen::AlignedBox3d& bounds, const render::ClipRegion& region) {
  CutAway c = whole(bounds);
  if (region.crop) c.set_crop(*region.crop);
  if (region.plane) {
    c.plane_on = true;
    c.plane = *region.plane;
  }
  return c;
}

render::ClipRegion CutAway::region() const {
  render::ClipRegion r;
  if (crops()) r.crop = crop;
  if (plane_on) r.plane = plane;
  return r;
}

void CutAway::set_crop(const Eigen::AlignedBox3d& box) {
  Eigen::Vector3d lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = std::clamp(box.min()[a], bounds.min()[a], bounds.max()[a]);
    hi[a] = std::clamp(box.max()[a], bounds.min()[a], bounds.max()[a]);
    hi[a] = std::max(hi[a], lo[a]);
  }
  crop = Eigen::AlignedBox3d(lo, hi);
}

double CutAway::plane_depth() const {
  const double length = plane.normal.norm();
  return length > 0 ? (plane.normal.dot(bounds.center()) - plane.offset) / length : 0;
}

void CutAway::set_plane_depth(double depth) {
  plane.offset = plane.normal.dot(bounds.center()) - depth * plane.normal.norm();
}

void CutAway::clip_to_view(const Eigen::Vector3d& view_direction, double depth) {
  plane.normal = -view_direction.normalized();
  set_plane_depth(depth);
  plane_on = true;
}

bool CutAway::operator==(const CutAway& o) const {
  return bounds.min() == o.bounds.min() && bounds.max() == o.bounds.max() &&
         crop.min() == o.crop.min() && crop.max() == o.crop.max() && plane_on == o.plane_on &&
         plane.normal == o.plane.normal && plane.offset == o.plane.offset;
}

std::string clip_key(const render::ClipRegion& region) {
  std::string key;
  char text[256];
  if (region.crop) {
    const Eigen::AlignedBox3d& b = *region.crop;
    std::snprintf(text, sizeof text, "crop=%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", b.min().x(),
                  b.max().x(), b.min().y(), b.max().y(), b.min().z(), b.max().z());
    key += text;
  }
  if (region.plane) {
    const render::ClipPlane& p = *region.plane;
    std::snprintf(text, sizeof text, "%splane=%.17g,%.17g,%.17g,%.17g", key.empty() ? "" : "|",
                  p.normal.x(), p.normal.y(), p.normal.z(), p.offset);
    key += text;
  }
  return key;
}

}  // namespace echo4d::workstation
