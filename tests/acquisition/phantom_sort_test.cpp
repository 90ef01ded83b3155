// The phantom study through the sorter: the sorted volumes must show the analytic phantom's
// endocardium where the phantom puts it at each phase (acquisition/phantom.h is the truth), both
// with phases from the manifest and with phases gated from the EKG.
#include <gtest/gtest.h>

#include <cmath>

#include "acquisition/phantom.h"
#include "acquisition/probe_simulation.h"
#include "acquisition/sorter.h"
#include "acquisition/study.h"
#include "synthetic_study.h"

namespace echo4d::acquisition {
namespace {

using namespace echo4d::acquisition::testing;

struct Shell {
  double truth_mm = 0;     // mean endocardial radius over the grid's φ samples
  double measured_mm = 0;  // where the φ-averaged radial profile crosses blood/myocardium
};

// At depth row j: average the intensity over every φ half-plane (the speckle averages out, the
// ellipticity and twist smear the edge symmetrically), then find where the profile crosses the
// midpoint between the blood and myocardium echo levels.
Shell endocardium(const grid::CylindricalVolume& v, int j, const Phantom& phantom, double phase,
                  const ImagingParameters& imaging) {
  const grid::CylindricalGrid& g = v.grid();
  const PhantomParameters& pp = phantom.parameters();
  Shell s;
  int n = 0;
  for (int k = 0; k < g.nphi; ++k) {
    const auto r = phantom.inner_radius_mm(g.y(j), g.phi(k), phase);
    if (!r) continue;
    s.truth_mm += *r;
    ++n;
  }
  s.truth_mm /= n;
  std::vector<double> profile(g.nr, 0.0);
  for (int i = 0; i < g.nr; ++i) {
    int m = 0;
    for (int k = 0; k < g.nphi; ++k) {
      if (v.coverage_at(i, j, k) == grid::kNotData) continue;
      profile[i] += v.at(0, i, j, k);
      ++m;
    }
    profile[i] = m ? profile[i] / m : std::nan("");
  }
  // Echo levels as the simulated probe images them at this depth (intensity = grey / 255).
  const double attenuation = std::exp(-imaging.attenuation_per_mm * g.y(j));
  const double threshold =
      0.5 * (pp.blood_echo + pp.myocardium_echo) * imaging.gain / 255.0 * attenuation;
  // Walk inwards from the brightest radius (the wall or the pericardium just outside it): the
  // first drop below the threshold is the endocardium. (Walking outwards from the axis would stop
  // at the valve leaflet, which swings through the cavity in early filling.)
  int i = static_cast<int>(std::max_element(profile.begin(), profile.end(),
                                            [](double a, double b) {
                                              return std::isnan(a) || (!std::isnan(b) && a < b);
                                            }) -
                           profile.begin());
  while (i > 0 && profile[i - 1] >= threshold) --i;
  s.measured_mm = std::nan("");
  if (i > 0) {
    const double w = (threshold - profile[i - 1]) / (profile[i] - profile[i - 1]);
    s.measured_mm = g.r(i - 1) + w * g.dr;
  }
  return s;
}

class PhantomSort : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new ScratchDir("phantom_sort");
    options_.image_size = 128;
    options_.angles = 12;
    options_.phases = 4;
    options_.seed = 5;
    write_phantom_study(dir_->path() / "raw", Phantom(), options_);
  }
  static void TearDownTestSuite() { delete dir_; }

  static void expect_shells(const std::vector<grid::CylindricalVolume>& volumes) {
    const Phantom phantom;
    ASSERT_EQ(volumes.size(), 4u);
    std::vector<double> truths;
    for (int p = 0; p < 4; ++p) {
      const double phase = static_cast<double>(p) / options_.phases;  // regular beats
      const grid::CylindricalVolume& v = volumes[p];
      const double yc = phantom.state(phase).center_y_mm;
      // Rows within 4 mm of the ventricle's centre, where the endocardium is nearly vertical.
      int rows = 0;
      for (int j = 0; j < v.grid().ny; ++j) {
        if (std::fabs(v.grid().y(j) - yc) > 4.0) continue;
        const Shell s = endocardium(v, j, phantom, phase, options_.imaging);
        // One pixel (0.9 mm) plus a third for the φ-averaged edge of an elliptical, twisted
        // section: well under the 6 mm the cavity radius changes over the cycle.
        EXPECT_NEAR(s.measured_mm, s.truth_mm, 1.2)
            << "phase " << p << " depth " << v.grid().y(j) << " mm";
        truths.push_back(s.truth_mm);
        ++rows;
      }
      EXPECT_GE(rows, 8) << "phase " << p;
    }
    // The test discriminates phases: the true radius moves by many tolerances over the cycle.
    EXPECT_GT(*std::max_element(truths.begin(), truths.end()) -
                  *std::min_element(truths.begin(), truths.end()),
              4.0);
  }

