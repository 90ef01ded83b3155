#include "recon/grid/limits.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include "render/util/error.h"

namespace echo4d::grid {

std::size_t volume_budget_bytes() {
  if (const char* text = std::getenv("ECHO4D_VOLUME_BUDGET")) {
    char* end = nullptr;
    const double value = std::strtod(text, &end);
    double scale = 1;
    if (end && (*end == 'K' || *end == 'k'))
      scale = 1024.0, ++end;
    else if (end && (*end == 'M' || *end == 'm'))
      scale = 1024.0 * 1024, ++end;
    else if (end && (*end == 'G' || *end == 'g'))
      scale = 1024.0 * 1024 * 1024, ++end;
    if (end == text || *end != '\0' || !(value > 0) || !(value * scale < 1e19))
      throw InputError(std::string("ECHO4D_VOLUME_BUDGET='") + text +
                       "' is not a positive number of bytes (e.g. 4G, 512M)");
    return static_cast<std::size_t>(value * scale);
  }
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page <= 0) return std::size_t(8) << 30;  // unknown: 8 GiB
  return static_cast<std::size_t>(pages) / 2 * static_cast<std::size_t>(page);
}

void check_volume_size(const std::string& what, std::size_t a, std::size_t b, std::size_t c,
                       std::size_t fields, std::size_t bytes_each) {
  // In long double: exact enough to compare with the budget, and no factor can overflow it.
  const long double bytes = static_cast<long double>(a) * b * c * fields * bytes_each;
  const std::size_t budget = volume_budget_bytes();
  if (bytes > static_cast<long double>(budget)) {
    char size[32];
    std::snprintf(size, sizeof size, "%.3g", static_cast<double>(bytes) / (1 << 20));
    throw InputError(what + ": the volume would take " + size + " MiB, more than the " +
                     std::to_string(budget >> 20) +
                     " MiB one volume may take (ECHO4D_VOLUME_BUDGET; default half the "
                     "physical memory)");
  }
}

}  // namespace echo4d::grid
