// The bundled sample study, opened once per test program (sorting it takes a fraction of a
// second; every test shares the opening).
#pragma once

#include <filesystem>
#include <memory>

#include "app/workstation/core/study_source.h"

namespace echo4d::workstation::testing {

inline std::filesystem::path sample_study_dir() {
  return std::filesystem::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";
}

inline std::shared_ptr<const StudySource> sample() {
  static const std::shared_ptr<const StudySource> source = StudySource::open(sample_study_dir());
  return source;
}

}  // namespace echo4d::workstation::testing
