// Outputs that never exist half-written: write to a temporary name beside the target, then
// rename (atomic on one filesystem). If the writer throws, the temporary is removed and any
// existing target is left exactly as it was.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace echo4d {

// Calls write(tmp_path) and renames tmp_path to path on success. The writer may create the file
// any way it likes (OpenCV, OpenEXR, VTK writers all take a path).
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(const std::filesystem::path& tmp)>& write);

// Writes text (or bytes) to path atomically.
void write_text_atomically(const std::filesystem::path& path, const std::string& contents);

// Builds a directory under a temporary name and renames it into place. An existing directory at
// `path` is replaced only after the new one is complete (it is moved aside, then removed).
void write_directory_atomically(const std::filesystem::path& path,
                                const std::function<void(const std::filesystem::path& tmp)>& fill);

// A temporary name in the same directory as `path` (so rename stays on one filesystem).
std::filesystem::path temporary_sibling(const std::filesystem::path& path);

}  // namespace echo4d
