// The shared shape of every `echo4d SUBCOMMAND`: options parsed by Qt's QCommandLineParser,
// `--help` on each, and typed accessors that turn a bad value into an InputError naming the
// option (exit status 2) instead of a crash or a silent default.
#pragma once

#include <QCommandLineParser>
#include <QStringList>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "render/clip_region.h"
#include "render/util/error.h"

namespace echo4d::cli {

// A command-line mistake: the message is printed with a pointer to --help; exit status 2.
class UsageError : public InputError {
 public:
  using InputError::InputError;
};

class CommandLine {
 public:
  // `name` is the subcommand ("integrate"); `summary` the one-line description shown in help.
  // `program` names the executable in messages ("echo4d integrate --help"); a program of its
  // own (echo4d-workstation) passes its name and an empty subcommand.
  CommandLine(std::string name, std::string summary, std::string program = "echo4d");

  // Accepts up to `max_count` positional arguments (none by default), described in --help.
  void positional(const std::string& name, const std::string& description, int max_count = 1);
  std::vector<std::string> positional_arguments() const;

  // Adds `--name VALUE` (value_name non-empty) or a flag `--name` (value_name empty).
  void option(const std::string& name, const std::string& description,
              const std::string& value_name = "", const std::string& default_value = "");

  // Parses args (args[0] is the program/subcommand name). Returns false when --help was asked
  // for (the help text has been printed to stdout; the caller returns 0). Throws UsageError for
  // unknown options, missing values and positional arguments.
  bool parse(const QStringList& args);

  bool has(const std::string& name) const;          // flag given, or option given explicitly
  std::string text(const std::string& name) const;  // value (or its default)
  std::string required_text(const std::string& name) const;  // throws if absent
  double number(const std::string& name) const;              // finite double
  long integer(const std::string& name) const;
  std::vector<double> numbers(const std::string& name) const;  // "a,b,c"
  std::array<double, 3> vec3(const std::string& name) const;   // "x,y,z"
  std::array<int, 2> size2(const std::string& name) const;     // "WxH"
  // Value must be one of `choices`.
  std::string choice(const std::string& name, const std::vector<std::string>& choices) const;

  // The cut-away options --crop xmin,xmax,ymin,ymax,zmin,zmax and --clip nx,ny,nz,d
  // (render/clip_region.h), and their value: UsageError naming the flag for a wrong count,
  // a non-finite number, a min above its max, a zero normal or a component beyond ±1e100.
  void clip_options();
  render::ClipRegion clip_region() const;

  const std::string& name() const { return name_; }
  // What --help prints: "Usage: echo4d NAME [options] ..." and the options.
  std::string help_text() const;

 private:
  [[noreturn]] void fail(const std::string& message) const;
  std::string name_;
  std::string summary_;
  std::string program_;
  int max_positional_ = 0;
  QCommandLineParser parser_;
};

// Parsing helpers for values that also appear in files (JSON, CSV).
double parse_double(const std::string& text, const std::string& what);
long parse_integer(const std::string& text, const std::string& what);

}  // namespace echo4d::cli
