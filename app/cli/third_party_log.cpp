#include "app/cli/third_party_log.h"

#include <vtkLogger.h>
#include <vtkNew.h>
#include <vtkObjectFactory.h>
#include <vtkOutputWindow.h>

#include <cstdlib>
#include <mutex>
#include <opencv2/core/utils/logger.hpp>
#include <string>

#include "recon/grid/vtk_messages.h"

namespace echo4d::cli {

namespace {

// The first messages are the ones that explain a failure; a long run (the workstation) that
// keeps warning must not grow the buffer without bound.
constexpr int kMaxMessages = 20;

std::mutex log_mutex;
std::string collected;  // guarded by log_mutex
int messages = 0;       // in `collected`, guarded by log_mutex

void collect(const std::string& text) {
  const std::string line = grid::vtk_message_line(text);
  if (line.empty()) return;
  const std::lock_guard<std::mutex> lock(log_mutex);
  if (messages == kMaxMessages) return;
  ++messages;
  collected += line + '\n';
}

class CollectingOutputWindow : public vtkOutputWindow {
 public:
  static CollectingOutputWindow* New();
  vtkTypeMacro(CollectingOutputWindow,
               vtkOutputWindow) void DisplayText(const char* text) override {
    collect(text ? text : "");
  }

 protected:
  CollectingOutputWindow() = default;
};
vtkStandardNewMacro(CollectingOutputWindow);

}  // namespace

void route_third_party_logs() {
  static std::once_flag once;
  std::call_once(once, [] {
    vtkNew<CollectingOutputWindow> window;
    vtkOutputWindow::SetInstance(window);
    vtkLogger::SetStderrVerbosity(vtkLogger::VERBOSITY_OFF);
    if (!std::getenv("OPENCV_LOG_LEVEL"))
      cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
    // Read by OpenCV's FFmpeg backend when it first opens a video; -8 is AV_LOG_QUIET.
    ::setenv("OPENCV_FFMPEG_LOGLEVEL", "-8", /*overwrite=*/0);
  });
}

std::string take_third_party_log() {
  const std::lock_guard<std::mutex> lock(log_mutex);
  std::string text;
  text.swap(collected);
  messages = 0;
  return text;
}

}  // namespace echo4d::cli
