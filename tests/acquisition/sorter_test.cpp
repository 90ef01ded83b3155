// The sorter against independent answers: a known smooth field sampled into slices exactly as the
// probe would (synthetic_study.h) must come back at every covered grid sample within the
// interpolation error bound; coverage must equal the sector geometry recomputed here; gaps,
// duplicates, bad frames and irregular angles must give their documented results and messages.
#include "acquisition/sorter.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <zlib.h>

#include <QByteArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <cmath>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "acquisition/frame_source.h"
#include "render/util/error.h"
#include "synthetic_study.h"

namespace echo4d::acquisition {
namespace {

using namespace echo4d::acquisition::testing;
using grid::CylindricalGrid;
using grid::CylindricalVolume;

// Sorts in memory, keeping every phase volume.
struct Sorted {
  StudyRecord record;
  std::vector<CylindricalVolume> volumes;
};

Sorted sort_in_memory(const SortRequest& req) {
  Sorted s;
  s.record = sort_frames(req, [&](int phase, CylindricalVolume&& v) {
    EXPECT_EQ(phase, static_cast<int>(s.volumes.size()));
    s.volumes.push_back(std::move(v));
    return std::nullopt;  // keeps every volume
  });
  return s;
}

SortRequest request_for(const fs::path& dir) {
  SortRequest r;
  r.manifest = dir / "manifest.csv";
  r.probe = dir / "probe.json";
  return r;
}

std::string sort_error(const SortRequest& req) {
  try {
    sort_in_memory(req);
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "sorting " << req.manifest << " did not fail";
  return "";
}

void expect_contains(const std::string& text, const std::string& needle) {
  EXPECT_NE(text.find(needle), std::string::npos) << "wanted '" << needle << "' in:\n" << text;
}

// Quantisation of a 16-bit frame plus float rounding of the sorted values.
constexpr double kQuantisation16 = 0.5 / 65535.0 + 1e-6;

// Whether grid sample (i, j) of half-plane k is data, recomputed from the geometry definition:
// the pixels the sample interpolates between must all be sector pixels of the image.
bool expected_data(const ProbeGeometry& p, const CylindricalGrid& g, int i, int j, int k) {
  const int A = g.nphi / 2;
  const double sign = k < A ? 1.0 : -1.0;  // φ0 = 0: k < A is the s >= 0 side of slice k
  const double c = p.axis_column + sign * g.r(i) / p.column_spacing_mm;
  const double v = p.apex_row + g.y(j) / p.row_spacing_mm;
  auto pixels = [](double x) {
    const double n = std::round(x);
    if (std::fabs(x - n) < 1e-6) return std::vector<int>{static_cast<int>(n)};
    return std::vector<int>{static_cast<int>(std::floor(x)), static_cast<int>(std::floor(x)) + 1};
  };
  for (int cc : pixels(c))
    for (int vv : pixels(v)) {
      if (cc < 0 || cc >= p.columns || vv < 0 || vv >= p.rows) return false;
      if (!p.is_data_pixel(cc, vv)) return false;
    }
  return true;
}

// Checks every sample of every phase against the field; returns how many were checked.
std::size_t check_against_field(const StudySpec& spec, const Sorted& s, double bound,
                                bool check_coverage = true) {
  std::size_t checked = 0;
  for (int p = 0; p < spec.phases; ++p) {
    const CylindricalVolume& v = s.volumes.at(p);
    const CylindricalGrid& g = v.grid();
    for (int k = 0; k < g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i) {
          const bool data = v.coverage_at(i, j, k) != grid::kNotData;
          if (check_coverage) {
            EXPECT_EQ(data, expected_data(spec.probe, g, i, j, k))
                << "coverage of (" << i << ", " << j << ", " << k << ") phase " << p;
          }
          if (!data) continue;
          const Eigen::Vector3d xyz = g.cartesian(i, j, k);
          const double truth = spec.field(xyz, p);
          EXPECT_NEAR(v.at(0, i, j, k), truth, bound)
              << "phase " << p << " sample (" << i << ", " << j << ", " << k << ")";
          ++checked;
        }
  }
  return checked;
}

TEST(Sorter, HalfPixelAxisRoundTripIsWithinTheInterpolationError) {
  ScratchDir dir;
  StudySpec spec;  // axis at column 31.5: every radial sample lies halfway between two columns
  write_study(dir.path(), spec);
  const Sorted s = sort_in_memory(request_for(dir.path()));
  const CylindricalGrid& g = s.volumes.at(0).grid();
  EXPECT_EQ(g.nphi, 16);
  EXPECT_EQ(g.dr, 0.5);
  EXPECT_EQ(g.dy, 0.6);
  EXPECT_NEAR(g.phi0, 0.0, 0);
  // Linear interpolation over one pixel spacing h errs by at most h²/8·max|f''| (plus the
  // 16-bit quantisation); in y the samples are on pixel rows.
  const double h = spec.probe.column_spacing_mm;
  const double bound = h * h / 8 * SmoothField{}.max_second_along_s() + kQuantisation16;
  const std::size_t checked = check_against_field(spec, s, bound);
  EXPECT_GT(checked, 3u * 16 * 300);  // most of the fan is data: the check is not vacuous
  // The axis is one point per depth.
  for (const auto& v : s.volumes)
    for (int j = 0; j < g.ny; ++j)
      for (int k = 1; k < g.nphi; ++k) ASSERT_EQ(v.at(0, 0, j, k), v.at(0, 0, j, 0));
  EXPECT_EQ(s.record.qc.frames_used, 24);
  EXPECT_FALSE(s.record.qc.angles.resampled);
  EXPECT_TRUE(s.record.qc.warnings.empty());
}

TEST(Sorter, AxisOnAPixelCentreReproducesTheFrameValues) {
  ScratchDir dir;
  StudySpec spec;
  spec.probe = small_probe(32.0);  // radial samples land on pixel centres: no interpolation
  write_study(dir.path(), spec);
  const Sorted s = sort_in_memory(request_for(dir.path()));
  EXPECT_GT(check_against_field(spec, s, kQuantisation16), 3u * 16 * 300);
}

TEST(Sorter, RadialSpacingOffThePixelsInterpolatesAlongTheRow) {
  ScratchDir dir;
  StudySpec spec;
  write_study(dir.path(), spec);
  SortRequest req = request_for(dir.path());
  req.dr_mm = 0.7;  // s/Δr never a whole number of pixels: general interpolation weights
  const Sorted s = sort_in_memory(req);
  EXPECT_EQ(s.volumes.at(0).grid().dr, 0.7);
  const double h = spec.probe.column_spacing_mm;
  const double bound = h * h / 8 * SmoothField{}.max_second_along_s() + kQuantisation16;
  EXPECT_GT(check_against_field(spec, s, bound), 3u * 16 * 200);
}

TEST(Sorter, FrameOrderAndThreadCountDoNotChangeTheVolumes) {
  ScratchDir a, b;
  StudySpec spec;
  spec.shuffle = false;
  write_study(a.path(), spec);
  spec.shuffle = true;
  spec.seed = 99;
  write_study(b.path(), spec);
  const Sorted in_order = sort_in_memory(request_for(a.path()));
  SortRequest serial = request_for(b.path());
  serial.threaded = false;
  const Sorted shuffled = sort_in_memory(serial);
  ASSERT_EQ(in_order.volumes.size(), shuffled.volumes.size());
  for (std::size_t p = 0; p < in_order.volumes.size(); ++p) {
    const auto x = in_order.volumes[p].field(0), y = shuffled.volumes[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
    const auto cx = in_order.volumes[p].coverage(), cy = shuffled.volumes[p].coverage();
    ASSERT_TRUE(std::equal(cx.begin(), cx.end(), cy.begin())) << "phase " << p;
  }
}

TEST(Sorter, AnglesOverAFullTurnAreTheSamePlanesMirrored) {
  // A slice at θ + 180° is the slice at θ seen from the other side: the volume must not change.
  ScratchDir a, b;
  StudySpec spec;
  write_study(a.path(), spec);
  for (int n = 0; n < spec.angles; ++n) spec.angle_deg.push_back(n * 22.5 + (n % 2 ? 180.0 : 0.0));
  write_study(b.path(), spec);
  const Sorted half = sort_in_memory(request_for(a.path()));
  const Sorted full = sort_in_memory(request_for(b.path()));
  for (std::size_t p = 0; p < half.volumes.size(); ++p)
    for (std::size_t s = 0; s < half.volumes[p].grid().sample_count(); ++s)
      ASSERT_NEAR(half.volumes[p].field(0)[s], full.volumes[p].field(0)[s], kQuantisation16)
          << "phase " << p << " sample " << s;
}

TEST(Sorter, SlightlyIrregularAnglesAreResampledInPhiWithAWarning) {
  ScratchDir dir;
  StudySpec spec;
  const double jitter[] = {0.0, 0.08, -0.06, 0.1, -0.09, 0.04, -0.02, 0.07};  // of a spacing
  for (int a = 0; a < spec.angles; ++a) spec.angle_deg.push_back((a + jitter[a]) * 22.5);
  write_study(dir.path(), spec);
  const Sorted s = sort_in_memory(request_for(dir.path()));
  EXPECT_TRUE(s.record.qc.angles.resampled);
  // Measured from the fitted φ0, which the mean jitter (0.015 spacing) moves off 0.
  EXPECT_NEAR(s.record.qc.angles.max_irregularity, 0.1, 0.016);
  ASSERT_FALSE(s.record.qc.warnings.empty());
  expect_contains(s.record.qc.warnings.front(), "not exactly uniform");
  // Linear interpolation in φ across a measured gap of at most (1 + 0.1 + 0.09) spacings adds
  // gap²/8·max|d²f/dφ²| at radius r to the in-slice error.
  const double h = spec.probe.column_spacing_mm;
  const double in_slice = h * h / 8 * SmoothField{}.max_second_along_s() + kQuantisation16;
  const double gap = 1.19 * 2 * kPi / 16;
  for (int p = 0; p < spec.phases; ++p) {
    const CylindricalVolume& v = s.volumes[p];
    const CylindricalGrid& g = v.grid();
    for (int k = 0; k < g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i) {
          if (v.coverage_at(i, j, k) == grid::kNotData) continue;
          const double bound =
              in_slice + gap * gap / 8 * SmoothField{}.max_second_along_phi(g.r(i));
          ASSERT_NEAR(v.at(0, i, j, k), spec.field(g.cartesian(i, j, k), p), bound)
              << "phase " << p << " sample (" << i << ", " << j << ", " << k << ")";
        }
  }
}

// A phase index far beyond what the frames could fill is refused at once, naming the line,
// instead of sorting and writing 100,001 mostly empty phases.
TEST(Sorter, APhaseBeyondWhatTheFramesCanFillIsRefusedNamingTheLine) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  write_study(dir.path(), spec);
  std::ofstream(dir.path() / "manifest.csv", std::ios::app)
      << "frames/f0_a0_p0.png,0,100000,typo\n";  // line 2 + 24 frames = line 26
  const std::string msg = sort_error(request_for(dir.path()));
  expect_contains(msg, (dir.path() / "manifest.csv").string() + " line 26: phase 100000");
  expect_contains(msg, "more than the manifest's 25 frames can fill");
}

TEST(Sorter, AnglesTooIrregularFailNamingTheLine) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  for (int a = 0; a < spec.angles; ++a)
    spec.angle_deg.push_back((a + (a == 3 ? 0.35 : 0.0)) * 22.5);
  write_study(dir.path(), spec);
  const std::string msg = sort_error(request_for(dir.path()));
  expect_contains(msg, (dir.path() / "manifest.csv").string() + " line 11:");  // angle 3, phase 0
  // φ0 is fitted to all angles, so the outlier's deviation is a little under its 0.35.
  const std::string lead = "angle_deg 75.375 is ";
  const auto at = msg.find(lead);
  ASSERT_NE(at, std::string::npos) << msg;
  const double deviation = std::stod(msg.substr(at + lead.size()));
  EXPECT_GE(deviation, 0.30) << msg;
  EXPECT_LE(deviation, 0.35) << msg;
  expect_contains(msg, " of the angle spacing");
  expect_contains(msg, "not uniformly spaced");
}

TEST(Sorter, GapsFailListingEveryMissingCellAndWriteNothing) {
  ScratchDir dir;
  StudySpec spec;
  spec.skip = {{2, 1}, {5, 0}};
  write_study(dir.path(), spec);
  const auto before = listing(dir.path());
  SortRequest req = request_for(dir.path());
  try {
    sort_study(req, dir.path() / "study");
    FAIL() << "gaps accepted";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    expect_contains(msg, "2 (angle, phase) cells have no usable frame");
    expect_contains(msg, "(angle 45°, phase 1): no frame listed");
    expect_contains(msg, "(angle 112.5°, phase 0): no frame listed");
    expect_contains(msg, "--allow-gaps");
  }
  EXPECT_EQ(listing(dir.path()), before);  // no study, no temporary folder left behind
}

TEST(Sorter, AllowGapsInterpolatesTheNeighbouringAnglesAndMarksThem) {
  ScratchDir dir;
  StudySpec spec;
  spec.skip = {{2, 1}};
  write_study(dir.path(), spec);
  SortRequest req = request_for(dir.path());
  req.allow_gaps = true;
  const Sorted s = sort_in_memory(req);
  ASSERT_EQ(s.record.qc.gaps.size(), 1u);
  EXPECT_TRUE(s.record.qc.gaps[0].filled);
  EXPECT_EQ(s.record.qc.gaps[0].phase, 1);
  EXPECT_EQ(s.record.qc.gaps[0].angle_slot, 2);
  const CylindricalVolume& v = s.volumes[1];
  const CylindricalGrid& g = v.grid();
  const double h = spec.probe.column_spacing_mm;
  const double in_slice = h * h / 8 * SmoothField{}.max_second_along_s() + kQuantisation16;
  const double gap = 2 * 2 * kPi / 16;  // neighbours k ± 1
  std::size_t filled = 0;
  for (int k : {2, 10})
    for (int j = 0; j < g.ny; ++j)
      for (int i = 1; i < g.nr; ++i) {
        const bool neighbours = v.coverage_at(i, j, k - 1) != 0 && v.coverage_at(i, j, k + 1) != 0;
        ASSERT_EQ(v.coverage_at(i, j, k), neighbours ? grid::kGapFilled : grid::kNotData);
        if (!neighbours) continue;
        ++filled;
        const double bound = in_slice + gap * gap / 8 * SmoothField{}.max_second_along_phi(g.r(i));
        ASSERT_NEAR(v.at(0, i, j, k), spec.field(g.cartesian(i, j, k), 1), bound);
      }
  EXPECT_GT(filled, 300u);
  // Other phases and half-planes are measured as usual.
  EXPECT_EQ(s.volumes[0].coverage_at(10, 30, 2), grid::kMeasured);
  EXPECT_EQ(v.coverage_at(10, 30, 3), grid::kMeasured);
}

TEST(Sorter, DuplicatesFailByDefaultListingTheirLines) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  spec.duplicates = {{1, 2, 0.1}};
  write_study(dir.path(), spec);
  const std::string msg = sort_error(request_for(dir.path()));
  // Angle 1 phase 2 is row 1·3 + 2 = 5 (line 7); the duplicate is the last row (line 26).
  expect_contains(msg, "1 (angle, phase) cells have more than one frame");
  expect_contains(msg, "(angle 22.5°, phase 2): lines 7 26");
  expect_contains(msg, "--duplicates first");
}

// A cell with thousands of duplicate rows is one short line: the first lines, then a count.
TEST(Sorter, ManyDuplicatesOfOneCellListTheFirstLinesAndCountTheRest) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  const std::vector<Frame> frames = write_study(dir.path(), spec);
  {
    std::ofstream m(dir.path() / "manifest.csv", std::ios::app);
    for (int n = 0; n < 3000; ++n) m << frames[0].file << ",0,0,again\n";
  }
  const std::string msg = sort_error(request_for(dir.path()));
  expect_contains(msg,
                  "1 (angle, phase) cells have more than one frame:\n  (angle 0°, phase 0): "
                  "lines 2 26 27 28 29 ... and 2996 more lines\n");
  EXPECT_LT(msg.size(), 400u) << msg;
}

