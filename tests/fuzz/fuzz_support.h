// Shared pieces of the fuzz targets (tests/fuzz/fuzz_*.cpp; docs/fuzzing.md).
//
// echo4d's loaders take paths, so each input is written to a file in this process's own scratch
// folder and the loader reads it from there, as `echo4d` would. The contract being fuzzed is the
// command line's: a bad input is refused with InputError (exit status 2, a message naming the
// file); anything else escaping (InternalError, std::bad_alloc, any other exception) is a defect,
// and so are crashes, sanitizer reports, hangs (libFuzzer's -timeout) and memory bombs
// (-rss_limit_mb), which libFuzzer reports by itself.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace echo4d::fuzz {

// This process's scratch folder (created on first use under $TMPDIR, removed at exit).
const std::filesystem::path& scratch_dir();

// Writes `size` bytes to scratch_dir()/name (replacing it) and returns the path.
std::filesystem::path write_input(const std::string& name, const std::uint8_t* data,
                                  std::size_t size);

// Runs `body`; returns normally if it succeeds or throws InputError. Any other exception is
// printed with `target` and the process aborts, so libFuzzer (or the replay driver) records the
// input as a crash.
template <class Body>
void refusals_only(std::string_view target, Body&& body);

// A small valid study, made once per process in scratch_dir() by the real pipeline (`echo4d
// phantom --size 32 --angles 6 --phases 2`, then `echo4d sort`): the valid partner files of the
// NRRD and study targets. tests/data/fuzz/ seeds come from the same study (make_seeds.cpp).
const std::filesystem::path& valid_study();

// Small valid volumes for `echo4d ray`, written once per process in scratch_dir(): volume.vti
// (6 x 5 x 4 samples, anisotropic spacing, a transparent corner and one dense cell) and
// cyl.nrrd + cyl_coverage.nrrd (absorption and emission on a 5 x 4 x 6 cylindrical grid with a
// sector of not-data samples).
struct RayVolumes {
  std::filesystem::path rectilinear;
  std::filesystem::path cylindrical;
};
const RayVolumes& ray_volumes();

// Stdout is where `echo4d ray` and `integrate` print their answers: the command targets send it
// to /dev/null so a fuzzing run's terminal shows libFuzzer's own lines only
// (ECHO4D_FUZZ_SHOW_OUTPUT=1 keeps it, to look at the answers).
void silence_stdout();

[[noreturn]] void report_unexpected(std::string_view target, const char* what);

}  // namespace echo4d::fuzz

#include "render/util/error.h"

template <class Body>
void echo4d::fuzz::refusals_only(std::string_view target, Body&& body) {
  try {
    body();
  } catch (const InputError&) {
    // The expected answer to a bad input.
  } catch (const std::exception& e) {
    report_unexpected(target, e.what());
  } catch (...) {
    report_unexpected(target, "an exception that is not a std::exception");
  }
}
