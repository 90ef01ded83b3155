// The analytic phantom (ground truth of every acquisition test) checked against closed forms and
// an independent numerical integration, and the simulated probe's slices checked for brightness,
// masking, determinism and thread-count independence.
#include "acquisition/phantom.h"

#include <gtest/gtest.h>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "acquisition/probe.h"
#include "acquisition/probe_simulation.h"
#include "render/util/error.h"
#include "tests/scratch_dir.h"

namespace echo4d::acquisition {
namespace {

namespace fs = std::filesystem;
using echo4d::testing::ScratchDir;
constexpr double kPi = std::numbers::pi;

std::vector<std::string> read_lines(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// The documented model, written out here independently of the phantom's code: the radius of a
// twisted elliptical prolate surface of semi-axes (A, B) at depth y and azimuth ψ.
double model_radius(const PhaseState& s, double A, double B, double ellipticity, double y,
                    double azimuth) {
  const double twist = s.twist_apex_rad + (s.twist_base_rad - s.twist_apex_rad) *
                                              (y - s.apex_y_mm) / (s.base_y_mm - s.apex_y_mm);
  const double u = (y - s.center_y_mm) / B;
  return A * (1.0 + ellipticity * std::cos(2.0 * (azimuth - twist))) * std::sqrt(1.0 - u * u);
}

double end_systole_phase(const Phantom& phantom) {
  double best = 0.0, best_c = -1.0;
  for (int i = 0; i < 10000; ++i) {
    const double f = i / 10000.0;
    const double c = phantom.state(f).contraction;
    if (c > best_c) best_c = c, best = f;
  }
  return best;
}

Eigen::Vector3d at(double r, double y, double azimuth) {
  return {r * std::cos(azimuth), y, r * std::sin(azimuth)};
}

const std::vector<double> kPhases = {0.0, 0.13, 0.27, 0.39, 0.5, 0.62, 0.8, 0.95};

TEST(Phantom, StateFollowsTheDocumentedModelAtEndDiastoleAndEndSystole) {
  const Phantom phantom;
  const PhantomParameters& p = phantom.parameters();
  const PhaseState ed = phantom.state(0.0);
  EXPECT_EQ(ed.contraction, 0.0);
  EXPECT_EQ(ed.cavity_short_mm, p.cavity_short_ed_mm);
  EXPECT_EQ(ed.cavity_long_mm, p.cavity_long_ed_mm);
  EXPECT_EQ(ed.wall_mm, p.wall_ed_mm);
  EXPECT_DOUBLE_EQ(ed.center_y_mm, p.apex_depth_mm + p.cavity_long_ed_mm + p.wall_ed_mm);
  EXPECT_DOUBLE_EQ(ed.base_y_mm, ed.center_y_mm + p.base_fraction * p.cavity_long_ed_mm);
  EXPECT_EQ(ed.twist_apex_rad, 0.0);
  // End-systole: contraction reaches 1 where g(f) = 1/2, i.e. f + skew·(1 − cos 2πf)/(2π) = 1/2.
  const double es = end_systole_phase(phantom);
  EXPECT_NEAR(es + p.systolic_skew * (1 - std::cos(2 * kPi * es)) / (2 * kPi), 0.5, 2e-4);
  const PhaseState s = phantom.state(es);
  EXPECT_NEAR(s.contraction, 1.0, 1e-6);
  EXPECT_NEAR(s.cavity_short_mm, p.cavity_short_es_mm, 1e-5);
  EXPECT_NEAR(s.wall_mm, p.wall_es_mm, 1e-5);
  EXPECT_NEAR(s.twist_apex_rad, p.twist_apex_es_deg * kPi / 180, 1e-7);
  EXPECT_NEAR(s.twist_base_rad, p.twist_base_es_deg * kPi / 180, 1e-7);
  EXPECT_LT(es, 0.5) << "systole must be shorter than diastole";
  // The valve is closed through systole and wide open in early filling.
  for (double f : {0.0, 0.1, 0.2, 0.3, es}) EXPECT_LT(phantom.state(f).leaflet_angle_rad, 0.02);
  EXPECT_GT(phantom.state(p.early_filling_phase).leaflet_angle_rad, 60.0 * kPi / 180);
}

TEST(Phantom, ShellSurfacesAgreeWithTheClosedFormAndClassifyCorrectly) {
  const Phantom phantom;
  const double e = phantom.parameters().ellipticity;
  const double margin = 0.3;  // mm either side of a surface
  int checked = 0;
  for (double f : kPhases) {
    const PhaseState s = phantom.state(f);
    // Depths between the cavity's tip and the lowest reach of the open leaflet, so every point
    // tested is either blood, myocardium or outside.
    const double y_low = s.center_y_mm - 0.85 * s.cavity_long_mm;
    const double y_high = s.base_y_mm - s.leaflet_length_mm - 1.0;
    for (double y = y_low; y <= y_high; y += 2.5)
      for (int a = 0; a < 24; ++a) {
        const double psi = a * 2 * kPi / 24 + 0.1;
        const double inner = model_radius(s, s.cavity_short_mm, s.cavity_long_mm, e, y, psi);
        const double outer = model_radius(s, s.outer_short_mm, s.outer_long_mm, e, y, psi);
        ASSERT_TRUE(phantom.inner_radius_mm(y, psi, f).has_value());
        EXPECT_NEAR(*phantom.inner_radius_mm(y, psi, f), inner, 1e-9);
        EXPECT_NEAR(*phantom.outer_radius_mm(y, psi, f), outer, 1e-9);
        ASSERT_GT(outer - inner, 2 * margin);
        SCOPED_TRACE("phase " + std::to_string(f) + " y " + std::to_string(y) + " psi " +
                     std::to_string(psi));
        EXPECT_EQ(phantom.tissue_at(at(inner - margin, y, psi), f), Tissue::blood);
        EXPECT_EQ(phantom.tissue_at(at(inner + margin, y, psi), f), Tissue::myocardium);
        EXPECT_EQ(phantom.tissue_at(at(outer - margin, y, psi), f), Tissue::myocardium);
        EXPECT_EQ(phantom.tissue_at(at(outer + margin, y, psi), f), Tissue::outside);
        EXPECT_TRUE(phantom.inside_cavity(at(inner - margin, y, psi), f));
        EXPECT_FALSE(phantom.inside_cavity(at(inner + margin, y, psi), f));
        ++checked;
      }
  }
  EXPECT_GT(checked, 1000);
}

TEST(Phantom, OpenAtTheBasePlaneAndClosedAtTheTips) {
  const Phantom phantom;
  for (double f : kPhases) {
    const PhaseState s = phantom.state(f);
    // Beyond the base plane (past the leaflet's thickness) everything is outside, even in line
    // with the wall.
    const double y = s.base_y_mm + 2.0;
    for (double r : {0.0, 0.5 * s.cavity_short_mm, s.cavity_short_mm + 0.5 * s.wall_mm})
      EXPECT_EQ(phantom.tissue_at(at(r, y, 0.7), f), Tissue::outside);
    EXPECT_FALSE(phantom.inner_radius_mm(y, 0.7, f).has_value());
    // Beyond the tips of the surfaces there is no radius; on the axis just inside the
    // epicardial apex it is myocardium, just outside it is outside.
    EXPECT_FALSE(phantom.outer_radius_mm(s.apex_y_mm - 0.1, 0.0, f).has_value());
    EXPECT_EQ(phantom.tissue_at(at(0, s.apex_y_mm + 0.2, 0), f), Tissue::myocardium);
    EXPECT_EQ(phantom.tissue_at(at(0, s.apex_y_mm - 0.2, 0), f), Tissue::outside);
    const double cavity_tip = s.center_y_mm - s.cavity_long_mm;
    EXPECT_EQ(phantom.tissue_at(at(0, cavity_tip + 0.2, 0), f), Tissue::blood);
    EXPECT_EQ(phantom.tissue_at(at(0, cavity_tip - 0.2, 0), f), Tissue::myocardium);
  }
}

TEST(Phantom, LeafletHingesOnTheBaseAndSwingsIntoTheCavity) {
  const Phantom phantom;
  const double thickness = phantom.parameters().leaflet_thickness_mm;
  for (int i = 0; i < 40; ++i) {
    const double f = i / 40.0;
    const PhaseState s = phantom.state(f);
    // The disc's centre, half a length along the plate from the hinge (x right, y deeper; the
    // plate turns from +x towards the apex, −y).
    const double a = s.leaflet_angle_rad;
    const double half = 0.5 * s.leaflet_length_mm;
    const Eigen::Vector3d centre(s.leaflet_hinge_x_mm + half * std::cos(a),
                                 s.base_y_mm - half * std::sin(a), 0.0);
    const Eigen::Vector3d normal(std::sin(a), std::cos(a), 0.0);
    SCOPED_TRACE("phase " + std::to_string(f));
    EXPECT_EQ(phantom.tissue_at(centre, f), Tissue::leaflet);
    EXPECT_EQ(phantom.tissue_at(centre + 0.4 * thickness * normal, f), Tissue::leaflet);
    EXPECT_NE(phantom.tissue_at(centre + 0.6 * thickness * normal, f), Tissue::leaflet);
    EXPECT_NE(phantom.tissue_at(centre + Eigen::Vector3d(0, 0, 1.02 * half), f), Tissue::leaflet);
    EXPECT_TRUE(phantom.inside_cavity(centre, f) || a < 0.05)
        << "an open leaflet lies inside the cavity";
  }
  // Closed: it covers the middle of the opening; open: the middle of the opening is blood.
  const double open = phantom.parameters().early_filling_phase;
  EXPECT_EQ(phantom.tissue_at(at(0, phantom.state(0.0).base_y_mm, 0), 0.0), Tissue::leaflet);
  EXPECT_EQ(phantom.tissue_at(at(0, phantom.state(open).base_y_mm - 0.1, 0), open), Tissue::blood);
}

TEST(Phantom, EchoMeanIsTheDocumentedEchogenicityAndTurnsWithTheTwist) {
  const Phantom phantom;
  const PhantomParameters& p = phantom.parameters();
  const double es = end_systole_phase(phantom);
  for (double f : {0.0, es}) {
    const PhaseState s = phantom.state(f);
    const double y = s.center_y_mm - 5.0;
    const double twist = s.twist_apex_rad + (s.twist_base_rad - s.twist_apex_rad) *
                                                (y - s.apex_y_mm) / (s.base_y_mm - s.apex_y_mm);
    for (int a = 0; a < 36; ++a) {
      const double psi = a * kPi / 18;
      const double mid =
          0.5 * (*phantom.inner_radius_mm(y, psi, f) + *phantom.outer_radius_mm(y, psi, f));
      EXPECT_NEAR(phantom.echo_mean(at(mid, y, psi), f),
                  p.myocardium_echo * (1 + p.myocardium_texture * std::cos(4 * (psi - twist))),
                  1e-12);
      EXPECT_EQ(phantom.echo_mean(at(0.5 * mid, y, psi), f), p.blood_echo);
      const double outer = *phantom.outer_radius_mm(y, psi, f);
      EXPECT_EQ(phantom.echo_mean(at(outer + 0.5, y, psi), f), p.pericardium_echo);
      EXPECT_EQ(phantom.echo_mean(at(outer + 10.0, y, psi), f), p.tissue_echo);
    }
  }
  // At end-systole the texture has visibly turned (4τ is tens of degrees at this depth).
  EXPECT_GT(std::fabs(phantom.state(es).twist_apex_rad), 5 * kPi / 180);
}

// The cavity volume by counting the centres of 0.5 mm voxels inside it, against the closed form.
// The voxel layers are aligned with the flat base cut (centres h/2 below it), so only the curved
// surface contributes discretisation error.
double counted_cavity_ml(const Phantom& phantom, double f) {
  const PhaseState s = phantom.state(f);
  const double h = 0.5;
  const double half_width = s.cavity_short_mm * (1 + phantom.parameters().ellipticity) + 1;
  const double lowest = s.center_y_mm - s.cavity_long_mm - 1;
  long inside = 0;
  for (double y = s.base_y_mm - h / 2; y > lowest; y -= h)
    for (double x = -half_width + h / 2; x < half_width; x += h)
      for (double z = -half_width + h / 2; z < half_width; z += h)
        inside += phantom.inside_cavity({x, y, z}, f);
  return static_cast<double>(inside) * h * h * h / 1000.0;
}

TEST(Phantom, CavityVolumeMatchesVoxelCountAndShrinksInSystole) {
  PhantomParameters strongly_elliptic;  // makes the (1 + e²/2) area factor 8%, the twist large
  strongly_elliptic.ellipticity = 0.4;
  strongly_elliptic.twist_apex_es_deg = 40;
  for (const Phantom& shape : {Phantom{}, Phantom{strongly_elliptic}}) {
    for (double f : {0.0, end_systole_phase(shape), 0.7}) {
      const double closed = shape.cavity_volume_ml(f);
      // The curved-surface voxel errors mostly cancel: on these shapes the count is within
      // 3.5e-4 of the closed form (measured). 1e-3 leaves a margin for other phases and still
      // catches the default shape's 0.18% ellipticity term.
      EXPECT_NEAR(counted_cavity_ml(shape, f), closed, 1e-3 * closed)
          << "phase " << f << " ellipticity " << shape.parameters().ellipticity;
    }
  }
  const Phantom phantom;
  const double es = end_systole_phase(phantom);
  const double ed_ml = phantom.cavity_volume_ml(0.0);
  const double es_ml = phantom.cavity_volume_ml(es);
  EXPECT_LT(es_ml, ed_ml);
  const double ejection_fraction = (ed_ml - es_ml) / ed_ml;
  EXPECT_GT(ejection_fraction, 0.5);
  EXPECT_LT(ejection_fraction, 0.75);
  // Cavity volume falls monotonically through systole and rises through diastole.
  double previous = ed_ml;
  for (double f = 0.01; f <= es; f += 0.01) {
    EXPECT_LT(phantom.cavity_volume_ml(f), previous) << f;
    previous = phantom.cavity_volume_ml(f);
  }
  for (double f = es + 0.01; f < 1.0; f += 0.01) {
    EXPECT_GT(phantom.cavity_volume_ml(f), previous) << f;
    previous = phantom.cavity_volume_ml(f);
  }
  // Muscle is nearly incompressible: the default wall thickening keeps its volume within 5%.
  EXPECT_NEAR(phantom.myocardium_volume_ml(es), phantom.myocardium_volume_ml(0.0),
              0.05 * phantom.myocardium_volume_ml(0.0));
}

std::vector<double> state_fields(const PhaseState& s) {
  return {s.contraction,       s.cavity_short_mm,   s.cavity_long_mm, s.wall_mm,
          s.center_y_mm,       s.base_y_mm,         s.twist_apex_rad, s.twist_base_rad,
          s.leaflet_angle_rad, s.leaflet_hinge_x_mm};
}

TEST(Phantom, ShapeIsPeriodicAndSmoothInPhase) {
  const Phantom phantom;
  const auto fields0 = state_fields(phantom.state(0.0));
  const auto fields1 = state_fields(phantom.state(1.0));
  const auto just_before = state_fields(phantom.state(1.0 - 1e-9));
  const auto shifted = state_fields(phantom.state(-0.25));
  const auto reference = state_fields(phantom.state(0.75));
  for (std::size_t i = 0; i < fields0.size(); ++i) {
    EXPECT_EQ(fields1[i], fields0[i]) << "field " << i;
    // Continuity across the wrap: every bump and warp must itself be periodic.
    EXPECT_NEAR(just_before[i], fields0[i], 1e-6) << "field " << i;
    EXPECT_NEAR(shifted[i], reference[i], 1e-12) << "field " << i;
  }
  // Smooth: second differences at h = 1e-3 stay below 1e-3 of each field's range (a jump of 0.1%
  // of the range or a kink of one range per cycle would exceed it), sampled over two cycles.
  const double h = 1e-3;
  std::vector<double> low(fields0.size(), 1e300), high(fields0.size(), -1e300),
      worst(fields0.size(), 0);
  for (double f = -0.5; f < 1.5; f += h) {
    const auto a = state_fields(phantom.state(f - h));
    const auto b = state_fields(phantom.state(f));
    const auto c = state_fields(phantom.state(f + h));
    for (std::size_t i = 0; i < b.size(); ++i) {
      low[i] = std::min(low[i], b[i]);
      high[i] = std::max(high[i], b[i]);
      worst[i] = std::max(worst[i], std::fabs(a[i] - 2 * b[i] + c[i]));
    }
  }
  for (std::size_t i = 0; i < worst.size(); ++i) {
    EXPECT_GT(high[i] - low[i], 0.0) << "field " << i << " never moves";
    EXPECT_LT(worst[i], 1e-3 * (high[i] - low[i])) << "field " << i;
  }
}

TEST(Phantom, WholeVentricleLiesInsideTheDefaultSectorAtEveryPhase) {
  const Phantom phantom;
  const double pericardium = phantom.parameters().pericardium_mm;
  for (int size : {128, 512}) {
    const ProbeGeometry probe = default_probe_geometry(size);
    for (int i = 0; i < 20; ++i) {
      const double f = i / 20.0;
      const PhaseState s = phantom.state(f);
      EXPECT_LT(s.base_y_mm + 5.0, probe.sector.max_depth_mm);
      for (double y = s.apex_y_mm; y <= s.base_y_mm; y += 0.5)
        for (int a = 0; a < 36; ++a) {
          const double psi = a * kPi / 18;
          const auto outer = phantom.outer_radius_mm(y, psi, f);
          if (!outer) continue;
          // The slice at θ = ψ shows this point at s = +r, the one at θ = ψ − 180° at s = −r.
          for (double sign : {1.0, -1.0}) {
            const double column = probe.column_of_radius(sign * (*outer + pericardium));
            EXPECT_TRUE(probe.is_data_pixel(column, probe.row_of_depth(y)))
                << "size " << size << " phase " << f << " y " << y << " psi " << psi;
          }
        }
    }
  }
}

TEST(Phantom, RejectsBadParameters) {
  PhantomParameters p;
  p.base_fraction = 1.2;
  EXPECT_THROW(Phantom{p}, InputError);
  p = {};
  p.cavity_short_es_mm = -1;
  try {
    Phantom{p};
    ADD_FAILURE();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cavity_short_es_mm"), std::string::npos);
  }
}

// ---- the simulated probe ----

SliceRequest request_for(int angle_index, int angles, double phase, std::uint64_t seed) {
  return {angle_index * kPi / angles, phase, seed, angle_index, 0};
}

TEST(ProbeSimulation, MyocardiumIsBrightAndBloodDarkOnAverageOverSpeckle) {
  const Phantom phantom;
  const ProbeGeometry probe = default_probe_geometry(64);
  const auto mask = probe.data_mask();
  const ImagingParameters imaging;
  const PhaseState s = phantom.state(0.0);
  // A pixel in the middle of the wall (right half of the θ = 0 slice, x = s) and one in the
  // blood pool, at the depth of the ventricle's centre.
  const int row = static_cast<int>(std::lround(probe.row_of_depth(s.center_y_mm)));
  const double y = probe.plane_point(0, row).y_mm;
  const double mid_wall =
      0.5 * (*phantom.inner_radius_mm(y, 0, 0) + *phantom.outer_radius_mm(y, 0, 0));
  const int wall_column = static_cast<int>(std::lround(probe.column_of_radius(mid_wall)));
  const int blood_column = static_cast<int>(std::floor(probe.axis_column)) + 1;
  const auto expected = [&](int column, Tissue tissue) {
    const PlanePoint q = probe.plane_point(column, row);
    const Eigen::Vector3d point(q.s_mm, q.y_mm, 0.0);
    EXPECT_EQ(phantom.tissue_at(point, 0.0), tissue);
    return imaging.gain * phantom.echo_mean(point, 0.0) *
           std::exp(-imaging.attenuation_per_mm * std::hypot(q.s_mm, q.y_mm));
  };
  const double wall_expected = expected(wall_column, Tissue::myocardium);
  const double blood_expected = expected(blood_column, Tissue::blood);
  const int seeds = 400;
  double wall_sum = 0, blood_sum = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    const GreyImage image = simulate_slice(phantom, probe, mask, request_for(0, 8, 0.0, seed));
    wall_sum += image.at(wall_column, row);
    blood_sum += image.at(blood_column, row);
  }
  // Unit-mean Rayleigh speckle has σ/mean = √(4/π − 1) ≈ 0.523, so the mean of 400 frames is
  // within 4 standard errors (10.5%) with overwhelming probability; rounding adds ≤ 0.5 grey.
  const double rel = 4 * 0.523 / std::sqrt(seeds);
  EXPECT_NEAR(wall_sum / seeds, wall_expected, rel * wall_expected + 0.5);
  EXPECT_NEAR(blood_sum / seeds, blood_expected, rel * blood_expected + 0.5);
  EXPECT_GT(wall_sum, 5 * blood_sum);
  EXPECT_GT(wall_expected, 60.0);
}

TEST(ProbeSimulation, OutsideTheSectorIsExactlyBlack) {
  const Phantom phantom;
  for (int size : {16, 64, 100}) {
    const ProbeGeometry probe = default_probe_geometry(size);
    const auto mask = probe.data_mask();
    for (int seed = 1; seed <= 3; ++seed) {
      const GreyImage image = simulate_slice(phantom, probe, mask, request_for(1, 5, 0.3, seed));
      long data_nonzero = 0, data = 0;
      for (int v = 0; v < size; ++v)
        for (int c = 0; c < size; ++c) {
          const bool is_data = probe.is_data_pixel(c, v);
          if (!is_data) {
            EXPECT_EQ(image.at(c, v), 0) << c << "," << v;
          }
          data += is_data;
          data_nonzero += is_data && image.at(c, v) != 0;
        }
      // The top corners are far outside a 40° fan.
      EXPECT_EQ(image.at(0, 0), 0);
      EXPECT_EQ(image.at(size - 1, 1), 0);
      EXPECT_GT(data_nonzero, 0.9 * static_cast<double>(data)) << "size " << size;
    }
  }
}

TEST(ProbeSimulation, SameSeedSameBytesDifferentSeedDifferentSpeckle) {
  const Phantom phantom;
  const ProbeGeometry probe = default_probe_geometry(64);
  const auto mask = probe.data_mask();
  const auto slice = [&](int angle_index, int phase_index, std::uint64_t seed) {
    SliceRequest r = request_for(angle_index, 8, 0.25, seed);
    r.phase_index = phase_index;
    return simulate_slice(phantom, probe, mask, r).pixels;
  };
  const auto base = slice(3, 2, 7);
  EXPECT_EQ(base, slice(3, 2, 7));
  const auto fraction_differing = [&](const std::vector<std::uint8_t>& other) {
    long differ = 0, data = 0;
    for (std::size_t i = 0; i < base.size(); ++i) {
      data += mask[i];
      differ += mask[i] && base[i] != other[i];
    }
    return static_cast<double>(differ) / static_cast<double>(data);
  };
  EXPECT_GT(fraction_differing(slice(3, 2, 8)), 0.5);
  // The speckle also depends on the frame's indices (the angle index, here with the same angle).
  SliceRequest same_angle_other_index = request_for(3, 8, 0.25, 7);
  same_angle_other_index.phase_index = 2;
  same_angle_other_index.angle_index = 4;
  EXPECT_GT(fraction_differing(simulate_slice(phantom, probe, mask, same_angle_other_index).pixels),
            0.5);
  EXPECT_GT(fraction_differing(slice(3, 3, 7)), 0.5);
}

TEST(ProbeSimulation, AcquisitionPlanIsGatedEveryOtherBeat) {
  AcquisitionOptions o;
  o.angles = 6;
  o.phases = 8;
  const AcquisitionPlan plan = plan_acquisition(o);
  ASSERT_EQ(plan.r_peaks_s.size(), static_cast<std::size_t>(2 * o.angles + 1));
  EXPECT_EQ(plan.r_peaks_s.front(), o.first_r_peak_s);
  for (std::size_t b = 1; b < plan.r_peaks_s.size(); ++b)
    EXPECT_NEAR(plan.r_peaks_s[b] - plan.r_peaks_s[b - 1], o.rr_interval_s, 1e-12);
  EXPECT_NEAR(plan.interval_s, o.rr_interval_s / o.phases, 1e-15);
  ASSERT_EQ(plan.frames.size(), static_cast<std::size_t>(o.angles * o.phases));
  for (int a = 0; a < o.angles; ++a)
    for (int k = 0; k < o.phases; ++k) {
      const FrameRecord& f = plan.frames[static_cast<std::size_t>(a * o.phases + k)];
      EXPECT_EQ(f.angle_index, a);
      EXPECT_EQ(f.phase_index, k);
      EXPECT_NEAR(f.angle_deg, 180.0 * a / o.angles, 1e-12);
      // Angle a is recorded in beat 2a: R wave 2a plus k intervals.
      EXPECT_NEAR(f.time_s,
                  o.first_r_peak_s + 2 * a * o.rr_interval_s + k * o.rr_interval_s / o.phases,
                  1e-12);
      EXPECT_EQ(f.heart_phase, static_cast<double>(k) / o.phases);
      char name[64];
      std::snprintf(name, sizeof name, "frames/a%03d_p%02d.png", a, k);
      EXPECT_EQ(f.file, name);
    }
}

TEST(ProbeSimulation, ArrhythmiaAddsVariabilityAndOnePrematureBeat) {
  AcquisitionOptions o;
  o.angles = 10;
  o.phases = 8;
  o.arrhythmia = true;
  const AcquisitionPlan plan = plan_acquisition(o);
  const int premature = 2 * (o.angles / 2);
  std::vector<double> ratios;
  for (std::size_t b = 1; b < plan.r_peaks_s.size(); ++b)
    ratios.push_back((plan.r_peaks_s[b] - plan.r_peaks_s[b - 1]) / o.rr_interval_s);
  int varied = 0;
  for (int b = 0; b < static_cast<int>(ratios.size()); ++b) {
    if (b == premature) {
      EXPECT_NEAR(ratios[b], 0.6, 0.6 * 0.031);
    } else if (b == premature + 1) {
      EXPECT_NEAR(ratios[b], 1.35, 1.35 * 0.031);
    } else {
      EXPECT_NEAR(ratios[b], 1.0, 0.031);
      varied += std::fabs(ratios[b] - 1.0) > 1e-4;
    }
  }
  EXPECT_GT(varied, 10);
  // Frames recorded after the premature beat's end belong to the next beat: their heart phase is
  // measured from the early R wave.
  int spilled = 0;
  for (const FrameRecord& f : plan.frames) {
    EXPECT_GE(f.heart_phase, 0.0);
    EXPECT_LT(f.heart_phase, 1.0);
    if (f.angle_index != premature / 2) continue;
    const double r_end = plan.r_peaks_s[static_cast<std::size_t>(premature + 1)];
    if (f.time_s >= r_end) {
      ++spilled;
      EXPECT_NEAR(f.heart_phase, (f.time_s - r_end) / (plan.r_peaks_s[premature + 2] - r_end),
                  1e-12);
    } else {
      EXPECT_NEAR(f.heart_phase,
                  (f.time_s - plan.r_peaks_s[premature]) / (r_end - plan.r_peaks_s[premature]),
                  1e-12);
    }
  }
  EXPECT_EQ(spilled, 3);  // phases k with k/8 ≥ 0.6·(1 ± 3%): k = 5, 6, 7
  // Same seed, same rhythm; another seed, another variability.
  EXPECT_EQ(plan_acquisition(o).r_peaks_s, plan.r_peaks_s);
  o.seed = 2;
  EXPECT_NE(plan_acquisition(o).r_peaks_s, plan.r_peaks_s);
}

TEST(ProbeSimulation, StudyFolderIsCompleteAndIndependentOfThreadCount) {
  ScratchDir dir;
  const Phantom phantom;
  AcquisitionOptions o;
  o.image_size = 40;
  o.angles = 3;
  o.phases = 4;
  o.seed = 11;
  const int threads_before = omp_get_max_threads();
  omp_set_num_threads(1);
  write_phantom_study(dir.path() / "one", phantom, o);
  omp_set_num_threads(2);
  write_phantom_study(dir.path() / "two", phantom, o);
  omp_set_num_threads(threads_before);

  const auto files = echo4d::testing::files_under(dir.path() / "one");
  ASSERT_EQ(files, echo4d::testing::files_under(dir.path() / "two"));
  ASSERT_EQ(files.size(), static_cast<std::size_t>(o.angles * o.phases + 3));
  for (const auto& f : files)
    EXPECT_EQ(echo4d::testing::read_file(dir.path() / "one" / f),
              echo4d::testing::read_file(dir.path() / "two" / f))
        << f;

  // Manifest: header, then one row per frame in acquisition order, matching the plan.
  const AcquisitionPlan plan = plan_acquisition(o);
  const auto manifest = read_lines(dir.path() / "one" / "manifest.csv");
  ASSERT_EQ(manifest.size(), plan.frames.size() + 1);
  EXPECT_EQ(manifest[0], "file,frame,angle_deg,phase,time_s");
  const ProbeGeometry probe = read_probe_json(dir.path() / "one" / "probe.json");
  const auto mask = probe.data_mask();
  for (std::size_t i = 0; i < plan.frames.size(); ++i) {
    const FrameRecord& f = plan.frames[i];
    std::stringstream row(manifest[i + 1]);
    std::string file, frame, angle, phase, time;
    std::getline(row, file, ',');
    std::getline(row, frame, ',');
    std::getline(row, angle, ',');
    std::getline(row, phase, ',');
    std::getline(row, time, ',');
    EXPECT_EQ(file, f.file);
    EXPECT_EQ(frame, "");
    EXPECT_EQ(std::stod(angle), f.angle_deg);  // shortest round-trip text: exact
    EXPECT_EQ(std::stoi(phase), f.phase_index);
    EXPECT_EQ(std::stod(time), f.time_s);
    // The PNG holds exactly the simulated slice.
    const cv::Mat png = cv::imread((dir.path() / "one" / f.file).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(png.type(), CV_8UC1);
    const GreyImage slice = simulate_slice(
        phantom, probe, mask,
        {f.angle_index * kPi / o.angles, f.heart_phase, o.seed, f.angle_index, f.phase_index});
    ASSERT_EQ(png.cols, slice.columns);
    ASSERT_EQ(png.rows, slice.rows);
    EXPECT_TRUE(std::equal(slice.pixels.begin(), slice.pixels.end(), png.data)) << f.file;
  }
  const auto ekg = read_lines(dir.path() / "one" / "ekg.csv");
  ASSERT_EQ(ekg.size(), plan.r_peaks_s.size() + 1);
  EXPECT_EQ(ekg[0], "r_peak_s");
  for (std::size_t b = 0; b < plan.r_peaks_s.size(); ++b)
    EXPECT_EQ(std::stod(ekg[b + 1]), plan.r_peaks_s[b]);
  ASSERT_TRUE(probe.acquisition.has_value());
  EXPECT_EQ(probe.acquisition->phases, o.phases);
  EXPECT_EQ(probe.acquisition->angles, o.angles);
  EXPECT_EQ(probe.acquisition->interval_s, plan.interval_s);
  EXPECT_EQ(probe.columns, o.image_size);
  EXPECT_EQ(probe.axis_column, default_probe_geometry(o.image_size).axis_column);
}

TEST(ProbeSimulation, BadOptionsWriteNothing) {
  ScratchDir dir;
  AcquisitionOptions o;
  o.image_size = 8;
  EXPECT_THROW(write_phantom_study(dir.path() / "study", Phantom{}, o), InputError);
  o = {};
  o.angles = 1;
  EXPECT_THROW(write_phantom_study(dir.path() / "study", Phantom{}, o), InputError);
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

}  // namespace
}  // namespace echo4d::acquisition
