// Amended intervals [lower, estimate, upper] (thesis §5.2): the interval part follows outward-
// rounded interval arithmetic and is a certified enclosure; the estimate follows plain scalar
// arithmetic and is the best single guess.
#pragma once

namespace echo4d::render {

struct Amended {
  double lower = 0;
  double estimate = 0;
  double upper = 0;
  double width() const { return upper - lower; }
};

}  // namespace echo4d::render
