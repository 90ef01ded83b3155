#include "render/util/error.h"

namespace echo4d::detail {

void check_failed(const char* file, int line, const char* expr, const std::string& detail) {
  std::ostringstream os;
  os << file << ":" << line << ": check failed: " << expr;
  if (!detail.empty()) os << " (" << detail << ")";
  throw InternalError(os.str());
}

}  // namespace echo4d::detail
