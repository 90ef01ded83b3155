// The options `echo4d demo` and `echo4d compare` share (image size, reference, methods,
// tolerance, camera, phases), parsed once for both.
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
// The per-phase, per-method table both commands print on stdout.
void print_comparison_table(const std::vector<app::PhaseOutcome>& outcomes);
// "all" or a comma-separated list of phase indices < count, duplicates dropped.
std::vector<int> parse_phase_list(const std::string& text, int count);

}  // namespace echo4d::cli
