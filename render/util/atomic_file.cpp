#include "render/util/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <fstream>
#include <system_error>

#include "render/util/error.h"

namespace echo4d {
namespace fs = std::filesystem;

fs::path temporary_sibling(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  fs::path parent = path.parent_path();
  if (parent.empty()) parent = ".";
  // Keep the extension last: several writers (OpenCV, OpenEXR) pick the format from it.
  // Built with appends: GCC 12 reports a false -Wrestrict for chained operator+ here.
  std::string name = ".";
  name += path.stem().string();
  name += ".tmp";
  name += std::to_string(::getpid());
  name += "-";
  name += std::to_string(counter++);
  name += path.extension().string();
  return parent / name;
}

void write_file_atomically(const fs::path& path,
                           const std::function<void(const fs::path& tmp)>& write) {
  const fs::path tmp = temporary_sibling(path);
  try {
    write(tmp);
    if (!fs::exists(tmp)) throw InternalError("writer produced no file for " + path.string());
    fs::rename(tmp, path);
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void write_text_atomically(const fs::path& path, const std::string& contents) {
  write_file_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string() + ": cannot open for writing");
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.close();
    if (!out) throw InputError(path.string() + ": write failed (disk full?)");
  });
}

void write_directory_atomically(const fs::path& path,
                                const std::function<void(const fs::path& tmp)>& fill) {
  const fs::path tmp = temporary_sibling(path);
  std::error_code ignored;
  try {
    fs::create_directories(tmp);
    fill(tmp);
    if (fs::exists(path)) {
      // Move the old directory aside first so that at every instant either the old or the new
      // complete directory sits at `path`... except for the instant between the two renames,
      // which cannot be avoided portably; the old one is deleted only after the swap.
      const fs::path old = temporary_sibling(path);
      fs::rename(path, old);
      fs::rename(tmp, path);
      fs::remove_all(old, ignored);
    } else {
      fs::rename(tmp, path);
    }
  } catch (...) {
    fs::remove_all(tmp, ignored);
    throw;
  }
}

}  // namespace echo4d
