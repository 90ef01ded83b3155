// Outputs that never exist half-written: write to a temporary name beside the target, then
// rename (atomic on one filesystem). If the writer throws, the temporary is removed and any
// existing target is left exactly as it was.
//
// Temporary names are `.<stem>.tmp<pid>-<n>-<random><ext>` beside the target: unique per call
// (a name is never reused, even by a process that got a dead one's PID), and a temporary whose
// process is gone (a run killed by a signal) is removed by the next write of the same target.
#pragma once

#include <filesystem>
#include <functional>
#include <span>
#include <string>

namespace echo4d {

// Calls write(tmp_path) and renames tmp_path to path on success. The writer may create the file
// any way it likes (OpenCV, OpenEXR, VTK writers all take a path).
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(const std::filesystem::path& tmp)>& write);

// Writes text (or bytes) to path atomically.
void write_text_atomically(const std::filesystem::path& path, const std::string& contents);

// Builds a directory under a temporary name and renames it into place. An existing directory at
// `path` is replaced only after the new one is complete: it is first renamed to
// previous_output_name(path) (a visible name beside it), the new one renamed into place, and the
// previous one removed; if the second rename fails the previous one is renamed back. A run that
// died between the two renames leaves the previous output under that visible name, and the next
// call restores it before anything else (or removes it, if the new output made it to `path`).
void write_directory_atomically(const std::filesystem::path& path,
                                const std::function<void(const std::filesystem::path& tmp)>& fill);

// Where write_directory_atomically keeps the previous output during the swap:
// "<name>.echo4d-previous".
std::filesystem::path previous_output_name(const std::filesystem::path& path);

// Throws InputError unless the output folder `out` and every input are apart: no input may be
// `out` or lie inside it (replacing `out` would delete it), and `out` may not lie inside an
// input folder (writing there would modify an input). Paths are compared after resolving "..",
// symbolic links and the working directory. `option` names the flag in the message ("--out").
void check_output_apart(const std::filesystem::path& out,
                        std::span<const std::filesystem::path> inputs,
                        const std::string& option = "--out");

// Whether `inner` is `outer` or lies inside it (after resolving symlinks and "..").
bool is_same_or_inside(const std::filesystem::path& inner, const std::filesystem::path& outer);

// A temporary name in the same directory as `path` (so rename stays on one filesystem).
std::filesystem::path temporary_sibling(const std::filesystem::path& path);

// Removes the temporaries of `path` (files or folders named as temporary_sibling names them)
// whose process no longer runs. Returns how many were removed.
int remove_stale_temporaries(const std::filesystem::path& path);

// For programs (echo4d's main, not libraries): on SIGINT, SIGTERM or SIGHUP, removes every
// temporary file or folder this process is filling (write_file_atomically,
// write_directory_atomically), then ends the process with the signal's default action (so the
// exit status still says which signal). A SIGKILL cannot be caught: its leftovers are removed by
// the next write of the same target (remove_stale_temporaries).
void remove_temporaries_on_signal();

namespace fault_injection {
// For tests: called before each rename of write_directory_atomically with its
// step (1: the previous output aside, 2: the new one into place); throwing from it simulates
// that rename failing. Empty: no faults (the default).
void set_rename_fault(std::function<void(int step)> fault);
}  // namespace fault_injection

}  // namespace echo4d
