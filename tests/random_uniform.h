// A uniform double in [lo, hi) from one 32-bit draw: the tests' seeded random cases use it so
// that a printed seed replays the same case (std::uniform_real_distribution's draws are
// implementation-defined).
#pragma once

#include <random>

namespace echo4d::testing {

inline double uniform(std::mt19937& rng, double lo, double hi) {
  return lo + (hi - lo) * (static_cast<double>(rng()) / 4294967296.0);
}

}  // namespace echo4d::testing
