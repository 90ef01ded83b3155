#include "render/util/error.h"

namespace echo4d {

std::string not_regular_file_problem(const std::filesystem::path& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status s = fs::status(path, ec);  // follows symbolic links
  if (ec || !fs::exists(s) || fs::is_regular_file(s)) return "";
  if (fs::is_directory(s)) return "is a folder, not a file";
  if (fs::is_fifo(s)) return "is a FIFO (named pipe), not a regular file";
  return "is not a regular file (a socket or device?)";
}

void require_regular_file(const std::filesystem::path& path, const std::string& what) {
  const std::string problem = not_regular_file_problem(path);
  if (!problem.empty()) throw InputError(path.string() + ": " + what + " " + problem);
}

}  // namespace echo4d

namespace echo4d::detail {

void check_failed(const char* file, int line, const char* expr, const std::string& detail) {
  std::ostringstream os;
  os << file << ":" << line << ": check failed: " << expr;
  if (!detail.empty()) os << " (" << detail << ")";
  throw InternalError(os.str());
}

}  // namespace echo4d::detail
