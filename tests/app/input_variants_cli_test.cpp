// Inputs other tools write, and hostile ones, through the built binary: a uchar NRRD answers
// `ray` as the float one does; a NRRD with a subnormal spacing exits 2 naming the key (not a
// "--step" it was never given); a hand-written probe.json without format, version or
// image_size sorts; a frame whose header declares 30000² pixels and a probe.json image_size of
// 65535² exit 2 naming the file, with nothing written.
#include <gtest/gtest.h>

#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include "recon/grid/cylindrical.h"
#include "recon/grid/nrrd_io.h"
#include "tests/app/cli_harness.h"
#include "tests/app/cyl_volume_files.h"

namespace echo4d::testing {
namespace {

using echo4d::grid::CylindricalGrid;
using echo4d::grid::CylindricalVolume;

// A small absorption/emission volume with integer values (exact in every NRRD type), written as
// float: NAME.nrrd and NAME_coverage.nrrd.
fs::path write_float_volume(const ScratchDir& dir, const std::string& name) {
  CylindricalGrid g;
  g.nr = 12;
  g.ny = 5;
  g.nphi = 8;
  g.dr = 0.5;
  g.y0 = -1;
  g.dy = 0.5;
  CylindricalVolume v(g, {"absorption", "emission"});
  for (std::size_t s = 0; s < g.sample_count(); ++s) {
    v.field(0)[s] = static_cast<float>(s % 3);
    v.field(1)[s] = static_cast<float>(s % 7);
  }
  v.unify_axis();
  return write_measured_volume(dir.path(), name, v);
}

// The same NRRD with its float samples stored as `type` (one byte each), coverage copied.
fs::path as_uchar(const ScratchDir& dir, const fs::path& float_file, const std::string& name) {
  const std::string all = read_file(float_file);
  const std::size_t offset = echo4d::grid::read_nrrd_header(float_file).data_offset;
  std::string header = all.substr(0, offset);
  header.replace(header.find("type: float"), 11, "type: unsigned char");
  std::string data;
  for (std::size_t at = offset; at < all.size(); at += sizeof(float)) {
    float x;
    std::memcpy(&x, all.data() + at, sizeof x);
    data += static_cast<char>(static_cast<unsigned char>(x));
  }
  const fs::path out = dir.file(name + ".nrrd", header + data);
  fs::copy_file(
      fs::path(float_file).replace_filename(float_file.stem().string() + "_coverage.nrrd"),
      dir / (name + "_coverage.nrrd"));
  return out;
}

const std::string kRays = " --origin 0.3,0.2,-9 --direction 0.1,0.05,1";

TEST(InputVariantsCli, AUcharNrrdAnswersRayAsTheFloatOneDoes) {
  ScratchDir dir{"variants"};
  const fs::path f = write_float_volume(dir, "float_volume");
  const fs::path u = as_uchar(dir, f, "uchar_volume");
  for (const std::string method : {"cylpc", "cylcp --tol 1e-3"}) {
    const CliRun a =
        run_echo4d("ray --volume " + quoted(f) + " --method " + method + kRays, dir.path());
    const CliRun b =
        run_echo4d("ray --volume " + quoted(u) + " --method " + method + kRays, dir.path());
    ASSERT_EQ(a.status, 0) << a.err;
    ASSERT_EQ(b.status, 0) << b.err;
    EXPECT_EQ(a.out, b.out) << method;
    EXPECT_NE(a.out.find("\"estimate\""), std::string::npos) << a.out;
  }
}

TEST(InputVariantsCli, ASubnormalSpacingIsReportedAsItsKeyNotAsAStep) {
  ScratchDir dir{"variants"};
  const fs::path f = write_float_volume(dir, "tiny");
  std::string text = read_file(f);
  text.replace(text.find("echo4d_dr_mm:=0.5"), 17, "echo4d_dr_mm:=4e-320");
  dir.file("tiny.nrrd", text);
  const CliRun r = run_echo4d("ray --volume " + quoted(f) + " --method cylpc" + kRays, dir.path());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find(f.string() + ": echo4d_dr_mm '4e-320' is not a spacing echo4d accepts"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(r.err.find("--step"), std::string::npos) << r.err;
  EXPECT_EQ(r.out, "");
}

// An intensity volume given to a renderer that needs absorption and emission: the message names
// the file.
TEST(InputVariantsCli, AVolumeWithoutTheNeededFieldsIsReportedWithItsFile) {
  ScratchDir dir{"variants"};
  CylindricalGrid g;
  g.nr = 4;
  g.ny = 3;
  g.nphi = 4;
  CylindricalVolume v(g, {"intensity"});
  const fs::path f = write_measured_volume(dir.path(), "echo", v);
  const CliRun r = run_echo4d("ray --volume " + quoted(f) + " --method cylpc" + kRays, dir.path());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find(f.string() + ": volume has no field 'absorption' (it has: intensity)"),
            std::string::npos)
      << r.err;
}

// A raw study of the phantom, its probe.json rewritten by `edit`.
fs::path phantom_with_probe(const ScratchDir& dir, const std::string& name,
                            void (*edit)(QJsonObject&)) {
  const fs::path raw = dir / name;
  const CliRun r = run_echo4d(
      "phantom --out " + quoted(raw) + " --size 32 --angles 6 --phases 2 --seed 1", dir.path());
  EXPECT_EQ(r.status, 0) << r.err;
  QJsonObject probe =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(raw / "probe.json"))).object();
  edit(probe);
  dir.file(name + "/probe.json", QJsonDocument(probe).toJson().toStdString());
  return raw;
}

