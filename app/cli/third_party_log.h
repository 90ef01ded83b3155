// The diagnostics of the libraries echo4d reads files with (VTK's output window and logger,
// OpenCV's logger, FFmpeg behind OpenCV's video reader) are routed behind echo4d's own message:
// without this, a bad .vti prints VTK's multi-line, colour-coded report before echo4d names the
// file and the problem, and a user reads the wrong message first.
#pragma once

#include <string>

namespace echo4d::cli {

// Installs the routing once per process (the command line and the workstation call it first):
// VTK's messages are collected instead of printed; OpenCV's and FFmpeg's own logs are silenced
// unless the user asked for them (OPENCV_LOG_LEVEL, OPENCV_FFMPEG_LOGLEVEL in the environment).
void route_third_party_logs();

// What VTK said since the last call (one line per message, colour codes removed), or "".
std::string take_third_party_log();

}  // namespace echo4d::cli
