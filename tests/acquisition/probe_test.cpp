// probe.json: the shared geometry of the rotating probe. Round trips, the documented example, the
// pixel -> plane mapping and the fan mask against closed forms, and every bad-input message.
#include "acquisition/probe.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <string>

#include "acquisition/probe_simulation.h"
#include "render/util/error.h"
#include "tests/scratch_dir.h"

namespace echo4d::acquisition {
namespace {

namespace fs = std::filesystem;
using echo4d::testing::ScratchDir;

void write_text(const fs::path& p, const std::string& text) {
  std::ofstream out(p, std::ios::binary);
  out << text;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void expect_same_geometry(const ProbeGeometry& a, const ProbeGeometry& b) {
  EXPECT_EQ(a.columns, b.columns);
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_EQ(a.column_spacing_mm, b.column_spacing_mm);
  EXPECT_EQ(a.row_spacing_mm, b.row_spacing_mm);
  EXPECT_EQ(a.axis_column, b.axis_column);
  EXPECT_EQ(a.apex_row, b.apex_row);
  EXPECT_EQ(a.sector.apex_column, b.sector.apex_column);
  EXPECT_EQ(a.sector.apex_row, b.sector.apex_row);
  EXPECT_EQ(a.sector.half_angle_deg, b.sector.half_angle_deg);
  EXPECT_EQ(a.sector.min_depth_mm, b.sector.min_depth_mm);
  EXPECT_EQ(a.sector.max_depth_mm, b.sector.max_depth_mm);
  ASSERT_EQ(a.acquisition.has_value(), b.acquisition.has_value());
  if (a.acquisition) {
    EXPECT_EQ(a.acquisition->phases, b.acquisition->phases);
    EXPECT_EQ(a.acquisition->angles, b.acquisition->angles);
    EXPECT_EQ(a.acquisition->interval_s, b.acquisition->interval_s);
  }
}

// The example of the shared format note (comments removed), as a JSON object to mutate.
const char* kExample = R"({
  "format": "echo4d-probe", "version": 1,
  "image_size": [128, 128],
  "pixel_spacing_mm": [0.9, 0.9],
  "axis_column": 63.5,
  "apex_row": 0.0,
  "sector": {
    "apex": [63.5, 0.0],
    "half_angle_deg": 40.0,
    "depth_range_mm": [2.0, 110.0]
  },
  "acquisition": {"phases": 8, "angles": 24, "interval_s": 0.05}
})";

QJsonObject example_object() {
  return QJsonDocument::fromJson(kExample).object();
}

TEST(ProbeJson, ReadsTheDocumentedExample) {
  ScratchDir dir;
  write_text(dir.path() / "probe.json", kExample);
  const ProbeGeometry p = read_probe_json(dir.path() / "probe.json");
  EXPECT_EQ(p.columns, 128);
  EXPECT_EQ(p.rows, 128);
  EXPECT_EQ(p.column_spacing_mm, 0.9);
  EXPECT_EQ(p.row_spacing_mm, 0.9);
  EXPECT_EQ(p.axis_column, 63.5);
  EXPECT_EQ(p.apex_row, 0.0);
  EXPECT_EQ(p.sector.apex_column, 63.5);
  EXPECT_EQ(p.sector.half_angle_deg, 40.0);
  EXPECT_EQ(p.sector.min_depth_mm, 2.0);
  EXPECT_EQ(p.sector.max_depth_mm, 110.0);
  ASSERT_TRUE(p.acquisition.has_value());
  EXPECT_EQ(p.acquisition->phases, 8);
  EXPECT_EQ(p.acquisition->angles, 24);
  EXPECT_EQ(p.acquisition->interval_s, 0.05);
}

TEST(ProbeJson, RoundTripIsExactIncludingAwkwardDoubles) {
  ScratchDir dir;
  for (int size : {16, 128, 333, 512}) {
    ProbeGeometry probe = default_probe_geometry(size);
    probe.acquisition = AcquisitionInfo{15, 62, 0.8 / 15};
    write_probe_json(dir.path() / "probe.json", probe);
    expect_same_geometry(probe, read_probe_json(dir.path() / "probe.json"));
  }
  // Values with no short decimal form, and no acquisition block.
  ProbeGeometry odd = default_probe_geometry(100);
  odd.column_spacing_mm = 0.1 + 0.2;
  odd.row_spacing_mm = 1.0 / 3.0;
  odd.apex_row = -std::numbers::pi;
  odd.sector.apex_row = std::numbers::e;
  odd.sector.half_angle_deg = 89.999999999999;
  odd.sector.min_depth_mm = 1e-300;
  odd.sector.max_depth_mm = 123456.78901234567;
  write_probe_json(dir.path() / "probe.json", odd);
  expect_same_geometry(odd, read_probe_json(dir.path() / "probe.json"));
}

TEST(ProbeJson, WriteLeavesNoTemporaryAndRejectsInvalidGeometry) {
  ScratchDir dir;
  ProbeGeometry bad = default_probe_geometry(64);
  bad.row_spacing_mm = -1.0;
  EXPECT_THROW(write_probe_json(dir.path() / "probe.json", bad), InputError);
  EXPECT_TRUE(fs::is_empty(dir.path()));
  write_probe_json(dir.path() / "probe.json", default_probe_geometry(64));
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path())) ++files;
  EXPECT_EQ(files, 1);
}

