#include "app/cli/command_line.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace echo4d::cli {

CommandLine::CommandLine(std::string name, std::string summary, std::string program)
    : name_(std::move(name)), summary_(std::move(summary)), program_(std::move(program)) {
  const std::string command = name_.empty() ? program_ : program_ + " " + name_;
  parser_.setApplicationDescription(QString::fromStdString(command + ": " + summary_));
  parser_.setSingleDashWordOptionMode(QCommandLineParser::ParseAsLongOptions);
  parser_.addHelpOption();
}

void CommandLine::option(const std::string& name, const std::string& description,
                         const std::string& value_name, const std::string& default_value) {
  QCommandLineOption opt(QString::fromStdString(name), QString::fromStdString(description),
                         QString::fromStdString(value_name), QString::fromStdString(default_value));
  parser_.addOption(opt);
}

bool CommandLine::parse(const QStringList& args) {
  if (!parser_.parse(args)) fail(parser_.errorText().toStdString());
  if (parser_.isSet("help")) {
    std::fputs(help_text().c_str(), stdout);
    return false;
  }
  const QStringList positional = parser_.positionalArguments();
  if (positional.size() > max_positional_)
    fail("unexpected argument '" + positional.at(max_positional_).toStdString() + "'");
  return true;
}

std::string CommandLine::help_text() const {
  // Qt names the program from QCoreApplication's arguments, or "<executable_name>" when there is
  // none (the command-line tools create none): the usage line names the command instead.
  std::string help = parser_.helpText().toStdString();
  const std::string usage = "Usage: ";
  if (help.rfind(usage, 0) == 0) {
    const std::size_t end = help.find_first_of(" \n", usage.size());
    const std::string command = name_.empty() ? program_ : program_ + " " + name_;
    help.replace(usage.size(), end - usage.size(), command);
  }
  return help;
}

void CommandLine::positional(const std::string& name, const std::string& description,
                             int max_count) {
  parser_.addPositionalArgument(QString::fromStdString(name), QString::fromStdString(description),
                                QString::fromStdString("[" + name + "]"));
  max_positional_ = max_count;
}

std::vector<std::string> CommandLine::positional_arguments() const {
  std::vector<std::string> out;
  for (const QString& a : parser_.positionalArguments()) out.push_back(a.toStdString());
  return out;
}

bool CommandLine::has(const std::string& name) const {
  return parser_.isSet(QString::fromStdString(name));
}

std::string CommandLine::text(const std::string& name) const {
  return parser_.value(QString::fromStdString(name)).toStdString();
}

std::string CommandLine::required_text(const std::string& name) const {
  std::string v = text(name);
  if (v.empty()) fail("missing required option --" + name);
  return v;
}

void CommandLine::fail(const std::string& message) const {
  const std::string command = name_.empty() ? program_ : program_ + " " + name_;
  throw UsageError(message + "\n(see '" + command + " --help')");
}

double parse_double(const std::string& text, const std::string& what) {
  double v = 0;
  const char* begin = text.data();
  const char* end = begin + text.size();
  while (begin < end && *begin == ' ') ++begin;
  if (begin < end && *begin == '+') ++begin;
  auto [ptr, ec] = std::from_chars(begin, end, v);
  if (ec != std::errc() || ptr != end || !std::isfinite(v))
    throw InputError(what + ": '" + text + "' is not a finite number");
  return v;
}

long parse_integer(const std::string& text, const std::string& what) {
  long v = 0;
  const char* begin = text.data();
  const char* end = begin + text.size();
  auto [ptr, ec] = std::from_chars(begin, end, v);
  if (ec != std::errc() || ptr != end)
    throw InputError(what + ": '" + text + "' is not an integer");
  return v;
}

double CommandLine::number(const std::string& name) const {
  try {
    return parse_double(required_text(name), "--" + name);
  } catch (const UsageError&) {
    throw;
  } catch (const InputError& e) {
    fail(e.what());
  }
}

