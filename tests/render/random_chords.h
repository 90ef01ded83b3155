// Random chords of a unit cell for the render tests, cycling through the hard cases by `kind`:
// face to face, inside a face, along an edge, 1e-12 long, corner to corner, and interior points.
// Header-only because tests/render compiles only *_test.cpp.
#pragma once

#include <Eigen/Core>
#include <random>

namespace echo4d::test {

struct Chord {
  Eigen::Vector3d from, to;
};

inline Chord random_chord(std::mt19937_64& rng, int kind) {
  std::uniform_real_distribution<double> d(0, 1);
  Eigen::Vector3d p(d(rng), d(rng), d(rng)), q(d(rng), d(rng), d(rng));
  switch (kind % 6) {
    case 0:  // face to face
      p[0] = 0;
      q[1] = 1;
      break;
    case 1:  // inside the face z = 0
      p[2] = q[2] = 0;
      break;
    case 2:  // along the edge y = z = 1
      p[1] = p[2] = q[1] = q[2] = 1;
      break;
    case 3: {  // 1e-12 long, inside
      q = p * 0.5 + Eigen::Vector3d(0.25, 0.25, 0.25);
      p = q + Eigen::Vector3d(1e-12, -4e-13, 7e-13);
      break;
    }
    case 4:  // corner to corner
      p = Eigen::Vector3d(0, 0, 0);
      q = Eigen::Vector3d(1, 1, 1);
      break;
    default:  // interior points
      break;
  }
  return {p, q};
}

}  // namespace echo4d::test