ProbeGeometry small_probe() {
  ProbeGeometry p;
  p.columns = 128;
  p.rows = 110;
  p.column_spacing_mm = 0.5;
  p.row_spacing_mm = 0.75;
  p.axis_column = 63.5;
  p.apex_row = 2.0;
  p.sector = FanSector{63.5, -4.0, 40.0, 2.0, 50.0};
  return p;
}

TEST(ProbeGeometryMapping, PixelToPlaneFollowsTheFormula) {
  const ProbeGeometry p = small_probe();
  // s = (c − axis)·sc, y = (v − apex_row)·sv; the left half has negative s.
  EXPECT_EQ(p.plane_point(73.5, 6.0).s_mm, 5.0);
  EXPECT_EQ(p.plane_point(73.5, 6.0).y_mm, 3.0);
  EXPECT_EQ(p.plane_point(53.5, 2.0).s_mm, -5.0);
  EXPECT_EQ(p.plane_point(53.5, 2.0).y_mm, 0.0);
  EXPECT_EQ(p.plane_point(64.0, 0.0).s_mm, 0.25);  // half-pixel axis: no column is on it
  EXPECT_EQ(p.plane_point(63.0, 0.0).s_mm, -0.25);
  for (double c : {0.0, 17.25, 63.5, 127.0})
    EXPECT_DOUBLE_EQ(p.column_of_radius(p.plane_point(c, 5.0).s_mm), c);
  for (double v : {0.0, 2.0, 55.5, 109.0})
    EXPECT_DOUBLE_EQ(p.row_of_depth(p.plane_point(10.0, v).y_mm), v);
}

