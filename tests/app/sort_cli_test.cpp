// `echo4d sort` and `echo4d export` through the built binary: the bundled sample study sorts and
// exports; the export reads back with VTK's own .vts reader at the cylindrical grid's Cartesian
// points; bad input gives exit status 2, a message naming the problem, and no output at all.
#include <gtest/gtest.h>
#include <vtkDataArray.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkStructuredGrid.h>
#include <vtkXMLStructuredGridReader.h>

#include <QFile>
#include <QXmlStreamReader>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <numbers>
#include <set>
#include <string>

#include "acquisition/study.h"
#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

std::set<std::string> listing(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    out.insert(fs::relative(e.path(), dir).string());
  return out;
}

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

std::string sort_args(const fs::path& raw, const fs::path& out) {
  return "sort --manifest '" + (raw / "manifest.csv").string() + "' --probe '" +
         (raw / "probe.json").string() + "' --out '" + out.string() + "'";
}

TEST(SortCli, SortsAndExportsTheSampleStudy) {
  ScratchDir dir{"sort"};
  const std::string manifest_before = read_file(kSample / "manifest.csv");
  const auto sample_before = listing(kSample);
  const fs::path study = dir.path() / "study", pvd = dir.path() / "pvd";
  CliRun r = run_echo4d(sort_args(kSample, study) + " --encoding gzip", dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("192 of 192 frames sorted into 8 phases"), std::string::npos) << r.out;
  EXPECT_EQ(read_file(kSample / "manifest.csv"), manifest_before);  // inputs untouched
  EXPECT_EQ(listing(kSample), sample_before);

  r = run_echo4d("export --study '" + study.string() + "' --pvd '" + pvd.string() + "'",
                 dir.path());
  ASSERT_EQ(r.status, 0) << r.err;

  const echo4d::acquisition::Study s = echo4d::acquisition::read_study(study);
  const auto& g = s.record.grid;
  EXPECT_EQ(g.nphi, 48);  // 24 angles over 180°
  EXPECT_DOUBLE_EQ(g.dr, 0.9);

  // The .pvd names one .vts per phase with its time after the R wave (k · 0.1 s is not known
  // without --ekg, so the phase index).
  QFile file(QString::fromStdString((pvd / "study.pvd").string()));
  ASSERT_TRUE(file.open(QIODevice::ReadOnly));
  QXmlStreamReader xml(&file);
  std::vector<std::pair<double, std::string>> datasets;
  while (!xml.atEnd())
    if (xml.readNext() == QXmlStreamReader::StartElement && xml.name() == QStringLiteral("DataSet"))
      datasets.emplace_back(xml.attributes().value("timestep").toDouble(),
                            xml.attributes().value("file").toString().toStdString());
  ASSERT_FALSE(xml.hasError()) << xml.errorString().toStdString();
  ASSERT_EQ(datasets.size(), 8u);

  for (int p : {0, 5}) {
    EXPECT_EQ(datasets[p].first, p);
    vtkNew<vtkXMLStructuredGridReader> reader;
    reader->SetFileName((pvd / datasets[p].second).c_str());
    reader->Update();
    vtkStructuredGrid* sg = reader->GetOutput();
    int dims[3];
    sg->GetDimensions(dims);
    ASSERT_EQ(dims[0], g.nr);
    ASSERT_EQ(dims[1], g.ny);
    ASSERT_EQ(dims[2], g.nphi + 1);  // the seam layer repeats k = 0
    vtkDataArray* values = sg->GetPointData()->GetArray("intensity");
    vtkDataArray* coverage = sg->GetPointData()->GetArray("coverage");
    ASSERT_NE(values, nullptr);
    ASSERT_NE(coverage, nullptr);
    const auto volume = echo4d::acquisition::load_phase(s, p).volume;
    vtkIdType id = 0;
    for (int k = 0; k <= g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i, ++id) {
          // The geometry definition, written out here: x = r cos φ, y, z = r sin φ.
          const double radius = i * g.dr, y = g.y0 + j * g.dy,
                       phi = g.phi0 + k * 2 * std::numbers::pi / g.nphi;
          double pt[3];
          sg->GetPoint(id, pt);
          ASSERT_NEAR(pt[0], radius * std::cos(phi), 1e-9) << id;
          ASSERT_NEAR(pt[1], y, 1e-9) << id;
          ASSERT_NEAR(pt[2], radius * std::sin(phi), 1e-9) << id;
          const int kk = k % g.nphi;
          ASSERT_EQ(values->GetTuple1(id), volume.at(0, i, j, kk)) << id;
          ASSERT_EQ(coverage->GetTuple1(id), volume.coverage_at(i, j, kk)) << id;
        }
  }
}