TEST(Sorter, DuplicatesFirstKeepsTheFirstAndMeanAveragesThem) {
  ScratchDir base_dir, dup_dir;
  StudySpec spec;
  spec.shuffle = false;
  write_study(base_dir.path(), spec);
  spec.duplicates = {{1, 2, 0.1}};
  write_study(dup_dir.path(), spec);
  const Sorted base = sort_in_memory(request_for(base_dir.path()));
  SortRequest req = request_for(dup_dir.path());
  req.duplicates = DuplicatePolicy::first;
  const Sorted first = sort_in_memory(req);
  for (int p = 0; p < 3; ++p) {
    const auto x = base.volumes[p].field(0), y = first.volumes[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
  }
  EXPECT_EQ(first.record.qc.duplicates.size(), 1u);
  req.duplicates = DuplicatePolicy::mean;
  const Sorted mean = sort_in_memory(req);
  const CylindricalGrid& g = base.volumes[2].grid();
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 1; i < g.nr; ++i) {
        if (base.volumes[2].coverage_at(i, j, k) == 0) continue;
        // Half-planes 1 and 9 hold the averaged slice (+0.05); every other one is unchanged.
        const double expected = base.volumes[2].at(0, i, j, k) + (k == 1 || k == 9 ? 0.05 : 0.0);
        ASSERT_NEAR(mean.volumes[2].at(0, i, j, k), expected, 2 * kQuantisation16)
            << "(" << i << ", " << j << ", " << k << ")";
      }
}