TEST(ProbeGeometryMapping, FanMaskMatchesAnIndependentAngleAndDepthTest) {
  const ProbeGeometry p = small_probe();
  const std::vector<std::uint8_t> mask = p.data_mask();
  ASSERT_EQ(mask.size(), static_cast<std::size_t>(p.columns * p.rows));
  int data = 0, checked = 0;
  for (int v = 0; v < p.rows; ++v)
    for (int c = 0; c < p.columns; ++c) {
      const double dx = (c - p.sector.apex_column) * p.column_spacing_mm;
      const double dy = (v - p.sector.apex_row) * p.row_spacing_mm;
      const double d = std::sqrt(dx * dx + dy * dy);
      // The angle from +row by acos (the code uses atan2): pixels within rounding of an edge are
      // ambiguous between the two formulas and skipped.
      const double angle = std::acos(dy / d) * 180.0 / std::numbers::pi;
      const bool near_edge =
          std::fabs(d - 2.0) < 1e-9 || std::fabs(d - 50.0) < 1e-9 || std::fabs(angle - 40.0) < 1e-9;
      const bool expected = d >= 2.0 && d <= 50.0 && angle <= 40.0;
      const bool got = mask[static_cast<std::size_t>(v * p.columns + c)] != 0;
      EXPECT_EQ(got, p.is_data_pixel(c, v));
      if (near_edge) continue;
      ++checked;
      data += expected;
      EXPECT_EQ(got, expected) << "pixel (" << c << ", " << v << ") d=" << d << " angle=" << angle;
    }
  // The fan's area, 40/180·π·(50² − 2²) mm², in pixels of 0.375 mm²: the mask is not degenerate.
  const double fan_pixels = 40.0 / 180.0 * std::numbers::pi * (50.0 * 50.0 - 4.0) / 0.375;
  EXPECT_NEAR(data, fan_pixels, 0.03 * fan_pixels);
  EXPECT_GT(checked, p.columns * p.rows - 50);
  // Hand-picked pixels: straight down inside, too shallow, too deep, and too far sideways.
  EXPECT_TRUE(p.is_data_pixel(63.5, 20.0));
  EXPECT_FALSE(p.is_data_pixel(63.5, -2.0));                // 1.5 mm from the apex < 2 mm
  EXPECT_FALSE(p.is_data_pixel(63.5, 64.0));                // 51 mm > 50 mm
  EXPECT_FALSE(p.is_data_pixel(63.5 + 60.0, -4.0 + 20.0));  // 30 mm sideways at 15 mm: 63°
  EXPECT_FALSE(p.is_data_pixel(63.5, -10.0));               // above the apex
}

// One bad-input case: a change to the example and what the message must name.
struct BadProbeCase {
  const char* name;
  std::function<void(QJsonObject&)> mutate;
  const char* field;    // appears in the message
  const char* problem;  // and so does this
};

QJsonObject with_sector(QJsonObject root, const char* key, const QJsonValue& value) {
  QJsonObject sector = root["sector"].toObject();
  sector[key] = value;
  root["sector"] = sector;
  return root;
}

QJsonObject with_acquisition(QJsonObject root, const char* key, const QJsonValue& value) {
  QJsonObject acq = root["acquisition"].toObject();
  if (value.isUndefined())
    acq.remove(key);
  else
    acq[key] = value;
  root["acquisition"] = acq;
  return root;
}

