// What echo4d accepts of a volume before it allocates or renders it (docs/formats.md, "Limits").
// Readers check a header against these before any allocation, so a small hostile file cannot
// claim gigabytes or a geometry whose arithmetic overflows.
#pragma once

#include <cstddef>
#include <string>

#include "render/camera.h"

namespace echo4d::grid {

// Every coordinate a grid reaches (its extent, its origin) lies within ±kMaxCoordinate, and
// every spacing is at least kMinSpacing (millimetres for a study; a .vti's own units). 1 km and
// 1 nm: far beyond any ultrasound volume, and far inside the range where squares of
// coordinates (r², |x|²) and products of a ray parameter and a spacing stay finite and normal.
inline constexpr double kMaxCoordinate = 1e6;
static_assert(kMaxCoordinate == render::kMaxCameraCoordinate,
              "cameras and grids share one coordinate range (render/camera.h)");
inline constexpr double kMinSpacing = 1e-6;
inline constexpr const char* kMaxCoordinateText = "1e6";  // as messages print them
inline constexpr const char* kMinSpacingText = "1e-6";

// The most memory one volume may take (bytes): ECHO4D_VOLUME_BUDGET (a number of bytes, with an
// optional K, M or G suffix) if set, else half the machine's physical memory.
std::size_t volume_budget_bytes();

// Throws InputError "<what>: ..." unless `count` items of `bytes_each` bytes fit the budget
// (computed without overflow: `count` is given as its factors).
void check_volume_size(const std::string& what, std::size_t a, std::size_t b, std::size_t c,
                       std::size_t fields, std::size_t bytes_each);

}  // namespace echo4d::grid