TEST(Sorter, BadFramesAreRejectedWithReasonsAndListedInTheGapError) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  const std::vector<Frame> frames = write_study(dir.path(), spec);
  // Rows 0..3 (lines 2..5): truncated PNG, wrong size, missing file, not an image.
  const std::string png = slurp(dir.path() / frames[0].file);
  spit(dir.path() / frames[0].file, png.substr(0, png.size() / 2));
  cv::imwrite((dir.path() / frames[1].file).string(), cv::Mat(48, 40, CV_16U, cv::Scalar(100)));
  fs::remove(dir.path() / frames[2].file);
  spit(dir.path() / frames[3].file, "this is not an image\n");
  const auto before = listing(dir.path());

  SortRequest req = request_for(dir.path());
  const std::string msg = sort_error(req);
  expect_contains(msg, "4 (angle, phase) cells have no usable frame");
  expect_contains(msg,
                  "line 2 " + frames[0].file + ": the PNG file is cut short in its 'IDAT' chunk");
  expect_contains(msg, "line 3 " + frames[1].file +
                           ": frame is 40x48 pixels (as its header declares; not decoded), but "
                           "probe.json's image_size is 64x48");
  expect_contains(msg, "line 4 " + frames[2].file + ": file does not exist");
  expect_contains(msg, "line 5 " + frames[3].file + ": not a PNG, JPEG, BMP, TIFF or PNM image");
  EXPECT_THROW(sort_study(req, dir.path() / "out"), InputError);
  EXPECT_EQ(listing(dir.path()), before);

  req.allow_gaps = true;
  const Sorted s = sort_in_memory(req);
  EXPECT_EQ(s.record.qc.frames_listed, 24);
  EXPECT_EQ(s.record.qc.frames_used, 20);
  ASSERT_EQ(s.record.qc.rejected.size(), 4u);
  EXPECT_EQ(s.record.qc.rejected[2].line, 4);
  EXPECT_EQ(s.record.qc.rejected[2].reason, "file does not exist");
  EXPECT_EQ(s.record.qc.gaps.size(), 4u);
  EXPECT_EQ(s.record.frames[0].status, "rejected");
  EXPECT_EQ(s.record.frames[4].status, "used");
}

