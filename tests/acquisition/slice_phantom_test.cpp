// Slice planes (issue 16) against the analytic phantom: the phantom study sorted, then sliced by
// recon/slice, must show the phantom's echogenicity where the phantom puts each tissue, and "no
// data" exactly outside the probe's sector.
//
// The simulated frames carry unit-mean Rayleigh speckle (acquisition/probe_simulation.h), so a
// single pixel is the expected echo times a random factor with a standard deviation of 52%: the
// comparison is of means over many speckle cells, per tissue, against the same mean of the
// noise-free expectation gain·echo_mean(p)·e^{−a·|p|}/255 at the same points (|p| is the depth
// from the fan apex, the origin). Only points whose tissue is the same 2.5 mm around them in
// every axis direction count, so the sorting's interpolation (one grid cell, under 2 mm here)
// never mixes tissues into a mean.
#include <gtest/gtest.h>

#include <array>
#include <cmath>

#include "acquisition/phantom.h"
#include "acquisition/probe_simulation.h"
#include "acquisition/sorter.h"
#include "recon/slice/slice.h"
#include "synthetic_study.h"

namespace echo4d::acquisition {
namespace {

using namespace echo4d::acquisition::testing;

class SlicePhantom : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new ScratchDir("slice_phantom");
    options_.image_size = 128;
    options_.angles = 24;
    options_.phases = 2;
    options_.seed = 11;
    write_phantom_study(dir_->path() / "raw", Phantom(), options_);
    SortRequest r;
    r.manifest = dir_->path() / "raw" / "manifest.csv";
    r.probe = dir_->path() / "raw" / "probe.json";
    volumes_ = new std::vector<grid::CylindricalVolume>();
    sort_frames(r, [&](int, grid::CylindricalVolume&& v) {
      volumes_->push_back(std::move(v));
      return std::nullopt;
    });
  }
  static void TearDownTestSuite() {
    delete volumes_;
    delete dir_;
  }
  static inline ScratchDir* dir_ = nullptr;
  static inline std::vector<grid::CylindricalVolume>* volumes_ = nullptr;
  static inline AcquisitionOptions options_;
};

bool interior(const Phantom& phantom, const Eigen::Vector3d& p, double phase, Tissue tissue) {
  if (phantom.tissue_at(p, phase) != tissue) return false;
  for (int a = 0; a < 3; ++a)
    for (const double s : {-2.5, 2.5}) {
      Eigen::Vector3d q = p;
      q[a] += s;
      if (phantom.tissue_at(q, phase) != tissue) return false;
    }
  return true;
}

struct Means {
  double measured = 0, expected = 0;
  int count = 0;
};

TEST_F(SlicePhantom, EachTissueShowsThePhantomsEchoAndNoDataLiesOutsideTheSector) {
  ASSERT_EQ(volumes_->size(), 2u);
  const Phantom phantom;
  const ImagingParameters& imaging = options_.imaging;
  for (int phase_index = 0; phase_index < 2; ++phase_index) {
    const grid::CylindricalVolume& v = (*volumes_)[phase_index];
    const double phase = static_cast<double>(phase_index) / options_.phases;
    const PhaseState state = phantom.state(phase);
    for (const slice::NamedPlane named :
         {slice::NamedPlane::sagittal, slice::NamedPlane::axial, slice::NamedPlane::coronal}) {
      // Through the ventricle's centre on the probe axis.
      const Eigen::Vector3d centre(0, state.center_y_mm, 0);
      const int size = 160;
      const slice::SlicePlane plane = slice::frame_named(v.grid(), named, centre, size, size);
      const slice::SliceImage image = slice::sample_slice(v, 0, plane, size, size);
      std::array<Means, 2> tissues;  // blood, myocardium
      int inside_sector = 0, outside_sector = 0;
      for (int py = 0; py < size; ++py)
        for (int px = 0; px < size; ++px) {
          const Eigen::Vector3d p = plane.corner + (px + 0.5) * plane.pixel_mm * plane.u +
                                    (py + 0.5) * plane.pixel_mm * plane.v;
          const std::size_t n = static_cast<std::size_t>(py) * size + static_cast<std::size_t>(px);
          const std::string where = "phase " + std::to_string(phase_index) + " plane " +
                                    std::to_string(static_cast<int>(named)) + " pixel " +
                                    std::to_string(px) + "," + std::to_string(py);
          // The sector (default_probe_geometry): 40° half angle about the axis, depth 2–110 mm
          // from the fan apex. Two grid cells' margin either side of its edges, where the
          // volume's model mixes covered and uncovered samples.
          const double depth = p.norm();
          const double off_axis_deg = std::atan2(std::hypot(p.x(), p.z()), p.y()) * 180 / M_PI;
          const double margin_mm = 2 * std::max(v.grid().dr, v.grid().dy);
          const double margin_deg = margin_mm / std::max(depth, 1.0) * 180 / M_PI;
          const bool surely_in = off_axis_deg < 40 - margin_deg && depth > 2 + margin_mm &&
                                 depth < 110 - margin_mm &&
                                 std::hypot(p.x(), p.z()) < (v.grid().nr - 1) * v.grid().dr &&
                                 p.y() > v.grid().y0 && p.y() < v.grid().y(v.grid().ny - 1);
          const bool surely_out = off_axis_deg > 40 + margin_deg || depth > 110 + margin_mm;
          if (surely_in) {
            EXPECT_EQ(image.data[n], 1) << where;
            ++inside_sector;
          } else if (surely_out) {
            EXPECT_EQ(image.data[n], 0) << where;
            EXPECT_EQ(image.value[n], 0.0f) << where;
            ++outside_sector;
          }
          if (!image.data[n]) continue;
          for (int t = 0; t < 2; ++t) {
            const Tissue tissue = t == 0 ? Tissue::blood : Tissue::myocardium;
            if (!interior(phantom, p, phase, tissue)) continue;
            tissues[t].measured += image.value[n];
            tissues[t].expected += imaging.gain * phantom.echo_mean(p, state) *
                                   std::exp(-imaging.attenuation_per_mm * depth) / 255.0;
            ++tissues[t].count;
          }
        }
      const std::string what = "phase " + std::to_string(phase_index) + " plane " +
                               std::to_string(static_cast<int>(named));
      EXPECT_GT(inside_sector, size * size / 10) << what;
      if (named != slice::NamedPlane::axial) {
        EXPECT_GT(outside_sector, size * size / 20) << what;
      }
      for (int t = 0; t < 2; ++t) {
        // Hundreds of pixels over tens of speckle cells (0.35 × 0.7 mm in frames of 0.9 mm
        // pixels: nearly one independent cell per frame pixel): the mean's relative standard
        // deviation is a few percent; 12% is four of them. The blood's grey levels (~13 of 255)
        // round to integers in the frames, which biases its mean by under half a grey level (4%).
        ASSERT_GT(tissues[t].count, 100) << what << " tissue " << t;
        const double ratio = tissues[t].measured / tissues[t].expected;
        EXPECT_NEAR(ratio, 1.0, 0.12) << what << (t == 0 ? " blood" : " myocardium") << " over "
                                      << tissues[t].count << " pixels";
      }
    }
  }
}

}  // namespace
}  // namespace echo4d::acquisition
