// The options `echo4d demo` and `echo4d compare` share (image size, reference, methods,
// tolerance, camera, phases), parsed once for both; the view options among them (mode, cut-away,
// mapping, camera) are also `echo4d movie`'s.
#pragma once

#include <string>
#include <vector>

#include "app/cli/command_line.h"
#include "app/pipeline/compare.h"

namespace echo4d::cli {

// Adds --size, --rel-tol, --reference, --methods, --camera, --phases with these defaults.
void add_comparison_options(CommandLine& cl, const std::string& default_size,
                            const std::string& default_phases);
// Reads them back (throws UsageError for bad values).
app::CompareOptions comparison_options(const CommandLine& cl);

// The view options of every study renderer (add_comparison_options adds them too): --mode,
// --crop, --clip, --cut-away, --pc-step, --preset, --mapping, --camera.
void add_view_options(CommandLine& cl);
// Reads them into `options` (mode, camera, pc_step, clip, cut_away, mapping; UsageError).
void read_view_options(const CommandLine& cl, app::CompareOptions& options);
// A method spec (app::parse_comparison_method), a bad one a UsageError pointing to --help.
app::ComparisonMethod method_spec(const CommandLine& cl, const std::string& text);
// A comma-separated --methods list, each spec checked and of `mode` ("composite" or "mip").
std::vector<std::string> method_list(const CommandLine& cl, const std::string& list,
                                     const std::string& mode);
// Throws (InputError naming the method) if a cut-away is active and a method of `specs` does not
// honour it, so nothing is rendered for a cut the picture would not show.
void check_cut_away(const CommandLine& cl, const app::CompareOptions& options,
                    const std::vector<std::string>& specs);
// The per-phase, per-method table both commands print on stdout.
void print_comparison_table(const std::vector<app::PhaseOutcome>& outcomes);
// "all" or a comma-separated list of phase indices < count, duplicates dropped.
std::vector<int> parse_phase_list(const std::string& text, int count);

}  // namespace echo4d::cli
