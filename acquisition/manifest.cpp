#include "acquisition/manifest.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <map>

#include "render/util/error.h"

namespace echo4d::acquisition {
namespace fs = std::filesystem;

namespace {

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  const auto e = s.find_last_not_of(" \t");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

std::string joined(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& s : items) out += (out.empty() ? "" : ", ") + s;
  return out;
}

}  // namespace

std::vector<std::string> split_csv_line(const std::string& line, const std::string& where) {
  std::vector<std::string> fields;
  std::string field;
  std::size_t i = 0;
  const std::size_t n = line.size();
  while (true) {
    field.clear();
    while (i < n && (line[i] == ' ' || line[i] == '\t')) ++i;
    if (i < n && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < n) {
        if (line[i] == '"') {
          if (i + 1 < n && line[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          closed = true;
          ++i;
          break;
        }
        field += line[i++];
      }
      if (!closed) throw InputError(where + ": unterminated double quote");
      while (i < n && (line[i] == ' ' || line[i] == '\t')) ++i;
      if (i < n && line[i] != ',')
        throw InputError(where + ": text after a closing double quote (field " +
                         std::to_string(fields.size() + 1) + ")");
    } else {
      while (i < n && line[i] != ',') field += line[i++];
      field = trim(field);
    }
    fields.push_back(field);
    if (i >= n) break;
    ++i;  // the comma
  }
  return fields;
}

double parse_csv_number(const std::string& text, const std::string& where,
                        const std::string& what) {
  double v = 0;
  const char* b = text.data();
  const char* e = b + text.size();
  if (b < e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, v);
  if (text.empty() || ec != std::errc() || p != e || !std::isfinite(v))
    throw InputError(where + ": " + what + " '" + text + "' is not a finite number");
  return v;
}

long parse_csv_integer(const std::string& text, const std::string& where, const std::string& what) {
  long v = 0;
  const char* b = text.data();
  const char* e = b + text.size();
  if (b < e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, v);
  if (text.empty() || ec != std::errc() || p != e)
    throw InputError(where + ": " + what + " '" + text + "' is not an integer");
  return v;
}

Manifest read_manifest(const fs::path& path, PhaseColumn need) {
  require_regular_file(path, "the manifest");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string() + ": cannot open the manifest");
  Manifest m;
  m.path = path;
  const fs::path base = path.parent_path();

  std::string line;
  int number = 0;
  auto next_line = [&]() -> bool {
    if (!std::getline(in, line)) return false;
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    // A UTF-8 byte-order mark, as spreadsheet programs write it.
    if (number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    return true;
  };
  auto where = [&]() { return path.string() + " line " + std::to_string(number); };

  if (!next_line()) throw InputError(path.string() + ": empty manifest (no header row)");
  m.columns = split_csv_line(line, where());
  std::map<std::string, int> col;
  for (std::size_t c = 0; c < m.columns.size(); ++c) {
    const std::string& name = m.columns[c];
    if (name.empty())
      throw InputError(where() + ": column " + std::to_string(c + 1) + " has no name");
    if (!col.emplace(name, static_cast<int>(c)).second)
      throw InputError(where() + ": column '" + name + "' appears twice");
  }
  const std::string need_name = need == PhaseColumn::phase ? "phase" : "time_s";
  for (const std::string& required : {std::string("file"), std::string("angle_deg"), need_name}) {
    if (col.count(required)) continue;
    std::string hint;
    if (required == "phase" && col.count("time_s"))
      hint = "; it has time_s: give --ekg, --phases and --interval-s to gate the times";
    if (required == "time_s") hint = "; --ekg gates frame times, so the manifest needs time_s";
    throw InputError(where() + ": missing column '" + required +
                     "' (the header has: " + joined(m.columns) + ")" + hint);
  }
  static const char* kKnown[] = {"file", "frame", "angle_deg", "phase", "time_s"};
  for (const auto& name : m.columns) {
    bool known = false;
    for (const char* k : kKnown) known = known || name == k;
    if (!known) m.extra_columns.push_back(name);
  }
  auto index_of = [&](const char* name) { return col.count(name) ? col.at(name) : -1; };
  const int c_file = index_of("file"), c_frame = index_of("frame"), c_angle = index_of("angle_deg"),
            c_phase = index_of("phase"), c_time = index_of("time_s");

  while (next_line()) {
    if (trim(line).empty()) continue;
    const std::string at = where();
    const std::vector<std::string> f = split_csv_line(line, at);
    if (f.size() != m.columns.size())
      throw InputError(at + ": " + std::to_string(f.size()) + " fields, but the header has " +
                       std::to_string(m.columns.size()) + " columns");
    ManifestRow row;
    row.line = number;
    row.file = f[c_file];
    if (row.file.empty()) throw InputError(at + ": the 'file' field is empty");
    row.path = fs::path(row.file).is_absolute() ? fs::path(row.file) : base / row.file;
    if (c_frame >= 0 && !f[c_frame].empty()) {
      const long frame = parse_csv_integer(f[c_frame], at, "frame");
      if (frame < 0) throw InputError(at + ": frame " + f[c_frame] + " is negative");
      if (frame > 100000000) throw InputError(at + ": frame " + f[c_frame] + " is out of range");
      row.frame = static_cast<int>(frame);
    }
    row.angle_deg = parse_csv_number(f[c_angle], at, "angle_deg");
    if (c_phase >= 0 && !f[c_phase].empty()) {
      const long phase = parse_csv_integer(f[c_phase], at, "phase");
      if (phase < 0) throw InputError(at + ": phase " + f[c_phase] + " is negative");
      if (phase > 100000) throw InputError(at + ": phase " + f[c_phase] + " is out of range");
      row.phase = static_cast<int>(phase);
    } else if (need == PhaseColumn::phase) {
      throw InputError(at + ": the 'phase' field is empty");
    }
    if (c_time >= 0 && !f[c_time].empty()) {
      row.time_s = parse_csv_number(f[c_time], at, "time_s");
    } else if (need == PhaseColumn::time_s) {
      throw InputError(at + ": the 'time_s' field is empty");
    }
    for (const auto& name : m.extra_columns) row.extra.emplace_back(name, f[col.at(name)]);
    m.rows.push_back(std::move(row));
  }
  if (m.rows.empty()) throw InputError(path.string() + ": the manifest lists no frames");
  return m;
}

}  // namespace echo4d::acquisition