TEST(SortCli, EkgGatingFromTheCommandLine) {
  ScratchDir dir{"sort"};
  const fs::path study = dir.path() / "study";
  const CliRun r =
      run_echo4d(sort_args(kSample, study) + " --ekg '" + (kSample / "ekg.csv").string() +
                     "' --phases 8 --interval-s 0.1 --arrhythmia-tolerance 20%",
                 dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const auto s = echo4d::acquisition::read_study(study);
  ASSERT_EQ(s.record.phases.size(), 8u);
  ASSERT_TRUE(s.record.phases[3].time_after_r_s.has_value());
  EXPECT_NEAR(*s.record.phases[3].time_after_r_s, 0.3, 1e-12);
  EXPECT_EQ(s.record.gating.source, "ekg");
  EXPECT_EQ(s.record.gating.arrhythmia_tolerance, 0.2);
  EXPECT_NE(s.record.qc.notes.at(0).find("cyclic heart"), std::string::npos);
}

// Each bad input: exit status 2, the message, and nothing written next to the output.
TEST(SortCli, BadInputFailsWithAMessageAndWritesNothing) {
  ScratchDir dir{"sort"};
  const fs::path raw = dir.path() / "raw";
  fs::copy(kSample, raw, fs::copy_options::recursive);
  const fs::path out = dir.path() / "study";
  const auto before = listing(dir.path());
  auto expect_failure = [&](const std::string& args, std::initializer_list<std::string> needles) {
    const CliRun r = run_echo4d(args, dir.path());
    EXPECT_EQ(r.status, 2) << args << "\n" << r.err;
    for (const auto& needle : needles)
      EXPECT_NE(r.err.find(needle), std::string::npos) << "wanted '" << needle << "' in:\n"
                                                       << r.err;
    EXPECT_EQ(listing(dir.path()), before) << args;
  };
  expect_failure("sort --probe x --out '" + out.string() + "'",
                 {"missing required option --manifest"});
  expect_failure(sort_args(raw, out) + " --duplicates last", {"--duplicates 'last' is not one of"});
  expect_failure(sort_args(raw, out) + " --phases 8", {"give --ekg too"});
  expect_failure(sort_args(raw, out) + " --ekg '" + (raw / "ekg.csv").string() + "' --phases 8",
                 {"missing required option --interval-s"});

  const std::string manifest = read_file(raw / "manifest.csv");
  auto with_manifest = [&](const std::string& text, std::initializer_list<std::string> needles) {
    std::ofstream(raw / "manifest.csv", std::ios::binary) << text;
    expect_failure(sort_args(raw, out), needles);
  };
  with_manifest("file,angle_deg\nframes/a000_p00.png,0\n",
                {(raw / "manifest.csv").string() + " line 1: missing column 'phase'"});
  // Drop two frames: a gap error listing both cells.
  std::string gappy = manifest;
  for (const char* row : {"frames/a003_p02.png,,22.5,2,", "frames/a010_p05.png,,75,5,"}) {
    const auto at = gappy.find(row);
    ASSERT_NE(at, std::string::npos) << row;
    gappy.erase(at, gappy.find('\n', at) - at + 1);
  }
  with_manifest(gappy, {"2 (angle, phase) cells have no usable frame",
                        "(angle 22.5°, phase 2): no frame listed",
                        "(angle 75°, phase 5): no frame listed", "--allow-gaps"});
  std::ofstream(raw / "manifest.csv", std::ios::binary) << manifest;

  expect_failure(
      "export --study '" + raw.string() + "' --pvd '" + (dir.path() / "pvd").string() + "'",
      {"study.json: cannot open"});
}

}  // namespace
}  // namespace echo4d::testing
