// The named relative margins the certified casters widen by, so each rule has one home.
// All are 2^-50 = 8 unit roundoffs (u = 2^-53): a handful of roundings of one result, with room
// to spare. They are separate names because they cover different things; change one only with
// the argument in its comment.
#pragma once

namespace echo4d::render {

// A path's length: the pieces a ray is cut into each have a computed length fl(t1 − t0), and
// those add up to the whole (fl(t_exit − t_enter), a segment's t1 − t0) only within a few ulps.
// Bounds that must hold for every length in L·[1 − m, 1 + m] use this m: constant_bounds'
// default length_margin, and AEB's optical-depth and loose bounds, which must cover the same
// pieces constant_bounds' do.
inline constexpr double kLengthMargin = 0x1p-50;

// A sum of n non-negative terms: n additions round by at most n·u of the sum, so n·kSumMargin
// (8× that) covers them (the transparency walk's summed optical depths); a single factor
// (1 + kSumMargin) covers a short sum of a few terms and its last difference (PositionErrors).
inline constexpr double kSumMargin = 0x1p-50;

// A handful of roundings (each within u) of one computed result, relative to a bound of its
// magnitude: a computed point's coordinates (AEB's a-priori geometry allowance: 5.01u of the
// magnitude), a sum of squares (grid_line's |d|²), a per-ray constant's own sum.
inline constexpr double kRoundingMargin = 0x1p-50;

}  // namespace echo4d::render
