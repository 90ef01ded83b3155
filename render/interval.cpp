#include "render/interval.h"

#include <cstdio>
#include <ostream>

namespace echo4d::render {

std::string Interval::to_string() const {
  char buf[64];
  std::snprintf(buf, sizeof buf, "[%.17g, %.17g]", lo_, hi_);
  return buf;
}

std::ostream& operator<<(std::ostream& os, Interval a) {
  return os << a.to_string();
}

}  // namespace echo4d::render
