// The libraries' own diagnostics come after echo4d's message, never before it, and without
// colour codes (app/cli/third_party_log.h): a user reads echo4d's "FILE: problem" first.
#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

void expect_echo4d_first(const CliRun& r, const std::string& command, const fs::path& file) {
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(r.err.rfind("echo4d " + command + ": error: ", 0), 0u)
      << "echo4d's message is not the first thing on stderr:\n"
      << r.err;
  EXPECT_NE(r.err.find(file.string()), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\x1b'), std::string::npos) << "colour codes on stderr:\n" << r.err;
}

TEST(ThirdPartyLogCli, VtkParserErrorsFollowEcho4dsMessageAsPlainLines) {
  ScratchDir dir("third_party_log");
  const fs::path vti = dir / "broken.vti";
  std::ofstream(vti)
      << "<VTKFile type=\"ImageData\" version=\"0.1\"><ImageData WholeExtent=\"0 1 0 "
         "1 0 1\" Origin=\"0 0 0\" Spacing=\"1 1 1\"><Piece Extent=\"0 1 0 1 0 1\">"
         "<PointData><DataArray type=\"Float64\" Name=\"absorption\" "
         "format=\"ascii\">1 2 3 4 5 6 7 8</Piece></ImageData></VTKFile>";
  const CliRun r = run_echo4d("ray --method cp --tol 1e-3 --volume " + quoted(vti) +
                                  " --origin 0.5,0.5,-5 --direction 0,0,1",
                              dir.path());
  expect_echo4d_first(r, "ray", vti);
  // VTK's own explanation is kept, after echo4d's, as one plain line per message.
  const std::size_t details = r.err.find("\ndetails from VTK:\n");
  ASSERT_NE(details, std::string::npos) << r.err;
  EXPECT_NE(r.err.find("vtkXMLDataParser: Error parsing XML", details), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("ERROR: In "), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("(0x"), std::string::npos) << r.err;
}

TEST(ThirdPartyLogCli, OpenCvVideoBackendsSayNothingBeforeEcho4d) {
  ScratchDir dir("third_party_log");
  const fs::path study = dir / "acquisition";
  fs::copy(kSample, study, fs::copy_options::recursive);
  std::ofstream(study / "broken.avi") << "not a video";
  // The first frame comes from the broken video instead of its PNG.
  std::string manifest = read_file(study / "manifest.csv");
  const std::size_t first = manifest.find('\n') + 1;
  manifest.replace(first, manifest.find('\n', first) - first, "broken.avi,0,0,0,0.5");
  std::ofstream(study / "manifest.csv", std::ios::trunc) << manifest;
  const CliRun r = run_echo4d("sort --manifest " + quoted(study / "manifest.csv") + " --probe " +
                                  quoted(study / "probe.json") + " --out " + quoted(dir / "out"),
                              dir.path());
  expect_echo4d_first(r, "sort", study / "manifest.csv");
  EXPECT_NE(r.err.find("broken.avi: cannot open the video"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("GStreamer"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir / "out"));
}

TEST(ThirdPartyLogCli, ATruncatedPngIsEcho4dsMessageNotLibpngs) {
  ScratchDir dir("third_party_log");
  const fs::path study = dir / "acquisition";
  fs::copy(kSample, study, fs::copy_options::recursive);
  const fs::path frame = study / "frames" / "a000_p00.png";
  const std::string bytes = read_file(frame);
  std::ofstream(frame, std::ios::binary | std::ios::trunc) << bytes.substr(0, bytes.size() / 2);
  const CliRun r = run_echo4d("sort --manifest " + quoted(study / "manifest.csv") + " --probe " +
                                  quoted(study / "probe.json") + " --out " + quoted(dir / "out"),
                              dir.path());
  expect_echo4d_first(r, "sort", study / "manifest.csv");
  EXPECT_NE(r.err.find("a000_p00.png: the PNG file is cut short"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("libpng"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace echo4d::testing