const std::vector<BadProbeCase>& bad_cases() {
  static const std::vector<BadProbeCase> cases = {
      {"missing axis", [](QJsonObject& o) { o.remove("axis_column"); }, "'axis_column'",
       "is missing"},
      {"missing sector", [](QJsonObject& o) { o.remove("sector"); }, "'sector'", "is missing"},
      {"sector not an object", [](QJsonObject& o) { o["sector"] = 5; }, "'sector'",
       "must be an object"},
      {"NaN spacing (null)",
       [](QJsonObject& o) {
         o["pixel_spacing_mm"] = QJsonArray{QJsonValue(), 0.9};
       },
       "'pixel_spacing_mm[0]'", "finite number, got null"},
      {"string spacing",
       [](QJsonObject& o) {
         o["pixel_spacing_mm"] = QJsonArray{"0.9", 0.9};
       },
       "'pixel_spacing_mm[0]'", "got a string"},
      {"one spacing", [](QJsonObject& o) { o["pixel_spacing_mm"] = QJsonArray{0.9}; },
       "'pixel_spacing_mm'", "two numbers"},
      {"negative spacing",
       [](QJsonObject& o) {
         o["pixel_spacing_mm"] = QJsonArray{-0.9, 0.9};
       },
       "'pixel_spacing_mm[0]'", "must be positive, got -0.9"},
      {"zero row spacing",
       [](QJsonObject& o) {
         o["pixel_spacing_mm"] = QJsonArray{0.9, 0.0};
       },
       "'pixel_spacing_mm[1]'", "must be positive"},
      {"fractional size",
       [](QJsonObject& o) {
         o["image_size"] = QJsonArray{128.5, 128};
       },
       "'image_size[0]'", "integer"},
      {"zero rows",
       [](QJsonObject& o) {
         o["image_size"] = QJsonArray{128, 0};
       },
       "'image_size[1]'", "between 1 and 65535"},
      {"axis right of the image",
       [](QJsonObject& o) {
         o["axis_column"] = 128.0;
         o = with_sector(o, "apex", QJsonArray{128.0, 0.0});
       },
       "'axis_column'", "outside the image"},
      {"axis left of the image",
       [](QJsonObject& o) {
         o["axis_column"] = -0.5;
         o = with_sector(o, "apex", QJsonArray{-0.5, 0.0});
       },
       "'axis_column'", "outside the image"},
      {"asymmetric sector",
       [](QJsonObject& o) {
         o = with_sector(o, "apex", QJsonArray{60.0, 0.0});
       },
       "'sector.apex[0]'", "symmetric about the rotation axis"},
      {"NaN apex row",
       [](QJsonObject& o) {
         o = with_sector(o, "apex", QJsonArray{63.5, QJsonValue()});
       },
       "'sector.apex[1]'", "finite number"},
      {"zero half angle", [](QJsonObject& o) { o = with_sector(o, "half_angle_deg", 0.0); },
       "'sector.half_angle_deg'", "(0, 90)"},
      {"half angle 90", [](QJsonObject& o) { o = with_sector(o, "half_angle_deg", 90.0); },
       "'sector.half_angle_deg'", "(0, 90)"},
      {"reversed depth",
       [](QJsonObject& o) {
         o = with_sector(o, "depth_range_mm", QJsonArray{110.0, 2.0});
       },
       "'sector.depth_range_mm'", "max > min"},
      {"negative depth",
       [](QJsonObject& o) {
         o = with_sector(o, "depth_range_mm", QJsonArray{-1.0, 2.0});
       },
       "'sector.depth_range_mm[0]'", "must not be negative"},
      {"wrong format", [](QJsonObject& o) { o["format"] = "dicom"; }, "'format'", "echo4d-probe"},
      {"future version", [](QJsonObject& o) { o["version"] = 2; }, "'version'", "reads version 1"},
      {"zero phases", [](QJsonObject& o) { o = with_acquisition(o, "phases", 0); },
       "'acquisition.phases'", "at least 1"},
      {"missing angles",
       [](QJsonObject& o) { o = with_acquisition(o, "angles", QJsonValue(QJsonValue::Undefined)); },
       "'acquisition.angles'", "is missing"},
      {"negative interval", [](QJsonObject& o) { o = with_acquisition(o, "interval_s", -0.05); },
       "'acquisition.interval_s'", "must be positive"},
  };
  return cases;
}

TEST(ProbeJson, EveryBadFieldIsNamedWithTheFile) {
  ScratchDir dir;
  const fs::path path = dir.path() / "probe.json";
  for (const BadProbeCase& bad : bad_cases()) {
    SCOPED_TRACE(bad.name);
    QJsonObject root = example_object();
    bad.mutate(root);
    const std::string text = QJsonDocument(root).toJson().toStdString();
    write_text(path, text);
    try {
      read_probe_json(path);
      ADD_FAILURE() << "no error for: " << bad.name;
    } catch (const InputError& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(path.string()), std::string::npos) << message;
      EXPECT_NE(message.find(bad.field), std::string::npos) << message;
      EXPECT_NE(message.find(bad.problem), std::string::npos) << message;
    }
    EXPECT_EQ(read_text(path), text) << "the input was modified";
  }
}

