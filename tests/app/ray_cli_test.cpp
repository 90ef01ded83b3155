// The `echo4d ray` and `echo4d render` command lines through the real binary: the JSON contract
// (ids echoed in order, certified bounds containing closed forms, 17-digit numbers, bad lines
// answered with errors and exit status 2), missing or invalid volumes, and images written.
#include <gtest/gtest.h>

#include <QJsonArray>
#include <QJsonObject>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "recon/grid/rect_volume.h"
#include "render/image_io.h"
#include "tests/app/cli_harness.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::testing {
namespace {

void write_text(const fs::path& p, const std::string& text) {
  std::ofstream(p) << text;
}

// Constant σ = 0.5, ε = 2 in a 6×5×4 box with anisotropic spacing: along a ray of length L inside,
// I = ε/σ·(1 − e^{−σL}) = 4·(1 − e^{−L/2}).
fs::path constant_volume(const ScratchDir& dir) {
  const fs::path p = dir / "constant.vti";
  echo4d::grid::write_vti(
      p, echo4d::recon::constant_volume({6, 5, 4}, {1, 2, 3}, {0.5, 1, 2}, 0.5, 2.0));
  return p;
}

TEST(RayCli, CpAnswersEveryLineInOrderWithCertifiedBounds) {
  ScratchDir dir{"ray"};
  const fs::path volume = constant_volume(dir);
  // Box: x in [1, 3.5], y in [2, 6], z in [3, 9].
  write_text(dir / "rays.jsonl",
             "{\"id\": 1, \"origin\": [0, 4, 6], \"direction\": [2, 0, 0]}\n"       // L = 2.5
             "{\"id\": \"s\", \"origin\": [2, 4, 0], \"direction\": [0, 0, 1]}\n"   // L = 6
             "\n"                                                                   // skipped
             "{\"id\": [1,2], \"origin\": [2, 4, 5], \"direction\": [0, -1, 0]}\n"  // inside: L = 2
             "{\"id\": 4, \"origin\": [0, 0, 0], \"direction\": [-1, 0, 0]}\n");    // misses
  const JsonCliRun r =
      run_echo4d_json("ray --volume '" + volume.string() + "' --method cp --tol 1e-9 --batch '" +
                          (dir / "rays.jsonl").string() + "'",
                      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_EQ(r.objects.size(), 4u) << r.out;
  const double lengths[] = {2.5, 6, 2, 0};
  EXPECT_EQ(r.objects[0]["id"].toInt(), 1);
  EXPECT_EQ(r.objects[1]["id"].toString(), "s");
  EXPECT_EQ(r.objects[2]["id"].toArray(), (QJsonArray{1, 2}));
  for (int n = 0; n < 4; ++n) {
    const QJsonObject& o = r.objects[n];
    const long double exact = 4.0L * -std::expm1(-0.5L * lengths[n]);
    EXPECT_LE(o["lower"].toDouble(), exact + 1e-15) << n;
    EXPECT_GE(o["upper"].toDouble(), exact - 1e-15) << n;
    EXPECT_LE(o["upper"].toDouble() - o["lower"].toDouble(), 1e-9) << n;
    EXPECT_TRUE(o["met"].toBool()) << n;
    EXPECT_NEAR(o["transparency"].toDouble(), std::exp(-0.5 * lengths[n]), 1e-9) << n;
    for (const char* key :
         {"estimate", "lower", "upper", "transparency", "quadratures", "segments"})
      EXPECT_TRUE(o[key].isDouble()) << n << " " << key;
  }
  EXPECT_EQ(r.objects[0]["segments"].toInt(), 5);  // five cells along x
  EXPECT_EQ(r.objects[3]["segments"].toInt(), 0);
  // 17 significant digits: 4(1 − e^{−1.25}) is not a short decimal.
  EXPECT_NE(r.out.find("\"lower\": 2.85"), std::string::npos);
  const auto at = r.out.find("\"estimate\": ") + 12;
  const std::string digits = r.out.substr(at, r.out.find(',', at) - at);
  EXPECT_GE(digits.size(), 17u) << digits;
}

TEST(RayCli, AebAndFtbContainTheClosedFormThroughTheCommandLine) {
  ScratchDir dir{"ray"};
  const fs::path volume = constant_volume(dir);
  write_text(dir / "rays.jsonl",
             "{\"id\": 1, \"origin\": [0, 4, 6], \"direction\": [2, 0, 0]}\n"     // L = 2.5
             "{\"id\": 2, \"origin\": [2, 4, 5], \"direction\": [0, -1, 0]}\n"    // inside: L = 2
             "{\"id\": 3, \"origin\": [0, 0, 0], \"direction\": [-1, 0, 0]}\n");  // misses
  const double lengths[] = {2.5, 2, 0};
  for (const char* method : {"aeb", "ftb"}) {
    const JsonCliRun r = run_echo4d_json("ray --volume " + quoted(volume) + " --method " + method +
                                             " --tol 1e-9 --batch " + quoted(dir / "rays.jsonl"),
                                         dir.path());
    ASSERT_EQ(r.status, 0) << method << ": " << r.err;
    ASSERT_EQ(r.objects.size(), 3u) << r.out;
    for (int n = 0; n < 3; ++n) {
      const QJsonObject& o = r.objects[n];
      EXPECT_EQ(o["id"].toInt(), n + 1);
      const long double exact = 4.0L * -std::expm1(-0.5L * lengths[n]);
      // The long-double closed form is exact to ~1e-19; 1e-15 only absorbs its own rounding.
      EXPECT_LE(o["lower"].toDouble(), exact + 1e-15) << method << " " << n;
      EXPECT_GE(o["upper"].toDouble(), exact - 1e-15) << method << " " << n;
      EXPECT_LE(o["upper"].toDouble() - o["lower"].toDouble(), 1e-9) << method << " " << n;
      EXPECT_TRUE(o["met"].toBool()) << method << " " << n;
    }
  }
}

TEST(RayCli, PcGivesEstimateAndTransparencyOnly) {
  ScratchDir dir{"ray"};
  const fs::path volume = constant_volume(dir);
  write_text(dir / "rays.jsonl", "{\"id\": 7, \"origin\": [0, 4, 6], \"direction\": [1, 0, 0]}\n");
  const JsonCliRun r =
      run_echo4d_json("ray --volume '" + volume.string() + "' --method pc --step 0.1 --batch '" +
                          (dir / "rays.jsonl").string() + "'",
                      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_EQ(r.objects.size(), 1u);
  EXPECT_EQ(r.objects[0]["id"].toInt(), 7);
  // pc is exact for a constant volume.
  EXPECT_NEAR(r.objects[0]["estimate"].toDouble(), 4 * -std::expm1(-1.25), 1e-13);
  EXPECT_NEAR(r.objects[0]["transparency"].toDouble(), std::exp(-1.25), 1e-13);
  EXPECT_FALSE(r.objects[0].contains("lower"));
  EXPECT_FALSE(r.objects[0].contains("upper"));
}

TEST(RayCli, BadLinesGetErrorsTheOthersAreAnsweredExitTwo) {
  ScratchDir dir{"ray"};
  const fs::path volume = constant_volume(dir);
  write_text(dir / "rays.jsonl",
             "{\"id\": 1, \"origin\": [0, 4, 6], \"direction\": [1, 0, 0]}\n"
             "not json\n"
             "{\"id\": 3, \"origin\": [0, 4], \"direction\": [1, 0, 0]}\n"
             "{\"id\": 4, \"origin\": [0, 4, 6], \"direction\": [0, 0, 0]}\n"
             "{\"id\": 5, \"direction\": [1, 0, 0]}\n"
             "{\"id\": 6, \"origin\": [0, \"x\", 6], \"direction\": [1, 0, 0]}\n"
             "[1, 2, 3]\n"
             "{\"id\": 8, \"origin\": [0, 4, 6], \"direction\": [1, 0, 0]}\n");
  const JsonCliRun r =
      run_echo4d_json("ray --volume '" + volume.string() + "' --method cp --tol 1e-6 --batch '" +
                          (dir / "rays.jsonl").string() + "'",
                      dir.path());
  EXPECT_EQ(r.status, 2);
  ASSERT_EQ(r.objects.size(), 8u) << r.out;
  EXPECT_TRUE(r.objects[0].contains("lower"));
  EXPECT_TRUE(r.objects[7].contains("lower"));
  EXPECT_EQ(r.objects[7]["id"].toInt(), 8);
  const char* fragments[] = {"line 2", "origin", "non-zero", "missing \"origin\"",
                             "origin", "object"};
  for (int n = 1; n <= 6; ++n) {
    ASSERT_TRUE(r.objects[n].contains("error")) << n;
    EXPECT_NE(r.objects[n]["error"].toString().toStdString().find(fragments[n - 1]),
              std::string::npos)
        << r.objects[n]["error"].toString().toStdString();
    EXPECT_FALSE(r.objects[n].contains("lower"));
  }
  EXPECT_TRUE(r.objects[1]["id"].isNull());  // unparseable: no id to echo
  EXPECT_EQ(r.objects[2]["id"].toInt(), 3);
}

// Emission near the largest double overflows the bounds: every line is still strict JSON (no
// nan/inf tokens, which JSON has not), the overflowing bound null and the ray unmet.
TEST(RayCli, OverflowingBoundsAreNullAndEveryLineIsStrictJson) {
  ScratchDir dir{"ray"};
  const fs::path p = dir / "bright.vti";
  echo4d::grid::write_vti(
      p, echo4d::recon::constant_volume({3, 3, 3}, {0, 0, 0}, {1, 1, 1}, 0.0, 1.7e308));
  write_text(dir / "rays.jsonl",
             "{\"id\": 1, \"origin\": [-1, 1, 1], \"direction\": [1, 0, 0]}\n"
             "{\"id\": 2, \"origin\": [-1, 0.5, 0.5], \"direction\": [1, 0.01, 0]}\n");
  for (const char* method : {"cp", "aeb", "ftb"}) {
    const JsonCliRun r = run_echo4d_json("ray --volume " + quoted(p) + " --method " + method +
                                             " --tol 1e-3 --batch " + quoted(dir / "rays.jsonl"),
                                         dir.path());
    ASSERT_EQ(r.objects.size(), 2u) << method << ": " << r.out << r.err;
    for (const std::string& line : r.lines()) {
      EXPECT_EQ(line.find("nan"), std::string::npos) << method << ": " << line;
      EXPECT_EQ(line.find("inf"), std::string::npos) << method << ": " << line;
    }
    for (const QJsonObject& o : r.objects) {
      // The exact value is 1.7e308 · 2 (length 2 at σ = 0): beyond every double.
      EXPECT_TRUE(o["upper"].isNull()) << method << ": " << r.out;
      EXPECT_FALSE(o["met"].toBool()) << method << ": " << r.out;
    }
  }
}

// Results that cannot be written are not lost silently: exit 1 with a message.
TEST(RayCli, AFullStandardOutputExitsOneWithAMessage) {
  ScratchDir dir{"ray"};
  const fs::path volume = constant_volume(dir);
  const std::string command = std::string("'") + ECHO4D_BINARY + "' ray --volume " +
                              quoted(volume) +
                              " --method cp --tol 1e-6 --origin 0,4,6 --direction 1,0,0 "
                              ">/dev/full 2>" +
                              quoted(dir / "err.txt");
  const int raw = std::system(command.c_str());
  ASSERT_TRUE(WIFEXITED(raw));
  EXPECT_EQ(WEXITSTATUS(raw), 1);
  EXPECT_NE(read_file(dir / "err.txt").find("cannot write the results to standard output"),
            std::string::npos)
      << read_file(dir / "err.txt");
}

TEST(RayCli, MissingOrInvalidVolumeAndBadArgumentsExitTwo) {
  ScratchDir dir{"ray"};
  write_text(dir / "rays.jsonl", "{\"id\": 1, \"origin\": [0, 4, 6], \"direction\": [1, 0, 0]}\n");
  const std::string batch = " --batch '" + (dir / "rays.jsonl").string() + "'";
  JsonCliRun r = run_echo4d_json(
      "ray --volume '" + (dir / "absent.vti").string() + "' --method cp --tol 1e-3" + batch,
      dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("absent.vti"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
  write_text(dir / "bad.vti", "<VTKFile type=\"ImageData\"> broken");
  r = run_echo4d_json(
      "ray --volume '" + (dir / "bad.vti").string() + "' --method cp --tol 1e-3" + batch,
      dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("bad.vti"), std::string::npos) << r.err;
  const fs::path volume = constant_volume(dir);
  const std::string v = "ray --volume '" + volume.string() + "'";
  for (const std::string& args :
       {v + " --method cp --tol -1" + batch, v + " --method cp --tol 1e-3 --step 0.5" + batch,
        v + " --method pc --tol 1e-3" + batch, v + " --method cp --tol 1e-3"}) {
    r = run_echo4d_json(args, dir.path());
    EXPECT_EQ(r.status, 2) << args << "\n" << r.err;
    EXPECT_FALSE(r.err.empty()) << args;
  }
  // One ray without a batch file.
  r = run_echo4d_json(v + " --method cp --tol 1e-6 --origin 0,4,6 --direction 1,0,0", dir.path());
  EXPECT_EQ(r.status, 0) << r.err;
  ASSERT_EQ(r.objects.size(), 1u);
  EXPECT_NEAR(r.objects[0]["estimate"].toDouble(), 4 * -std::expm1(-1.25), 1e-6);
}

TEST(RenderCli, WritesExrLayersAndPngCertifiedToTheTolerance) {
  ScratchDir dir{"ray"};
  const fs::path volume = dir / "ct.vti";
  echo4d::grid::write_vti(volume, echo4d::recon::ct_phantom({40, 30, 24}));
  const std::string base = "render --volume '" + volume.string() + "' --size 48x32 ";
  JsonCliRun r = run_echo4d_json(
      base + "--method cp --rel-tol 0.01 --out '" + (dir / "a.png").string() + "'", dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const cv::Mat png = cv::imread((dir / "a.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(png.cols, 48);
  ASSERT_EQ(png.rows, 32);
  double lo = 0, hi = 0;
  cv::minMaxLoc(png, &lo, &hi);
  EXPECT_EQ(hi, 255);  // scaled to the brightest pixel
  EXPECT_EQ(lo, 0);    // the corners see no volume
  r = run_echo4d_json(
      base + "--method cp --tol 1e-3 --camera 'eye=20,15,80;at=20,15,12;fov=35' --out '" +
          (dir / "a.exr").string() + "'",
      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  // Read back independently of render/image_io: OpenCV's EXR reader is not built with every
  // Debian OpenCV, so check the file is a real EXR by its magic number and size.
  const std::string exr = read_file(dir / "a.exr");
  ASSERT_GT(exr.size(), 4u);
  EXPECT_EQ(static_cast<unsigned char>(exr[0]), 0x76);
  EXPECT_EQ(static_cast<unsigned char>(exr[1]), 0x2f);
  for (const char* layer : {"estimate", "lower", "upper", "error"})
    EXPECT_NE(exr.find(layer), std::string::npos) << layer;
  r = run_echo4d_json(base + "--method pc --tol 1e-3 --out '" + (dir / "b.png").string() + "'",
                      dir.path());
  EXPECT_EQ(r.status, 2);
  r = run_echo4d_json(base + "--method cp --tol 1e-3 --out '" + (dir / "b.tiff").string() + "'",
                      dir.path());
  EXPECT_EQ(r.status, 2);
  r = run_echo4d_json(
      base + "--method cp --tol 1e-3 --camera 'zoom=3' --out '" + (dir / "b.png").string() + "'",
      dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("zoom"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "b.png"));
}

// --rel-tol times a dim view's brightest pixel can underflow the double range: the render then
// asks for the smallest positive double (never looser than asked), as compare does, instead of
// calling a bright view empty. A view that is truly empty is still refused.
TEST(RenderCli, ARelativeToleranceThatUnderflowsRendersAtTheSmallestDouble) {
  ScratchDir dir{"ray"};
  const fs::path dim = dir / "dim.vti", dark = dir / "dark.vti";
  echo4d::grid::write_vti(dim, echo4d::recon::constant_volume({6, 6, 6}, Eigen::Vector3d::Zero(),
                                                              Eigen::Vector3d::Ones(), 0.5, 1e-3));
  echo4d::grid::write_vti(dark, echo4d::recon::constant_volume({6, 6, 6}, Eigen::Vector3d::Zero(),
                                                               Eigen::Vector3d::Ones(), 0.5, 0.0));
  const std::string options = " --size 8x8 --method cp --rel-tol 5e-324 --out ";
  CliRun r =
      run_echo4d("render --volume " + quoted(dim) + options + quoted(dir / "dim.exr"), dir.path());
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("absolute tolerance 4.94066e-324"), std::string::npos) << r.err;
  r = run_echo4d("render --volume " + quoted(dark) + options + quoted(dir / "dark.exr"),
                 dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("no pixel is certifiably brighter than 0"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "dark.exr"));
}

// `render --method aeb|ftb` through the binary: every pixel's certified interval is at most the
// tolerance wide and intersects the interval of a cp render certified 100× tighter (both contain
// the exact value, so they must meet), read back from the EXR files the commands wrote.
TEST(RenderCli, AebAndFtbImagesAreCertifiedAgainstATighterCpImage) {
  ScratchDir dir{"ray"};
  const fs::path volume = dir / "ct.vti";
  echo4d::grid::write_vti(volume, echo4d::recon::ct_phantom({40, 30, 24}));
  const std::string base = "render --volume '" + volume.string() + "' --size 40x28 ";
  const double tol = 2e-3;
  const auto render = [&](const std::string& method, double t) {
    const fs::path out = dir / (method + ".exr");
    const JsonCliRun r = run_echo4d_json(base + "--method " + method + " --tol " +
                                             std::to_string(t) + " --out '" + out.string() + "'",
                                         dir.path());
    EXPECT_EQ(r.status, 0) << method << ": " << r.err;
    return render::read_exr(out);
  };
  const render::Image cp = render("cp", tol / 100);
  for (const std::string method : {"aeb", "ftb"}) {
    const render::Image img = render(method, tol);
    ASSERT_EQ(img.width(), cp.width());
    ASSERT_EQ(img.height(), cp.height());
    int lit = 0;
    for (int y = 0; y < img.height(); ++y)
      for (int x = 0; x < img.width(); ++x) {
        const float lo = img.at("lower", x, y), hi = img.at("upper", x, y);
        ASSERT_LE(lo, img.at("estimate", x, y)) << method << " pixel " << x << "," << y;
        ASSERT_GE(hi, img.at("estimate", x, y)) << method << " pixel " << x << "," << y;
        // float storage rounds each bound outward by at most one float ulp of the value.
        ASSERT_LE(hi - lo, tol + 4e-7 * std::max(1.0f, std::fabs(hi)))
            << method << " pixel " << x << "," << y;
        ASSERT_LE(lo, cp.at("upper", x, y)) << method << " pixel " << x << "," << y;
        ASSERT_GE(hi, cp.at("lower", x, y)) << method << " pixel " << x << "," << y;
        if (cp.at("lower", x, y) > 10 * tol) ++lit;
      }
    EXPECT_GT(lit, img.width() * img.height() / 10) << "the phantom should fill the view";
  }
}

// `render --method aeb --progressive`: one certified image per pass, each at most its pass's
// tolerance (printed on stderr) wide and intersecting a cp image certified far tighter; the
// tolerances fall by --factor down to the relative target and --out is the last pass.
// Runaway work is refused before it starts: a march of more than 1e7 steps per ray, and a
// progressive factor so close to 1 that its passes would fill the disk.
TEST(RenderCli, RunawayStepsAndPassesAreRefusedAndWriteNothing) {
  ScratchDir dir{"ray"};
  const fs::path volume = constant_volume(dir);
  CliRun r = run_echo4d("ray --volume " + quoted(volume) +
                            " --method pc --step 1e-17 --origin 0,4,6 --direction 1,0,0",
                        dir.path());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("more than the 1e7 echo4d marches"), std::string::npos) << r.err;
  r = run_echo4d("render --volume " + quoted(volume) + " --size 8x8 --method aeb --rel-tol 0.01 " +
                     "--progressive --start-rel-tol 0.5 --factor 1.0000001 --out " +
                     quoted(dir / "p.exr"),
                 dir.path());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("passes, more than 64"), std::string::npos) << r.err;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    EXPECT_NE(e.path().extension(), ".exr") << "wrote " << e.path();
    EXPECT_NE(e.path().extension(), ".png") << "wrote " << e.path();
  }
}

TEST(RenderCli, ProgressiveAebWritesEveryPassCertified) {
  ScratchDir dir{"ray"};
  const fs::path volume = dir / "ct.vti";
  echo4d::grid::write_vti(volume, echo4d::recon::ct_phantom({40, 30, 24}));
  const std::string base = "render --volume '" + volume.string() + "' --size 40x28 ";
  JsonCliRun r = run_echo4d_json(
      base + "--method aeb --rel-tol 0.01 --progressive --start-rel-tol 0.64 --factor 4 --out '" +
          (dir / "p.exr").string() + "'",
      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  // From the lines "render: aeb pass K tolerance X: ...", X in round-trip precision.
  std::vector<double> tolerances;
  std::istringstream lines(r.err);
  for (std::string line; std::getline(lines, line);) {
    const std::size_t at = line.find(" tolerance ");
    if (line.find("aeb pass ") != std::string::npos && at != std::string::npos)
      tolerances.push_back(std::stod(line.substr(at + 11)));
  }
  ASSERT_EQ(tolerances.size(), 4u) << r.err;  // 0.64, 0.16, 0.04, 0.01 of the brightest pixel
  for (std::size_t k = 1; k < tolerances.size(); ++k)
    EXPECT_NEAR(tolerances[k - 1] / tolerances[k], 4, 1e-9) << r.err;
  r = run_echo4d_json(base + "--method cp --tol " + std::to_string(tolerances.back() / 100) +
                          " --out '" + (dir / "cp.exr").string() + "'",
                      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const render::Image cp = render::read_exr(dir / "cp.exr");
  for (std::size_t k = 0; k < tolerances.size(); ++k) {
    const fs::path pass = dir / ("p.pass" + std::to_string(k) + ".exr");
    ASSERT_TRUE(fs::exists(pass)) << pass;
    const render::Image img = render::read_exr(pass);
    for (int y = 0; y < img.height(); ++y)
      for (int x = 0; x < img.width(); ++x) {
        const float lo = img.at("lower", x, y), hi = img.at("upper", x, y);
        ASSERT_LE(hi - lo, tolerances[k] + 4e-7 * std::max(1.0f, std::fabs(hi)))
            << "pass " << k << " pixel " << x << "," << y;
        ASSERT_LE(lo, cp.at("upper", x, y)) << "pass " << k << " pixel " << x << "," << y;
        ASSERT_GE(hi, cp.at("lower", x, y)) << "pass " << k << " pixel " << x << "," << y;
      }
  }
  EXPECT_EQ(read_file(dir / "p.exr"), read_file(dir / "p.pass3.exr"));
  // Progressive without aeb or without --rel-tol, and pass options without --progressive.
  for (const std::string bad :
       {"--method cp --rel-tol 0.01 --progressive", "--method aeb --tol 0.01 --progressive",
        "--method aeb --rel-tol 0.01 --factor 2",
        "--method aeb --rel-tol 0.01 --progressive --factor 1",
        "--method aeb --rel-tol 0.01 --progressive --start-rel-tol 0.001"}) {
    r = run_echo4d_json(base + bad + " --out '" + (dir / "bad.exr").string() + "'", dir.path());
    EXPECT_EQ(r.status, 2) << bad;
    EXPECT_FALSE(fs::exists(dir / "bad.exr")) << bad;
  }
}

}  // namespace
}  // namespace echo4d::testing
