// A method with its knobs, as a user writes it: "family[:key=value]...", e.g. "cylpc:step=0.25",
// "resample-pc:spacing=0.5:step=0.25", "splat:overlap=0.4:hierarchical=1". The knobs a method
// takes, their types, ranges and defaults are its schema (KnobSchema), registered once with the
// method (recon/methods/registry.h); parsing checks a spec against it with the messages the
// command line has always printed.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace echo4d::methods {

// What values a knob accepts.
enum class KnobRange {
  positive,        // a number > 0
  open_unit,       // in (0, 1)
  half_open_unit,  // in [0, 1)
  overlap,         // 0 to 0.95
  boolean,         // 0 or 1
};

struct KnobSchema {
  std::string name;
  KnobRange range = KnobRange::positive;
  // The value used when the spec leaves the knob out, in words ("the radial spacing",
  // "--pc-step"); the front end supplies the number (MethodDefaults).
  std::string default_text;
  std::string help;

  bool accepts(double value) const;
  // " (a number > 0)", " (0 or 1)", ...: appended to a bad value's message.
  std::string range_text() const;
};

struct MethodSpec {
  std::string family;  // the registered method's name ("resample" is read as "resample-cp")
  std::vector<std::pair<std::string, double>> knobs;  // as given, in order
  std::string text;                                   // as written

  bool has(const std::string& key) const;
  double knob(const std::string& key, double fallback) const;
  // The spec text with ':' → '_' and '=' → '-': the method's file name in a comparison.
  std::string file_stem() const;
};

// Splits `text` into family and key=value pairs and checks the values against `schema` (the
// family's knobs). Throws InputError naming the spec and the bad key or value.
MethodSpec parse_knobs(const std::string& text, const std::string& family,
                       const std::vector<KnobSchema>& schema);

}  // namespace echo4d::methods