  static std::vector<grid::CylindricalVolume> sort(const SortRequest& req) {
    std::vector<grid::CylindricalVolume> volumes;
    sort_frames(req, [&](int, grid::CylindricalVolume&& v) {
      volumes.push_back(std::move(v));
      return std::nullopt;  // keeps every volume
    });
    return volumes;
  }

  static SortRequest request() {
    SortRequest r;
    r.manifest = dir_->path() / "raw" / "manifest.csv";
    r.probe = dir_->path() / "raw" / "probe.json";
    return r;
  }

  static inline ScratchDir* dir_ = nullptr;
  static inline AcquisitionOptions options_;
};

TEST_F(PhantomSort, ManifestPhasesReproduceTheEndocardiumAtEveryPhase) {
  expect_shells(sort(request()));
}

TEST_F(PhantomSort, EkgGatedPhasesGiveTheSameVolumes) {
  SortRequest gated = request();
  gated.ekg = dir_->path() / "raw" / "ekg.csv";
  gated.gating = {options_.phases, options_.rr_interval_s / options_.phases, 0.2};
  const auto a = sort(request());
  const auto b = sort(gated);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t p = 0; p < a.size(); ++p) {
    const auto x = a[p].field(0), y = b[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
  }
  expect_shells(b);
}

// An EKG-gated study keeps its trace: study.json's gating.r_peaks_s are ekg.csv's R waves, read
// back exactly; a manifest-gated study has none.
TEST_F(PhantomSort, AnEkgGatedStudyKeepsItsRWaves) {
  SortRequest gated = request();
  gated.ekg = dir_->path() / "raw" / "ekg.csv";
  gated.gating = {options_.phases, options_.rr_interval_s / options_.phases, 0.2};
  const fs::path out = dir_->path() / "gated_study";
  sort_study(gated, out);
  const Study study = read_study(out);
  const EkgTrace trace = read_ekg_csv(*gated.ekg);
  ASSERT_GE(trace.r_peaks_s.size(), 3u);
  EXPECT_EQ(study.record.gating.source, "ekg");
  EXPECT_EQ(study.record.gating.r_peaks_s, trace.r_peaks_s);

  // With an arrhythmia, the rejected beats come back as the sort reported them.
  AcquisitionOptions irregular = options_;
  irregular.image_size = 64;
  irregular.arrhythmia = true;
  write_phantom_study(dir_->path() / "irregular_raw", Phantom(), irregular);
  SortRequest r = gated;
  r.manifest = dir_->path() / "irregular_raw" / "manifest.csv";
  r.probe = dir_->path() / "irregular_raw" / "probe.json";
  r.ekg = dir_->path() / "irregular_raw" / "ekg.csv";
  r.allow_gaps = true;
  const StudyRecord sorted = sort_study(r, dir_->path() / "irregular_study");
  ASSERT_FALSE(sorted.qc.rejected_beats.empty());
  const Study back = read_study(dir_->path() / "irregular_study");
  ASSERT_EQ(back.record.qc.rejected_beats.size(), sorted.qc.rejected_beats.size());
  for (std::size_t b = 0; b < sorted.qc.rejected_beats.size(); ++b) {
    EXPECT_EQ(back.record.qc.rejected_beats[b].index, sorted.qc.rejected_beats[b].index);
    EXPECT_EQ(back.record.qc.rejected_beats[b].start_s, sorted.qc.rejected_beats[b].start_s);
  }
  EXPECT_EQ(back.record.qc.median_rr_s, sorted.qc.median_rr_s);

  const fs::path plain = dir_->path() / "manifest_study";
  sort_study(request(), plain);
  EXPECT_TRUE(read_study(plain).record.gating.r_peaks_s.empty());
}

}  // namespace
}  // namespace echo4d::acquisition