// Peak resident memory of this process so far (bytes).
std::size_t peak_rss() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<std::size_t>(usage.ru_maxrss) * 1024;
}

// A complete, decodable grey PNG of columns x rows zero pixels: about a thousandth of its
// decoded size, since the rows compress to almost nothing.
std::string zero_png(std::uint32_t columns, std::uint32_t rows) {
  const auto be32 = [](std::string& out, std::uint32_t v) {
    for (int shift = 24; shift >= 0; shift -= 8) out += static_cast<char>((v >> shift) & 0xff);
  };
  const auto chunk = [&](std::string& out, const std::string& type, const std::string& data) {
    be32(out, static_cast<std::uint32_t>(data.size()));
    const std::string body = type + data;
    out += body;
    be32(out, static_cast<std::uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(body.data()),
                                               static_cast<uInt>(body.size()))));
  };
  std::string ihdr;
  be32(ihdr, columns);
  be32(ihdr, rows);
  ihdr += std::string("\x08\x00\x00\x00\x00", 5);  // 8-bit grey, deflate, no interlace
  z_stream z{};
  EXPECT_EQ(deflateInit(&z, 9), Z_OK);
  const std::string row(columns + 1, '\0');  // filter byte 0, then the pixels
  std::string idat, buffer(1 << 16, '\0');
  for (std::uint32_t r = 0; r <= rows; ++r) {
    z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(row.data()));
    z.avail_in = r < rows ? static_cast<uInt>(row.size()) : 0;
    const int flush = r < rows ? Z_NO_FLUSH : Z_FINISH;
    do {
      z.next_out = reinterpret_cast<Bytef*>(buffer.data());
      z.avail_out = static_cast<uInt>(buffer.size());
      deflate(&z, flush);
      idat.append(buffer.data(), buffer.size() - z.avail_out);
    } while (z.avail_out == 0);
  }
  deflateEnd(&z);
  std::string png = "\x89PNG\r\n\x1a\n";
  chunk(png, "IHDR", ihdr);
  chunk(png, "IDAT", idat);
  chunk(png, "IEND", "");
  return png;
}