long CommandLine::integer(const std::string& name) const {
  try {
    return parse_integer(required_text(name), "--" + name);
  } catch (const UsageError&) {
    throw;
  } catch (const InputError& e) {
    fail(e.what());
  }
}

std::vector<double> CommandLine::numbers(const std::string& name) const {
  std::vector<double> out;
  std::stringstream ss(required_text(name));
  std::string item;
  try {
    while (std::getline(ss, item, ',')) out.push_back(parse_double(item, "--" + name));
  } catch (const InputError& e) {
    fail(e.what());
  }
  return out;
}

std::array<double, 3> CommandLine::vec3(const std::string& name) const {
  std::vector<double> v = numbers(name);
  if (v.size() != 3) fail("--" + name + " needs three comma-separated numbers x,y,z");
  return {v[0], v[1], v[2]};
}

namespace {
std::string item_text(double x) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", x);
  return text;
}
}  // namespace

void CommandLine::clip_options() {
  option("crop",
         "cut-away: integrate only inside this axis-aligned box of the volume's world frame "
         "(mm; closed, min <= max per axis). Every method",
         "xmin,xmax,ymin,ymax,zmin,zmax");
  option("clip",
         "cut-away: keep only the half-space n.x <= d (world frame, mm; n non-zero, need not be "
         "unit). With --crop, their intersection. Certified methods stay certified for the "
         "clipped model. Every method",
         "nx,ny,nz,d");
}

render::ClipRegion CommandLine::clip_region() const {
  render::ClipRegion region;
  constexpr double kLargest = 1e100;
  if (has("crop")) {
    const std::vector<double> v = numbers("crop");
    if (v.size() != 6)
      fail("--crop needs six comma-separated numbers xmin,xmax,ymin,ymax,zmin,zmax");
    Eigen::Vector3d lo, hi;
    const char* axes = "xyz";
    for (int a = 0; a < 3; ++a) {
      lo[a] = v[2 * a];
      hi[a] = v[2 * a + 1];
      if (std::fabs(lo[a]) > kLargest || std::fabs(hi[a]) > kLargest)
        fail("--crop: coordinates must be within +-1e100");
      if (lo[a] > hi[a])
        fail(std::string("--crop: ") + axes[a] + "min " + item_text(lo[a]) + " is above " +
             axes[a] + "max " + item_text(hi[a]));
    }
    region.crop = Eigen::AlignedBox3d(lo, hi);
  }
  if (has("clip")) {
    const std::vector<double> v = numbers("clip");
    if (v.size() != 4) fail("--clip needs four comma-separated numbers nx,ny,nz,d");
    const Eigen::Vector3d normal(v[0], v[1], v[2]);
    if (normal.cwiseAbs().maxCoeff() > kLargest || std::fabs(v[3]) > kLargest)
      fail("--clip: the normal's components and d must be within +-1e100");
    if (normal == Eigen::Vector3d::Zero()) fail("--clip: the normal nx,ny,nz must not be zero");
    region.plane = render::ClipPlane{normal, v[3]};
  }
  return region;
}

std::array<int, 2> CommandLine::size2(const std::string& name) const {
  const std::string v = required_text(name);
  const auto x = v.find('x');
  if (x == std::string::npos) fail("--" + name + " must look like WIDTHxHEIGHT, e.g. 512x512");
  long w = 0, h = 0;
  try {
    w = parse_integer(v.substr(0, x), "--" + name + " width");
    h = parse_integer(v.substr(x + 1), "--" + name + " height");
  } catch (const InputError& e) {
    fail(e.what());
  }
  if (w < 1 || h < 1 || w > 16384 || h > 16384)
    fail("--" + name + " " + v + ": width and height must be between 1 and 16384");
  return {static_cast<int>(w), static_cast<int>(h)};
}

std::string CommandLine::choice(const std::string& name,
                                const std::vector<std::string>& choices) const {
  const std::string v = required_text(name);
  std::string list;
  for (const auto& c : choices) {
    if (c == v) return v;
    list += (list.empty() ? "" : "|") + c;
  }
  fail("--" + name + " '" + v + "' is not one of " + list);
}

}  // namespace echo4d::cli
