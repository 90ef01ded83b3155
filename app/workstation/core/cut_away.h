// The study's cut-away (issue 16), shared by every panel: a crop box within the volume's bounds
// and one clip plane, both in the volume's world frame (mm). The window edits this value and
// hands its render::ClipRegion to every panel's RenderRequest (ViewSpec::clip), so each panel
// renders the same region. A crop covering the whole volume is no crop at all: the region is
// then inactive and the render is the unclipped one, bit for bit (and from the same cache entry).
#pragma once

#include <Eigen/Geometry>
#include <string>

#include "render/clip_region.h"

namespace echo4d::workstation {

struct CutAway {
  Eigen::AlignedBox3d bounds =
      Eigen::AlignedBox3d(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
  Eigen::AlignedBox3d crop = bounds;  // within bounds; equal to it: no crop
  bool plane_on = false;
  render::ClipPlane plane;  // keeps n·x <= d; used only when plane_on

  // The whole volume of `bounds`, no plane (inactive).
  static CutAway whole(const Eigen::AlignedBox3d& bounds);
  // A region as `--crop` and `--clip` give it: the crop clamped to the bounds (outside them
  // there is nothing to cut), the plane as given.
  static CutAway from_region(const Eigen::AlignedBox3d& bounds, const render::ClipRegion& region);

  bool crops() const { return crop.min() != bounds.min() || crop.max() != bounds.max(); }
  bool active() const { return crops() || plane_on; }
  // What the renderers get: the crop only when it leaves part of the volume out, the plane
  // only when it is on.
  render::ClipRegion region() const;

  // Sets the crop, clamped into the bounds; per axis min <= max (a min above its max is lifted
  // to it).
  void set_crop(const Eigen::AlignedBox3d& box);

  // The plane's depth: it passes through centre − depth·n̂ (n̂ the unit normal), so with a normal
  // towards the viewer the depth is how far past the volume's centre the cut goes.
  double plane_depth() const;
  void set_plane_depth(double depth);  // moves the plane along its normal
  // "Clip to view plane": the normal towards the eye (−view_direction, unit) and the plane
  // `depth` mm beyond the centre along the view, so what lies between the eye and it is cut
  // away. Turns the plane on.
  void clip_to_view(const Eigen::Vector3d& view_direction, double depth);

  bool operator==(const CutAway& other) const;
};

// Every number of a region at full precision (its part of ViewSpec::key); empty when inactive.
std::string clip_key(const render::ClipRegion& region);

}  // namespace echo4d::workstation
