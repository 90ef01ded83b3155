// Amended intervals [lower, estimate, upper] (thesis §5.2): the interval part follows outward-
// rounded interval arithmetic and is a certified enclosure; the estimate follows plain scalar
// arithmetic and is the best single guess.
#pragma once

#include <algorithm>

namespace echo4d::render {

struct Amended {
  double lower = 0;
  double estimate = 0;
  double upper = 0;
  double width() const { return upper - lower; }
};

// Intersection of two enclosures of the same value (both certified); the estimate from `best`.
inline Amended intersect(const Amended& best, const Amended& other) {
  Amended a = best;
  a.lower = std::max(a.lower, other.lower);
  a.upper = std::min(a.upper, other.upper);
  if (a.lower > a.upper) a = best;  // cannot happen for sound enclosures; keep `best`
  a.estimate = std::clamp(a.estimate, a.lower, a.upper);
  return a;
}

}  // namespace echo4d::render
