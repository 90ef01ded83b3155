// The one home of the leaf-tolerance rule of the certified casters (cp, cylcp, AEB, cylaeb).
//
// With n leaves (cp's non-empty segments, cylcp's pieces, AEB's cells or leaves) and a per-leaf
// share β = δ/n, the width of the composited intensity interval is at most (expanding the
// interval products one factor at a time, all terms >= 0)
//     Σ_k T̄_front(k) · ( |I_k| + |T_k| · R̄_behind(k) )
// with T̄_front the certified upper bound of the transparency in front of leaf k and R̄_behind an
// upper bound of the intensity behind it. Asking each leaf for β / (T̄_front · (1 + R̄_behind))
// (the rules meet a tolerance for I and T both) keeps the total <= δ: the thesis's δ/(n·T_front)
// with the transparency's own uncertainty accounted for. AEB's leaves also count their own
// current intensity bound in R̄ (`own_upper`), which only tightens the share.
#pragma once

#include "render/float_bits.h"

namespace echo4d::render {

// Below this tolerance relative to a leaf's own intensity bound (max(1, bound)) asking for more
// only burns work: the rules' rounding floor is about 2^-50 of the value, and a tolerance that
// underflows (a ray's --tol 1e-300 shared among its leaves) could not be asked at all. aeb and
// cylaeb close such leaves at machine precision; cylcp asks its pieces for no less.
inline constexpr double kLeafToleranceFloor = 0x1p-44;

// β / (T̄_front · (1 + R̄_behind + own_upper)), the weight rounded up (so the tolerance rounds
// down). All arguments >= 0; an infinite or NaN result is the caller's to handle.
inline double leaf_tolerance(double share, double front_transparency_upper, double behind_upper,
                             double own_upper = 0) {
  return share /
         up_nonnegative(front_transparency_upper * up_nonnegative(1 + behind_upper + own_upper));
}

}  // namespace echo4d::render
