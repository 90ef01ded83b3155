#include "acquisition/probe.h"

#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonParseError>
#include <QJsonValue>
#include <QString>
#include <cmath>
#include <fstream>
#include <iterator>
#include <numbers>
#include <sstream>

#include "recon/grid/limits.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::acquisition {
namespace {

constexpr const char* kFormatName = "echo4d-probe";
constexpr int kFormatVersion = 1;
// The largest image side we accept; far beyond any scanner, small enough that sizes never overflow.
constexpr int kMaxImageSide = 65535;

std::string number_text(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

[[noreturn]] void field_error(const std::string& source, const std::string& field,
                              const std::string& problem) {
  throw InputError(source + ": field '" + field + "' " + problem);
}

std::string json_type_name(const QJsonValue& v) {
  switch (v.type()) {
    case QJsonValue::Null:
      return "null";
    case QJsonValue::Bool:
      return "a boolean";
    case QJsonValue::Double:
      return "a number";
    case QJsonValue::String:
      return "a string";
    case QJsonValue::Array:
      return "an array";
    case QJsonValue::Object:
      return "an object";
    case QJsonValue::Undefined:
      break;
  }
  return "missing";
}

// Reads JSON fields, naming the file and the field's path ("sector.apex[1]") in every error.
class FieldReader {
 public:
  explicit FieldReader(std::string source) : source_(std::move(source)) {}

  QJsonValue member(const QJsonObject& obj, const std::string& prefix,
                    const std::string& key) const {
    const QJsonValue v = obj.value(QString::fromStdString(key));
    if (v.isUndefined()) field_error(source_, prefix + key, "is missing");
    return v;
  }

  QJsonObject object(const QJsonObject& obj, const std::string& prefix,
                     const std::string& key) const {
    const QJsonValue v = member(obj, prefix, key);
    if (!v.isObject())
      field_error(source_, prefix + key, "must be an object, got " + json_type_name(v));
    return v.toObject();
  }

  double number(const QJsonValue& v, const std::string& field) const {
    // JSON has no NaN or infinity; Qt writes them as null, so null is how a NaN arrives.
    if (!v.isDouble())
      field_error(source_, field, "must be a finite number, got " + json_type_name(v));
    const double d = v.toDouble();
    if (!std::isfinite(d)) field_error(source_, field, "must be a finite number");
    return d;
  }

  double number(const QJsonObject& obj, const std::string& prefix, const std::string& key) const {
    return number(member(obj, prefix, key), prefix + key);
  }

  int integer(const QJsonValue& v, const std::string& field) const {
    const double d = number(v, field);
    if (d != std::floor(d) || std::fabs(d) > kMaxImageSide)
      field_error(source_, field,
                  "must be an integer of at most " + std::to_string(kMaxImageSide) + ", got " +
                      number_text(d));
    return static_cast<int>(d);
  }

  std::array<double, 2> pair(const QJsonObject& obj, const std::string& prefix,
                             const std::string& key) const {
    const QJsonValue v = member(obj, prefix, key);
    if (!v.isArray() || v.toArray().size() != 2)
      field_error(source_, prefix + key, "must be an array of two numbers");
    const QJsonArray a = v.toArray();
    return {number(a[0], prefix + key + "[0]"), number(a[1], prefix + key + "[1]")};
  }

  std::array<int, 2> integer_pair(const QJsonObject& obj, const std::string& prefix,
                                  const std::string& key) const {
    const QJsonValue v = member(obj, prefix, key);
    if (!v.isArray() || v.toArray().size() != 2)
      field_error(source_, prefix + key, "must be an array of two integers");
    const QJsonArray a = v.toArray();
    return {integer(a[0], prefix + key + "[0]"), integer(a[1], prefix + key + "[1]")};
  }

 private:
  std::string source_;
};

// 1-based line of a byte offset, for JSON syntax errors.
int line_of_offset(const QByteArray& bytes, int offset) {
  int line = 1;
  for (int i = 0; i < offset && i < bytes.size(); ++i)
    if (bytes[i] == '\n') ++line;
  return line;
}

QJsonArray json_pair(double a, double b) {
  return QJsonArray{a, b};
}

}  // namespace

PlanePoint ProbeGeometry::plane_point(double column, double row) const {
  return {(column - axis_column) * column_spacing_mm, (row - apex_row) * row_spacing_mm};
}

double ProbeGeometry::column_of_radius(double s_mm) const {
  return axis_column + s_mm / column_spacing_mm;
}

double ProbeGeometry::row_of_depth(double y_mm) const {
  return apex_row + y_mm / row_spacing_mm;
}

bool ProbeGeometry::is_data_pixel(double column, double row) const {
  const double dx = (column - sector.apex_column) * column_spacing_mm;
  const double dy = (row - sector.apex_row) * row_spacing_mm;
  const double distance = std::hypot(dx, dy);
  if (!(distance >= sector.min_depth_mm && distance <= sector.max_depth_mm)) return false;
  if (distance == 0.0) return true;  // the apex itself (min_depth 0): every direction is 'in'
  const double angle_deg = std::atan2(std::fabs(dx), dy) * (180.0 / std::numbers::pi);
  return angle_deg <= sector.half_angle_deg;
}

std::vector<std::uint8_t> ProbeGeometry::data_mask() const {
  std::vector<std::uint8_t> mask(static_cast<std::size_t>(columns) *
                                 static_cast<std::size_t>(rows));
  for (int v = 0; v < rows; ++v)
    for (int c = 0; c < columns; ++c)
      mask[static_cast<std::size_t>(v) * static_cast<std::size_t>(columns) +
           static_cast<std::size_t>(c)] = is_data_pixel(c, v) ? 1 : 0;
  return mask;
}

void ProbeGeometry::validate(const std::string& source) const {
  const auto finite = [&](double v, const char* field) {
    if (!std::isfinite(v)) field_error(source, field, "must be a finite number");
  };
  if (columns < 1 || columns > kMaxImageSide)
    field_error(source, "image_size[0]",
                "must be between 1 and 65535, got " + std::to_string(columns));
  if (rows < 1 || rows > kMaxImageSide)
    field_error(source, "image_size[1]",
                "must be between 1 and 65535, got " + std::to_string(rows));
  // Each frame is decoded at this size: a size whose frames could not be held is refused before
  // any frame is read (65535 x 65535 would take 64 GiB a frame).
  const long double frame_bytes = static_cast<long double>(columns) * rows * kFrameBytesPerPixel;
  if (frame_bytes > static_cast<long double>(grid::volume_budget_bytes()))
    field_error(source, "image_size",
                "is " + std::to_string(columns) + "x" + std::to_string(rows) + ": decoding one " +
                    "frame would take " +
                    std::to_string(static_cast<long long>(frame_bytes) >> 20) + " MiB (" +
                    std::to_string(kFrameBytesPerPixel) + " bytes a pixel), more than the " +
                    std::to_string(grid::volume_budget_bytes() >> 20) +
                    " MiB one volume may take (ECHO4D_VOLUME_BUDGET)");
  finite(column_spacing_mm, "pixel_spacing_mm[0]");
  finite(row_spacing_mm, "pixel_spacing_mm[1]");
  if (!(column_spacing_mm > 0.0))
    field_error(source, "pixel_spacing_mm[0]",
                "must be positive, got " + number_text(column_spacing_mm));
  if (!(row_spacing_mm > 0.0))
    field_error(source, "pixel_spacing_mm[1]",
                "must be positive, got " + number_text(row_spacing_mm));
  finite(axis_column, "axis_column");
  if (axis_column < 0.0 || axis_column > columns - 1)
    field_error(source, "axis_column",
                "puts the rotation axis outside the image: " + number_text(axis_column) +
                    " is not within the pixel columns [0, " + std::to_string(columns - 1) + "]");
  finite(apex_row, "apex_row");
  finite(sector.apex_column, "sector.apex[0]");
  finite(sector.apex_row, "sector.apex[1]");
  // A rotating probe sweeps its fan about the axis: a fan whose apex is off the axis column would
  // cover different radii on the two halves of each slice, so the sorted volume would be wrong.
  if (std::fabs(sector.apex_column - axis_column) > 1e-9 * std::max(1.0, std::fabs(axis_column)))
    field_error(
        source, "sector.apex[0]",
        "is " + number_text(sector.apex_column) + " but axis_column is " +
            number_text(axis_column) +
            ": the sector must be symmetric about the rotation axis (apex on the axis column)");
  finite(sector.half_angle_deg, "sector.half_angle_deg");
  if (!(sector.half_angle_deg > 0.0 && sector.half_angle_deg < 90.0))
    field_error(source, "sector.half_angle_deg",
                "must be in (0, 90) degrees, got " + number_text(sector.half_angle_deg));
  finite(sector.min_depth_mm, "sector.depth_range_mm[0]");
  finite(sector.max_depth_mm, "sector.depth_range_mm[1]");
  if (sector.min_depth_mm < 0.0)
    field_error(source, "sector.depth_range_mm[0]",
                "must not be negative, got " + number_text(sector.min_depth_mm));
  if (!(sector.max_depth_mm > sector.min_depth_mm))
    field_error(source, "sector.depth_range_mm",
                "must be [min, max] with max > min, got [" + number_text(sector.min_depth_mm) +
                    ", " + number_text(sector.max_depth_mm) + "]");
  if (acquisition) {
    if (acquisition->phases < 1)
      field_error(source, "acquisition.phases",
                  "must be at least 1, got " + std::to_string(acquisition->phases));
    if (acquisition->angles < 1)
      field_error(source, "acquisition.angles",
                  "must be at least 1, got " + std::to_string(acquisition->angles));
    finite(acquisition->interval_s, "acquisition.interval_s");
    if (!(acquisition->interval_s > 0.0))
      field_error(source, "acquisition.interval_s",
                  "must be positive, got " + number_text(acquisition->interval_s));
  }
}

ProbeGeometry read_probe_json(const std::filesystem::path& path,
                              const std::function<std::array<int, 2>()>& frame_size) {
  const std::string source = path.string();
  require_regular_file(path, "the probe geometry file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(source + ": cannot open probe geometry file");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const QByteArray bytes = QByteArray::fromStdString(text);
  QJsonParseError parse_error;
  const QJsonDocument doc = QJsonDocument::fromJson(bytes, &parse_error);
  if (parse_error.error != QJsonParseError::NoError)
    throw InputError(source + ":" + std::to_string(line_of_offset(bytes, parse_error.offset)) +
                     ": invalid JSON: " + parse_error.errorString().toStdString());
  if (!doc.isObject()) throw InputError(source + ": the top level must be a JSON object");
  const QJsonObject root = doc.object();
  const FieldReader read(source);

  // format and version: checked when given, else this format's (a hand-written file need not
  // say what it is).
  if (root.contains("format") && root.value("format").toString() != kFormatName)
    field_error(source, "format", std::string("must be \"") + kFormatName + "\"");
  if (root.contains("version")) {
    const int version = read.integer(root.value("version"), "version");
    if (version != kFormatVersion)
      field_error(source, "version",
                  "is " + std::to_string(version) + "; this echo4d reads version " +
                      std::to_string(kFormatVersion));
  }

  ProbeGeometry probe;
  const auto size = root.contains("image_size") || !frame_size
                        ? read.integer_pair(root, "", "image_size")
                        : frame_size();
  probe.columns = size[0];
  probe.rows = size[1];
  const auto spacing = read.pair(root, "", "pixel_spacing_mm");
  probe.column_spacing_mm = spacing[0];
  probe.row_spacing_mm = spacing[1];
  probe.axis_column = read.number(root, "", "axis_column");
  probe.apex_row = read.number(root, "", "apex_row");

  const QJsonObject sector = read.object(root, "", "sector");
  const auto apex = read.pair(sector, "sector.", "apex");
  probe.sector.apex_column = apex[0];
  probe.sector.apex_row = apex[1];
  probe.sector.half_angle_deg = read.number(sector, "sector.", "half_angle_deg");
  const auto depth = read.pair(sector, "sector.", "depth_range_mm");
  probe.sector.min_depth_mm = depth[0];
  probe.sector.max_depth_mm = depth[1];

  if (root.contains("acquisition")) {
    const QJsonObject acq = read.object(root, "", "acquisition");
    AcquisitionInfo info;
    info.phases = read.integer(read.member(acq, "acquisition.", "phases"), "acquisition.phases");
    info.angles = read.integer(read.member(acq, "acquisition.", "angles"), "acquisition.angles");
    info.interval_s = read.number(acq, "acquisition.", "interval_s");
    probe.acquisition = info;
  }
  probe.validate(source);
  return probe;
}

std::string probe_json_text(const ProbeGeometry& probe) {
  QJsonObject sector;
  sector["apex"] = json_pair(probe.sector.apex_column, probe.sector.apex_row);
  sector["half_angle_deg"] = probe.sector.half_angle_deg;
  sector["depth_range_mm"] = json_pair(probe.sector.min_depth_mm, probe.sector.max_depth_mm);

  QJsonObject root;
  root["format"] = kFormatName;
  root["version"] = kFormatVersion;
  root["image_size"] = QJsonArray{probe.columns, probe.rows};
  root["pixel_spacing_mm"] = json_pair(probe.column_spacing_mm, probe.row_spacing_mm);
  root["axis_column"] = probe.axis_column;
  root["apex_row"] = probe.apex_row;
  root["sector"] = sector;
  if (probe.acquisition) {
    QJsonObject acq;
    acq["phases"] = probe.acquisition->phases;
    acq["angles"] = probe.acquisition->angles;
    acq["interval_s"] = probe.acquisition->interval_s;
    root["acquisition"] = acq;
  }
  return QJsonDocument(root).toJson(QJsonDocument::Indented).toStdString();
}

void write_probe_json(const std::filesystem::path& path, const ProbeGeometry& probe) {
  probe.validate(path.string());
  write_text_atomically(path, probe_json_text(probe));
}

}  // namespace echo4d::acquisition
