// echo4d-workstation's command line: what to open and how to set the window up, plus the
// automation modes (a screenshot once every panel is final, the panels' images as one labelled
// PNG, the benchmarks). Parsed with the command line's CommandLine, so a bad flag gets the same
// kind of message and exit status 2 as any `echo4d` subcommand, before any window opens.
#pragma once

#include <QStringList>
#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "app/workstation/core/error_view.h"
#include "recon/mapping/echo_mapping.h"
#include "render/clip_region.h"

namespace echo4d::workstation {

struct WorkstationOptions {
  std::filesystem::path path;        // study folder, raw acquisition, .nrrd or .vti
  std::vector<std::string> methods;  // one spec per panel
  std::optional<int> phase;
  std::optional<std::array<int, 2>> size;
  std::string camera;
  std::optional<std::string> layout;
  std::optional<recon::EchoMapping> mapping;
  bool mip = false;
  render::ClipRegion clip;  // --crop, --clip: the cut-away the window opens with
  // --error-view PANEL[:width|difference],...: panels (0-based here) opening in an error view;
  // no kind: the width for a certified method, else the difference to the reference.
  std::vector<std::pair<int, std::optional<PanelView>>> error_views;
  std::optional<int> reference;  // --reference PANEL (0-based here)
  std::optional<std::filesystem::path> screenshot;
  std::optional<std::filesystem::path> export_layout;
  // playback, orbit, cycle (ui/benchmark.h); sets --size and --methods defaults of its own.
  std::optional<std::string> benchmark;
  bool use_settings = true;
  double timeout_s = 600;  // automation modes: give up (exit 1) after this long
};

// The bundled sample study (sample_data/study of the source tree, or beside the executable).
std::filesystem::path sample_study_path();

// Returns nothing when --help was printed. Throws cli::UsageError (exit 2) for a bad flag.
std::optional<WorkstationOptions> parse_workstation_options(const QStringList& args);

// Checks the method specs against the opened study's grid and mode (UsageError naming the spec).
void check_methods(const WorkstationOptions& options, bool rectilinear);

}  // namespace echo4d::workstation