// A small frame file whose header declares 10000 x 10000 pixels is refused from its header:
// decoding it would have taken 100 MB, and its float conversion 400 MB more, before the size
// check that followed.
TEST(Sorter, AFrameDeclaringAHugeSizeIsRefusedBeforeItIsDecoded) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  const std::vector<Frame> frames = write_study(dir.path(), spec);
  const std::string png = zero_png(10000, 10000);
  ASSERT_LT(png.size(), std::size_t(1) << 20);
  ASSERT_EQ(
      cv::imdecode(std::vector<std::uint8_t>(png.begin(), png.end()), cv::IMREAD_UNCHANGED).rows,
      10000)
      << "the test's PNG must be one OpenCV would decode";
  spit(dir.path() / frames[0].file, png);
  const std::size_t before = peak_rss();
  const std::string msg = sort_error(request_for(dir.path()));
  expect_contains(msg, "line 2 " + frames[0].file +
                           ": frame is 10000x10000 pixels (as its header declares; not decoded), "
                           "but probe.json's image_size is 64x48");
  EXPECT_LT(peak_rss() - before, std::size_t(64) << 20);
}

// A hand-written probe.json without format, version or image_size sorts as the full one does:
// the image size comes from the first frame's header, and the study records it.
TEST(Sorter, AProbeWithoutFormatVersionOrImageSizeSortsAsTheFullOne) {
  ScratchDir dir;
  StudySpec spec;
  write_study(dir.path(), spec);
  const Sorted full = sort_in_memory(request_for(dir.path()));
  const fs::path probe = dir.path() / "probe.json";
  QJsonObject root = QJsonDocument::fromJson(QByteArray::fromStdString(slurp(probe))).object();
  for (const char* key : {"format", "version", "image_size"}) {
    ASSERT_TRUE(root.contains(key)) << key;
    root.remove(key);
  }
  spit(probe, QJsonDocument(root).toJson().toStdString());
  const Sorted bare = sort_in_memory(request_for(dir.path()));
  EXPECT_EQ(bare.record.probe.columns, 64);
  EXPECT_EQ(bare.record.probe.rows, 48);
  ASSERT_EQ(bare.volumes.size(), full.volumes.size());
  for (std::size_t p = 0; p < full.volumes.size(); ++p) {
    const auto x = full.volumes[p].field(0), y = bare.volumes[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
  }
  // Without a first frame to read, the missing field is named with the reason.
  const std::string first = slurp(dir.path() / "manifest.csv");
  const std::string first_file =
      first.substr(first.find('\n') + 1, first.find(',', first.find('\n')) - first.find('\n') - 1);
  fs::remove(dir.path() / first_file);
  const std::string msg = sort_error(request_for(dir.path()));
  expect_contains(msg, probe.string() + ": field 'image_size' is missing, and the first frame (");
  expect_contains(msg, "line 2, " + first_file + ") cannot give it: file does not exist");
}

TEST(Sorter, InputProblemsNameTheFileAndLine) {
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  write_study(dir.path(), spec);
  const fs::path m = dir.path() / "manifest.csv";
  const std::string good = slurp(m);
  const SortRequest req = request_for(dir.path());
  auto with_manifest = [&](const std::string& text) {
    spit(m, text);
    return sort_error(req);
  };
  expect_contains(with_manifest("file,phase\nframes/a.png,0\n"),
                  m.string() + " line 1: missing column 'angle_deg'");
  expect_contains(with_manifest("file,angle_deg,phase\nframes/a.png,ten,0\n"),
                  m.string() + " line 2: angle_deg 'ten' is not a finite number");
  expect_contains(with_manifest("file,angle_deg,phase\nframes/a.png,10,-1\n"),
                  m.string() + " line 2: phase -1 is negative");
  expect_contains(with_manifest("file,angle_deg,phase\n\nframes/a.png,10\n"),
                  m.string() + " line 3: 2 fields, but the header has 3 columns");
  expect_contains(with_manifest("file,angle_deg,time_s\nframes/a.png,10,0.1\n"),
                  "missing column 'phase'");
  spit(m, good);

  // probe.json problems are reported by its reader, with the file and the field.
  const fs::path p = dir.path() / "probe.json";
  std::string probe = slurp(p);
  const std::string axis = "\"axis_column\": 31.5";
  ASSERT_NE(probe.find(axis), std::string::npos) << probe;
  spit(p, std::string(probe).replace(probe.find(axis), axis.size(), "\"axis_column\": 70"));
  std::string msg = sort_error(req);
  expect_contains(msg, p.string());
  expect_contains(msg, "axis_column");
  expect_contains(msg, "outside the image");
}

TEST(Sorter, EkgGatingRejectsArrhythmicBeatsWithTheirFrames) {
  // Angle a is recorded over beat 2a at R + k·D; beat 6 (angle 3) is premature, so angle 3 has
  // no usable frame.
  ScratchDir dir;
  StudySpec spec;
  spec.shuffle = false;
  const std::vector<Frame> frames = write_study(dir.path(), spec);
  std::vector<double> r{0.3};
  // Beat 6 is premature and beat 7 the compensatory pause, both more than 20% off the median.
  for (int b = 0; b < 2 * spec.angles; ++b)
    r.push_back(r.back() + (b == 6 ? 0.5 : (b == 7 ? 1.1 : 0.8)));
  const double D = 0.8 / 3;
  std::ofstream ekg(dir.path() / "ekg.csv");
  ekg << "r_peak_s\n";
  for (double t : r) ekg << t << "\n";
  ekg.close();
  std::ofstream m(dir.path() / "manifest.csv");
  m << "file,angle_deg,time_s\n";
  for (const Frame& f : frames)
    m << f.file << "," << f.angle_deg << "," << r[2 * f.angle] + f.phase * D << "\n";
  m.close();
  SortRequest req = request_for(dir.path());
  req.ekg = dir.path() / "ekg.csv";
  req.gating = {3, D, 0.2};
  const std::string msg = sort_error(req);
  expect_contains(msg, "3 (angle, phase) cells have no usable frame");
  // The cells of angle 3 say why they are empty: their frames were listed, then gated out (the
  // phase-2 frame falls 0.03 s into beat 7, so it would have been phase 0 there).
  expect_contains(msg, "(angle 67.5°, phase 0): line 11 " + frames[9].file +
                           ": rejected by the EKG gating: frame is in arrhythmic beat 6");
  expect_contains(msg, "; line 13 " + frames[11].file +
                           ": rejected by the EKG gating: frame is in arrhythmic beat 7");
  expect_contains(msg, "(angle 67.5°, phase 1): line 12 " + frames[10].file +
                           ": rejected by the EKG gating: frame is in arrhythmic beat 6");
  expect_contains(msg, "(angle 67.5°, phase 2): no frame listed");

  req.allow_gaps = true;
  const Sorted gated = sort_in_memory(req);
  ASSERT_EQ(gated.record.qc.rejected_beats.size(), 2u);
  EXPECT_EQ(gated.record.qc.rejected_beats[0].index, 6);
  EXPECT_EQ(gated.record.qc.rejected_beats[0].frames, 2);
  EXPECT_EQ(gated.record.qc.rejected_beats[1].index, 7);
  EXPECT_EQ(gated.record.qc.rejected_beats[1].frames, 1);  // phase 2 (0.53 s) is past beat 6
  EXPECT_EQ(gated.record.qc.rejected.size(), 3u);
  expect_contains(gated.record.qc.rejected[0].reason, "arrhythmic beat 6");
  expect_contains(gated.record.qc.notes.at(0), "assumes a cyclic heart");
  EXPECT_EQ(gated.record.qc.gaps.size(), 3u);
  // Every other cell is the same slice the phase column would have given.
  const Sorted by_phase = [&] {
    ScratchDir ref;
    StudySpec s2 = spec;
    s2.skip = {{3, 0}, {3, 1}, {3, 2}};
    write_study(ref.path(), s2);
    SortRequest r2 = request_for(ref.path());
    r2.allow_gaps = true;
    return sort_in_memory(r2);
  }();
  for (int p = 0; p < 3; ++p) {
    const auto x = gated.volumes[p].field(0), y = by_phase.volumes[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
  }
}

TEST(Sorter, VideoFramesSortLikeTheSameStillImages) {
  ScratchDir dir;
  StudySpec spec;
  spec.bit_depth = 8;
  spec.shuffle = false;
  const std::vector<Frame> frames = write_study(dir.path(), spec);
  // FFV1 is lossless, so the video holds exactly the PNGs' pixels.
  cv::VideoWriter video((dir.path() / "study.avi").string(),
                        cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 25, cv::Size(64, 48), false);
  ASSERT_TRUE(video.isOpened()) << "OpenCV (FFmpeg backend) cannot write FFV1 AVI";
  for (const Frame& f : frames)
    video.write(cv::imread((dir.path() / f.file).string(), cv::IMREAD_GRAYSCALE));
  video.release();
  const Sorted stills = sort_in_memory(request_for(dir.path()));
  // The manifest lists the video frames in reverse, so reading seeks backwards every time.
  std::ofstream m(dir.path() / "manifest.csv");
  m << "file,frame,angle_deg,phase\n";
  for (int n = static_cast<int>(frames.size()) - 1; n >= 0; --n)
    m << "study.avi," << n << "," << frames[n].angle_deg << "," << frames[n].phase << "\n";
  m.close();
  const Sorted from_video = sort_in_memory(request_for(dir.path()));
  for (int p = 0; p < 3; ++p) {
    const auto x = stills.volumes[p].field(0), y = from_video.volumes[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
  }
  ASSERT_EQ(from_video.record.inputs.back().role, "video");
}

TEST(Sorter, StudyFolderIsWrittenAtomicallyAndReadsBack) {
  ScratchDir dir;
  StudySpec spec;
  write_study(dir.path(), spec);
  SortRequest req = request_for(dir.path());
  req.encoding = grid::NrrdEncoding::gzip;
  req.command = {"echo4d", "sort", "--manifest", req.manifest.string()};
  const StudyRecord record = sort_study(req, dir.path() / "study");
  const Study study = read_study(dir.path() / "study");
  EXPECT_EQ(study.record.grid, record.grid);
  ASSERT_EQ(study.record.phases.size(), 3u);
  EXPECT_EQ(study.record.phases[2].volume, "phase_02.nrrd");
  EXPECT_EQ(study.record.phases[2].coverage, "phase_02_coverage.nrrd");
  EXPECT_EQ(study.record.qc.frames_used, 24);
  EXPECT_EQ(study.record.probe.axis_column, spec.probe.axis_column);
  const Sorted mem = sort_in_memory(request_for(dir.path()));
  for (int p = 0; p < 3; ++p) {
    const grid::CylindricalNrrd v = load_phase(study, p);
    const auto x = v.volume.field(0), y = mem.volumes[p].field(0);
    ASSERT_TRUE(std::equal(x.begin(), x.end(), y.begin())) << "phase " << p;
  }
  // Provenance: every frame file with its SHA-256, computed here independently.
  int frames_seen = 0;
  for (const InputFile& in : record.inputs) {
    if (in.role != "frame") continue;
    ++frames_seen;
    const std::string bytes = slurp(dir.path() / in.path);
    EXPECT_EQ(in.sha256, sha256_hex(bytes.data(), bytes.size()));
    EXPECT_EQ(in.bytes, bytes.size());
  }
  EXPECT_EQ(frames_seen, 24);
  // Unknown manifest columns are kept.
  ASSERT_EQ(record.frames[0].extra.size(), 1u);
  EXPECT_EQ(record.frames[0].extra[0].first, "note");
  expect_contains(slurp(dir.path() / "study" / "study.json"), "\"note\": \"scan ");

  // A second sort replaces the study; a folder that is not a study is never replaced.
  EXPECT_NO_THROW(sort_study(req, dir.path() / "study"));
  fs::create_directories(dir.path() / "precious");
  spit(dir.path() / "precious" / "thesis.tex", "keep me");
  try {
    sort_study(req, dir.path() / "precious");
    FAIL() << "replaced a folder that is not a study";
  } catch (const InputError& e) {
    expect_contains(e.what(), "is not an echo4d study; refusing to replace it");
  }
  EXPECT_EQ(slurp(dir.path() / "precious" / "thesis.tex"), "keep me");
  try {
    sort_study(req, dir.path());
    FAIL() << "wrote over the inputs";
  } catch (const InputError& e) {
    expect_contains(e.what(), "contains the input");
  }
}

// Frames that live under the output folder are inputs too, wherever the manifest is: here they
// sit inside an earlier study folder, which a sort with --out there would have replaced.
TEST(Sorter, RefusesAnOutputFolderThatHoldsFramesOfTheManifest) {
  ScratchDir dir;
  write_study(dir.path() / "old", StudySpec{});
  ASSERT_NO_THROW(sort_study(request_for(dir.path() / "old"), dir.path() / "old" / "study"));
  fs::rename(dir.path() / "old" / "frames", dir.path() / "old" / "study" / "frames");
  fs::create_directories(dir.path() / "m");
  fs::copy_file(dir.path() / "old" / "probe.json", dir.path() / "m" / "probe.json");
  // The manifest, in its own folder, names the frames as ../old/study/frames/...
  std::ifstream in(dir.path() / "old" / "manifest.csv");
  std::ofstream out(dir.path() / "m" / "manifest.csv");
  std::string line;
  std::getline(in, line);
  out << line << "\n";
  while (std::getline(in, line)) out << "../old/study/" << line << "\n";
  out.close();
  SortRequest req = request_for(dir.path() / "m");
  ASSERT_NO_THROW(sort_study(req, dir.path() / "new"));  // the manifest is good
  const std::string before = slurp(dir.path() / "old" / "study" / "study.json");
  try {
    sort_study(req, dir.path() / "old" / "study");
    FAIL() << "replaced the folder holding the frames";
  } catch (const InputError& e) {
    expect_contains(e.what(), "contains the input");
    expect_contains(e.what(), "frames");
  }
  EXPECT_EQ(slurp(dir.path() / "old" / "study" / "study.json"), before);
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path() / "old" / "study" / "frames"),
                          fs::directory_iterator{}),
            24);
}

}  // namespace
}  // namespace echo4d::acquisition
