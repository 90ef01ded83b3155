// `echo4d demo` on the bundled sample study: it writes every promised output, its report's
// numbers are recomputed here from its own EXR files (read with OpenEXR directly, not through
// echo4d's reader), the certified reference's layers are consistent, and bad input loses nothing.
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <gtest/gtest.h>

#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <algorithm>
#include <cmath>
#include <map>

#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

std::map<std::string, std::vector<float>> read_exr_layers(const fs::path& path, int& w, int& h) {
  Imf::InputFile file(path.c_str());
  const Imath::Box2i dw = file.header().dataWindow();
  w = dw.max.x - dw.min.x + 1;
  h = dw.max.y - dw.min.y + 1;
  std::map<std::string, std::vector<float>> layers;
  Imf::FrameBuffer fb;
  for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it) {
    auto& v = layers[it.name()];
    v.resize(static_cast<std::size_t>(w) * h);
    fb.insert(it.name(), Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(v.data()), sizeof(float),
                                    sizeof(float) * w));
  }
  file.setFrameBuffer(fb);
  file.readPixels(dw.min.y, dw.max.y);
  return layers;
}

QJsonObject read_json(const fs::path& p) {
  return QJsonDocument::fromJson(QByteArray::fromStdString(read_file(p))).object();
}

TEST(DemoCli, WritesEveryOutputAndItsReportMatchesItsOwnExrFiles) {
  ScratchDir dir("demo");
  const fs::path out = dir / "demo";
  const CliRun r = run_echo4d(
      "demo --study " + quoted(kSample) + " --out " + quoted(out) + " --phases 0,5 --size 40x32",
      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(out.string()), std::string::npos) << "says where it wrote: " << r.out;
  for (const char* f :
       {"montage.png", "report.json", "report.csv", "study/study.json", "phase_00/cylcp.exr",
        "phase_00/resample-cp.exr", "phase_00/cylaeb.png", "phase_05/resample-pc.exr"})
    EXPECT_TRUE(fs::exists(out / f)) << f;

  const QJsonObject report = read_json(out / "report.json");
  EXPECT_EQ(report["format"].toString(), "echo4d-comparison-report");
  const QJsonArray phases = report["phases"].toArray();
  ASSERT_EQ(phases.size(), 2);
  for (const auto& pv : phases) {
    const QJsonObject phase = pv.toObject();
    char name[16];
    std::snprintf(name, sizeof name, "phase_%02d", phase["phase"].toInt());
    int w = 0, h = 0;
    // The default reference: certified on the cylindrical grid itself.
    EXPECT_EQ(phase["reference"].toString(), "cylcp");
    auto ref = read_exr_layers(out / name / "cylcp.exr", w, h);
    ASSERT_EQ(w, 40);
    ASSERT_EQ(h, 32);
    // The reference is certified: lower <= estimate <= upper and error = upper - lower.
    double brightest = 0;
    for (std::size_t n = 0; n < ref["estimate"].size(); ++n) {
      EXPECT_LE(ref["lower"][n], ref["estimate"][n]);
      EXPECT_LE(ref["estimate"][n], ref["upper"][n]);
      EXPECT_NEAR(ref["error"][n], ref["upper"][n] - ref["lower"][n],
                  1e-6 * std::fabs(ref["upper"][n]) + 1e-30);
      brightest = std::max(brightest, static_cast<double>(ref["estimate"][n]));
    }
    ASSERT_GT(brightest, 0) << "the heart is in the picture";
    // Thesis Fig. 6.5 counts: an empty periphery (cells without a cylindrical sample) exists.
    const QJsonArray histogram = phase["rect_cells_by_cylindrical_samples"].toArray();
    ASSERT_EQ(histogram.size(), 17);
    EXPECT_GT(histogram[0].toDouble(), 0.0);
    const double grey = brightest / 255.0;
    EXPECT_NEAR(phase["grey_level"].toDouble(), grey, 1e-12 * grey);
    for (const auto& mv : phase["methods"].toArray()) {
      const QJsonObject m = mv.toObject();
      const std::string method = m["method"].toString().toStdString();
      auto img = read_exr_layers(out / name / (m["file"].toString().toStdString() + ".exr"), w, h);
      double max_err = 0, bound = 0;
      for (std::size_t n = 0; n < img["estimate"].size(); ++n) {
        const double e = img["estimate"][n];
        max_err = std::max(max_err, std::fabs(e - ref["estimate"][n]) / grey);
        bound = std::max(
            {bound, std::fabs(e - ref["lower"][n]) / grey, std::fabs(e - ref["upper"][n]) / grey});
      }
      // The EXR holds the very floats the report was computed from: agreement to rounding.
      EXPECT_NEAR(m["max_error_grey"].toDouble(), max_err, 1e-9 * (1 + max_err)) << method;
      EXPECT_NEAR(m["max_error_bound_grey"].toDouble(), bound, 1e-9 * (1 + bound)) << method;
      EXPECT_GE(m["seconds"].toDouble(), 0.0);
      if (m["certified"].toBool() &&
          m["certified_for"] ==
              phases[0].toObject()["methods"].toArray()[0].toObject()["certified_for"]) {
        // Certified for the same model as the reference: both intervals hold the exact value,
        // so they must overlap at every pixel.
        for (std::size_t n = 0; n < img["estimate"].size(); ++n) {
          ASSERT_LE(img["lower"][n], ref["upper"][n]) << method << " pixel " << n;
          ASSERT_LE(ref["lower"][n], img["upper"][n]) << method << " pixel " << n;
        }
      }
      if (method == "cylcp") {
        EXPECT_EQ(m["max_error_grey"].toDouble(), 0.0);
      }
      if (m["certified"].toBool()) {
        // Certified to half a grey level (rel-tol 0.002 of a lower bound of the brightest).
        EXPECT_LE(m["certified_width_grey"].toDouble(), 0.51);
        EXPECT_EQ(m["unmet_pixels"].toDouble(), 0.0);
      }
    }
  }
  long rows = 1;  // header
  for (const auto& pv : phases) rows += pv.toObject()["methods"].toArray().size();
  EXPECT_GE(rows, 1 + 2 * 7) << "the reference and six methods, for both phases";
  const std::string csv = read_file(out / "report.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), rows) << csv;
}

TEST(DemoCli, CylindricalReferenceCertifiesEveryPixelAndBoundsTheOtherMethods) {
  ScratchDir dir("demo");
  const fs::path out = dir / "demo";
  const CliRun r = run_echo4d("demo --study " + quoted(kSample) + " --out " + quoted(out) +
                                  " --phases 2 --size 24x20 --reference cylcp --methods cylpc",
                              dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report = read_json(out / "report.json");
  const QJsonArray methods = report["phases"].toArray()[0].toObject()["methods"].toArray();
  ASSERT_EQ(methods.size(), 2);
  const QJsonObject ref = methods[0].toObject();
  EXPECT_EQ(ref["method"].toString(), "cylcp");
  EXPECT_EQ(ref["certified_for"].toString(), "cylindrical");
  EXPECT_EQ(ref["unmet_pixels"].toDouble(), 0.0);
  EXPECT_LE(ref["certified_width_grey"].toDouble(), 0.51);
  // cylpc renders the same model: its error bound covers its measured error plus at most the
  // reference's interval width.
  const QJsonObject pc = methods[1].toObject();
  EXPECT_GE(pc["max_error_bound_grey"].toDouble(), pc["max_error_grey"].toDouble());
  EXPECT_LE(pc["max_error_bound_grey"].toDouble(),
            pc["max_error_grey"].toDouble() + ref["certified_width_grey"].toDouble() + 1e-9);
}

TEST(DemoCli, MissingStudyFailsWithStatusTwoAndWritesNothing) {
  ScratchDir dir("demo");
  const fs::path out = dir / "demo";
  const CliRun r =
      run_echo4d("demo --study " + quoted(dir / "nowhere") + " --out " + quoted(out), dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("nowhere"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(DemoCli, RefusesToReplaceAFolderThatIsNotADemoOutput) {
  ScratchDir dir("demo");
  const fs::path keep = dir.file("precious.txt", "keep me");
  const CliRun r =
      run_echo4d("demo --study " + quoted(kSample) + " --out " + quoted(dir.path()) + " --size 8x8",
                 dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("not an earlier demo output"), std::string::npos) << r.err;
  EXPECT_EQ(read_file(keep), "keep me");
}

// The raw study as the output folder (or a folder holding it, or one inside it) is refused
// before anything is written, even when it looks like an earlier demo output.
TEST(DemoCli, AnOutputHoldingOrInsideTheRawStudyIsRefusedAndTheStudySurvives) {
  ScratchDir dir("demo");
  const fs::path raw = dir / "raw";
  fs::copy(kSample, raw, fs::copy_options::recursive);
  dir.file("raw/report.json", "{}");
  dir.file("report.json", "{}");
  const std::vector<fs::path> before = files_under(raw);
  for (const fs::path& out : {raw, dir.path(), raw / "demo"}) {
    const CliRun r = run_echo4d(
        "demo --study " + quoted(raw) + " --out " + quoted(out) + " --size 8x8", dir.path());
    EXPECT_EQ(r.status, 2) << out << ": " << r.err;
    EXPECT_TRUE(r.err.find("contains the input") != std::string::npos ||
                r.err.find("lies inside the input folder") != std::string::npos)
        << r.err;
    EXPECT_EQ(files_under(raw), before) << out;
  }
}

TEST(DemoCli, BadPhaseListAndSizeAreUsageErrors) {
  ScratchDir dir("demo");
  CliRun r = run_echo4d("demo --study " + quoted(kSample) + " --out " + quoted(dir / "o") +
                            " --phases 0,99 --size 8x8",
                        dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("phase 99"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "o"));
  r = run_echo4d("demo --size 0x5 --out " + quoted(dir / "o"), dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--size"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace echo4d::testing