// A hand-written probe.json need not say what it is: format and version default to this
// format's. image_size may be left out when the caller can give it (the sorter: the first
// frame's header); otherwise it is missing, naming the file.
TEST(ProbeJson, FormatVersionAndImageSizeMayBeLeftOut) {
  ScratchDir dir;
  const fs::path path = dir.path() / "probe.json";
  QJsonObject root = example_object();
  root.remove("format");
  root.remove("version");
  write_text(path, QJsonDocument(root).toJson().toStdString());
  write_text(dir.path() / "full.json", kExample);
  expect_same_geometry(read_probe_json(dir.path() / "full.json"), read_probe_json(path));

  root.remove("image_size");
  write_text(path, QJsonDocument(root).toJson().toStdString());
  try {
    read_probe_json(path);
    ADD_FAILURE() << "no image_size and no frame to take it from";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path.string() + ": field 'image_size' is missing"),
              std::string::npos)
        << e.what();
  }
  int asked = 0;
  const auto frame_size = [&] {
    ++asked;
    return std::array<int, 2>{128, 128};
  };
  expect_same_geometry(read_probe_json(dir.path() / "full.json"),
                       read_probe_json(path, frame_size));
  EXPECT_EQ(asked, 1);
  // Given, image_size wins and the frames are not asked; a size from the frames is validated
  // like a given one (the axis must lie inside it).
  read_probe_json(dir.path() / "full.json", frame_size);
  EXPECT_EQ(asked, 1);
  EXPECT_THROW(read_probe_json(path, [] { return std::array<int, 2>{32, 32}; }), InputError);
}

// image_size is capped by what decoding one frame takes against the volume budget: 65535 x 65535
// (within the per-side limit) passed, and each of its frames would have taken 64 GiB.
TEST(ProbeJson, ImageSizeIsCappedByTheVolumeBudget) {
  ScratchDir dir;
  const fs::path path = dir.path() / "probe.json";
  const char* saved = std::getenv("ECHO4D_VOLUME_BUDGET");
  const std::string saved_text = saved ? saved : "";
  ::setenv("ECHO4D_VOLUME_BUDGET", "1G", 1);
  const auto with_size = [&](int columns, int rows) {
    QJsonObject root = example_object();
    root["image_size"] = QJsonArray{columns, rows};
    write_text(path, QJsonDocument(root).toJson().toStdString());
  };
  with_size(8192, 8192);  // 8192² pixels x 16 bytes: exactly 1 GiB
  EXPECT_EQ(read_probe_json(path).columns, 8192);
  for (const auto& [columns, rows] :
       std::vector<std::pair<int, int>>{{8193, 8192}, {65535, 65535}}) {
    with_size(columns, rows);
    try {
      read_probe_json(path);
      ADD_FAILURE() << columns << "x" << rows << " accepted";
    } catch (const InputError& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(path.string() + ": field 'image_size' is " + std::to_string(columns) +
                             "x" + std::to_string(rows) + ": decoding one frame would take"),
                std::string::npos)
          << message;
      EXPECT_NE(message.find("more than the 1024 MiB"), std::string::npos) << message;
    }
  }
  if (saved)
    ::setenv("ECHO4D_VOLUME_BUDGET", saved_text.c_str(), 1);
  else
    ::unsetenv("ECHO4D_VOLUME_BUDGET");
}

TEST(ProbeJson, SyntaxErrorsNameTheLine) {
  ScratchDir dir;
  const fs::path path = dir.path() / "probe.json";
  // JSON has no NaN: a scanner export that writes one is a syntax error on its line.
  write_text(path, "{\n  \"format\": \"echo4d-probe\",\n  \"axis_column\": NaN\n}\n");
  try {
    read_probe_json(path);
    ADD_FAILURE() << "NaN literal accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path.string() + ":3: invalid JSON"), std::string::npos)
        << e.what();
  }
  write_text(path, "[1, 2]");
  EXPECT_THROW(
      {
        try {
          read_probe_json(path);
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find("top level must be a JSON object"),
                    std::string::npos);
          throw;
        }
      },
      InputError);
  try {
    read_probe_json(dir.path() / "absent.json");
    ADD_FAILURE() << "missing file accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("absent.json: cannot open"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace echo4d::acquisition