std::string sort_args(const fs::path& raw, const fs::path& out) {
  return "sort --manifest " + quoted(raw / "manifest.csv") + " --probe " +
         quoted(raw / "probe.json") + " --out " + quoted(out);
}

TEST(InputVariantsCli, AHandWrittenProbeWithoutFormatVersionOrImageSizeSorts) {
  ScratchDir dir{"variants"};
  const fs::path raw = phantom_with_probe(dir, "raw", [](QJsonObject& p) {
    p.remove("format");
    p.remove("version");
    p.remove("image_size");
  });
  const CliRun r = run_echo4d(sort_args(raw, dir / "study"), dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject written =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(dir / "study" / "probe.json")))
          .object();
  EXPECT_EQ(QJsonDocument(written["image_size"].toArray()).toJson(QJsonDocument::Compact),
            QByteArray("[32,32]"));
}

TEST(InputVariantsCli, HugeImageSizesExitTwoAndWriteNothing) {
  ScratchDir dir{"variants"};
  // probe.json claiming 65535² pixels a frame (64 GiB each), under a 4 GiB budget whatever the
  // machine's memory; the children inherit it.
  ASSERT_EQ(::setenv("ECHO4D_VOLUME_BUDGET", "4G", 1), 0);
  fs::path raw = phantom_with_probe(dir, "huge_probe", [](QJsonObject& p) {
    p["image_size"] = QJsonArray{65535, 65535};
  });
  CliRun r = run_echo4d(sort_args(raw, dir / "study"), dir.path());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find((raw / "probe.json").string() + ": field 'image_size' is 65535x65535"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("more than the 4096 MiB"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "study"));
  ::unsetenv("ECHO4D_VOLUME_BUDGET");

  // A frame whose PNG header declares 30000 x 30000 pixels, and nothing more.
  raw = phantom_with_probe(dir, "huge_frame", [](QJsonObject&) {});
  std::string png = "\x89PNG\r\n\x1a\n";
  png += std::string("\0\0\0\x0dIHDR", 8);
  png += std::string("\0\0\x75\x30\0\0\x75\x30\x08\0\0\0\0", 13);  // 30000 = 0x7530
  png += std::string(4, '\0');                                     // CRC (never reached)
  const std::string manifest = read_file(raw / "manifest.csv");
  const std::size_t first = manifest.find('\n') + 1;
  const std::string frame = manifest.substr(first, manifest.find(',', first) - first);
  dir.file("huge_frame/" + frame, png);
  r = run_echo4d(sort_args(raw, dir / "study"), dir.path());
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find(frame + ": frame is 30000x30000 pixels (as its header declares; not "
                               "decoded), but probe.json's image_size is 32x32"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(dir / "study"));
}

}  // namespace
}  // namespace echo4d::testing
