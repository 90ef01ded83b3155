// `echo4d movie`: the cardiac cycle of a sorted study as a video, one frame per phase in phase
// order (repeated for each loop), each frame the chosen methods rendered for that phase exactly
// as `echo4d compare` renders them (the same camera, echo mapping, cut-away and tolerance rule:
// app/pipeline/compare.h), tiled by the comparison montage when there are several.
#pragma once

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "app/pipeline/compare.h"

namespace echo4d::app {

struct MovieOptions {
  // The view of every frame: size of one tile, methods (in tile order), mode, camera, mapping,
  // cut-away, pc_step, rel_tol (the certified methods' tolerance relative to the first certified
  // method's brightest pixel, anchored per phase as compare anchors its reference). The
  // comparison's `reference` is not used: a movie renders only the methods asked for.
  CompareOptions view;
  int rows = 1, columns = 1;  // the tiles' layout (rows × columns ≥ methods, none empty)
  double fps = 10;
  int loops = 1;
};

// What was written, for the command's log line.
struct MovieResult {
  std::filesystem::path path;  // --out, or the .avi written instead when MP4 could not be
  std::string codec;           // "avc1" (H.264), "mp4v" (MPEG-4 Part 2) or "MJPG"
  std::string container;       // "MP4" or "AVI"
  int frames = 0;
  int width = 0, height = 0;  // of every frame
  double white = 0;           // the intensity drawn as grey 255
  std::string white_method;   // whose brightest pixel over the cycle that is
};

// The frame size for `options`: one method, its image (width × height); several, the
// comparison montage of rows × columns tiles (render::write_montage: each tile's cell at least
// 190 pixels wide, +4 between cells, a 34-pixel caption strip above each tile).
std::array<int, 2> movie_frame_size(const MovieOptions& options);

// Renders every phase of the study at `study_dir` (a progress bar counts the renders), then
// writes `out` (.mp4 or .avi) atomically: H.264 ('avc1') in MP4 where the installed OpenCV and
// FFmpeg can write it, else MPEG-4 Part 2 ('mp4v'), each checked by reading the file back (frame
// count and size); if neither can be written, MJPG in an .avi beside it (said on stderr); .avi:
// MJPG. Frames are the estimate layer in grey, 255 = the brightest pixel over the cycle of the
// first certified method (the first method if none is), so grey levels compare across frames
// and tiles. Throws InputError for bad input, before anything is written.
MovieResult write_movie(const std::filesystem::path& study_dir, const MovieOptions& options,
                        const std::filesystem::path& out);

}  // namespace echo4d::app
