#include "recon/methods/method_spec.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <sstream>

#include "render/util/error.h"

namespace echo4d::methods {

bool KnobSchema::accepts(double v) const {
  if (!std::isfinite(v)) return false;
  switch (range) {
    case KnobRange::positive:
      return v > 0;
    case KnobRange::open_unit:
      return v > 0 && v < 1;
    case KnobRange::half_open_unit:
      return v >= 0 && v < 1;
    case KnobRange::overlap:
      return v >= 0 && v <= 0.95;
    case KnobRange::boolean:
      return v == 0 || v == 1;
  }
  return false;
}

std::string KnobSchema::range_text() const {
  switch (range) {
    case KnobRange::positive:
      return " (a number > 0)";
    case KnobRange::open_unit:
      return " (in (0, 1))";
    case KnobRange::half_open_unit:
      return " (in [0, 1))";
    case KnobRange::overlap:
      return " (0 to 0.95)";
    case KnobRange::boolean:
      return " (0 or 1)";
  }
  return "";
}

bool MethodSpec::has(const std::string& key) const {
  return std::any_of(knobs.begin(), knobs.end(), [&](const auto& kv) { return kv.first == key; });
}

double MethodSpec::knob(const std::string& key, double fallback) const {
  for (const auto& [k, v] : knobs)
    if (k == key) return v;
  return fallback;
}

std::string MethodSpec::file_stem() const {
  std::string stem = text;
  for (char& c : stem) {
    if (c == ':') c = '_';
    if (c == '=') c = '-';
  }
  return stem;
}

MethodSpec parse_knobs(const std::string& text, const std::string& family,
                       const std::vector<KnobSchema>& schema) {
  MethodSpec spec;
  spec.text = text;
  spec.family = family;
  std::stringstream parts(text);
  std::string skip;
  std::getline(parts, skip, ':');  // the family as written
  for (std::string pair; std::getline(parts, pair, ':');) {
    const std::size_t eq = pair.find('=');
    const std::string key = pair.substr(0, eq);
    const auto knob = std::find_if(schema.begin(), schema.end(),
                                   [&](const KnobSchema& k) { return k.name == key; });
    if (eq == std::string::npos || knob == schema.end()) {
      std::string list;
      for (const KnobSchema& k : schema) list += (list.empty() ? "" : ", ") + k.name + "=VALUE";
      throw InputError("method '" + text + "': '" + pair + "' is not a knob of " + family +
                       (schema.empty() ? " (it takes none)" : " (it takes " + list + ")"));
    }
    const std::string value = pair.substr(eq + 1);
    char* end = nullptr;
    const double v = std::strtod(value.c_str(), &end);
    const bool ok = !value.empty() && end == value.c_str() + value.size() && knob->accepts(v);
    if (!ok)
      throw InputError("method '" + text + "': bad value '" + value + "' for " + key +
                       knob->range_text());
    spec.knobs.emplace_back(key, v);
  }
  return spec;
}

}  // namespace echo4d::methods
