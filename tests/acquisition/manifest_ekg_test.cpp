// manifest.csv and ekg.csv readers, EKG gating against hand-computed phases, and frame decoding
// for every supported still-image format against the pixel values written.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "acquisition/ekg.h"
#include "acquisition/frame_source.h"
#include "acquisition/manifest.h"
#include "render/util/error.h"
#include "synthetic_study.h"

namespace echo4d::acquisition {
namespace {

using namespace echo4d::acquisition::testing;

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError";
  return "";
}

TEST(CsvLine, QuotedFieldsCommasAndEscapedQuotes) {
  EXPECT_EQ(split_csv_line("a,b,,c", "x"), (std::vector<std::string>{"a", "b", "", "c"}));
  EXPECT_EQ(split_csv_line("\"a,b\", \"say \"\"hi\"\"\" ,c ", "x"),
            (std::vector<std::string>{"a,b", "say \"hi\"", "c"}));
  EXPECT_EQ(split_csv_line("", "x"), (std::vector<std::string>{""}));
  EXPECT_EQ(split_csv_line("a,", "x"), (std::vector<std::string>{"a", ""}));
  EXPECT_NE(
      error_of([] { split_csv_line("a,\"b", "m.csv line 4"); }).find("m.csv line 4: unterminated"),
      std::string::npos);
  EXPECT_NE(error_of([] { split_csv_line("\"b\"x,c", "w"); }).find("text after a closing"),
            std::string::npos);
}

TEST(Manifest, ReadsColumnsInAnyOrderAndKeepsUnknownOnes) {
  ScratchDir dir("manifest");
  const fs::path m = dir / "manifest.csv";
  spit(m,
       "\xEF\xBB\xBFphase,operator,angle_deg,file,frame,time_s\r\n"
       "2,\"Dr. A, MD\",7.5,frames/x.png,,0.25\r\n"
       "\r\n"
       "0,B,+15,clip.avi,12,\r\n");
  const Manifest man = read_manifest(m, PhaseColumn::phase);
  ASSERT_EQ(man.rows.size(), 2u);
  EXPECT_EQ(man.extra_columns, std::vector<std::string>{"operator"});
  const ManifestRow& a = man.rows[0];
  EXPECT_EQ(a.line, 2);
  EXPECT_EQ(a.file, "frames/x.png");
  EXPECT_EQ(a.path, dir.path() / "frames/x.png");
  EXPECT_FALSE(a.frame.has_value());
  EXPECT_EQ(a.angle_deg, 7.5);
  EXPECT_EQ(a.phase, 2);
  EXPECT_EQ(a.time_s, 0.25);
  ASSERT_EQ(a.extra.size(), 1u);
  EXPECT_EQ(a.extra[0].second, "Dr. A, MD");
  const ManifestRow& b = man.rows[1];
  EXPECT_EQ(b.line, 4);
  EXPECT_EQ(b.frame, 12);
  EXPECT_EQ(b.angle_deg, 15.0);
  EXPECT_FALSE(b.time_s.has_value());
  // The time column is required only for EKG gating, and then must be filled.
  EXPECT_NE(error_of([&] {
              read_manifest(m, PhaseColumn::time_s);
            }).find(m.string() + " line 4: the 'time_s' field is empty"),
            std::string::npos);
}

TEST(Manifest, EveryProblemNamesTheLine) {
  ScratchDir dir("manifest");
  const fs::path m = dir / "manifest.csv";
  auto problem = [&](const std::string& text) {
    spit(m, text);
    return error_of([&] { read_manifest(m, PhaseColumn::phase); });
  };
  EXPECT_NE(problem("").find("empty manifest"), std::string::npos);
  EXPECT_NE(problem("file,angle_deg,phase\n").find("lists no frames"), std::string::npos);
  EXPECT_NE(
      problem("file,angle_deg,angle_deg,phase\n").find("line 1: column 'angle_deg' appears twice"),
      std::string::npos);
  EXPECT_NE(problem("file,angle_deg,phase\n,10,0\n").find("line 2: the 'file' field is empty"),
            std::string::npos);
  EXPECT_NE(
      problem("file,angle_deg,phase\na.png,10,1.5\n").find("line 2: phase '1.5' is not an integer"),
      std::string::npos);
  EXPECT_NE(problem("file,angle_deg,phase\na.png,10,\n").find("line 2: the 'phase' field is empty"),
            std::string::npos);
  EXPECT_NE(problem("file,angle_deg,phase\na.png,nan,0\n").find("angle_deg 'nan' is not a finite"),
            std::string::npos);
  EXPECT_NE(
      problem("file,frame,angle_deg,phase\na.avi,-3,1,0\n").find("line 2: frame -3 is negative"),
      std::string::npos);
  EXPECT_NE(problem("file,time_s,angle_deg\na.png,1,0\n").find("give --ekg"), std::string::npos);
  EXPECT_NE(
      error_of([&] { read_manifest(dir / "absent.csv", PhaseColumn::phase); }).find("cannot open"),
      std::string::npos);
}

EkgTrace trace_of(std::vector<double> r) {
  EkgTrace t;
  t.r_peaks_s = std::move(r);
  return t;
}

TEST(EkgGate, PhaseIsTheNearestMultipleOfTheInterval) {
  // Beats of 0.8 s from t = 1; D = 0.1 s, 6 phases.
  const EkgGate gate(trace_of({1.0, 1.8, 2.6, 3.4}), {6, 0.1, 0.2});
  EXPECT_EQ(gate.gate(1.0).phase, 0);
  EXPECT_EQ(gate.gate(1.0 + 0.049).phase, 0);
  EXPECT_EQ(gate.gate(1.0 + 0.051).phase, 1);
  EXPECT_EQ(gate.gate(1.8 + 0.32).phase, 3);
  EXPECT_EQ(gate.gate(1.8 + 0.32).beat, 1);
  EXPECT_NEAR(gate.gate(1.8 + 0.32).after_r_s, 0.32, 1e-12);
  EXPECT_EQ(gate.gate(2.6 + 0.549).phase, 5);
  EXPECT_EQ(gate.gate(2.6 + 0.551).status, GateResult::Status::beyond_last_phase);
  EXPECT_EQ(gate.gate(0.99).status, GateResult::Status::before_first_r_wave);
  EXPECT_EQ(gate.gate(3.4).status, GateResult::Status::after_last_r_wave);
  EXPECT_NE(gate.gate(3.5).reason().find("after the last R wave"), std::string::npos);
}

TEST(EkgGate, BeatsOffTheMedianByMoreThanTheToleranceAreRejected) {
  // R–R: 0.8, 0.8, 0.5 (premature), 1.1 (pause), 0.8, 0.78 -> median 0.8.
  const std::vector<double> r{0.0, 0.8, 1.6, 2.1, 3.2, 4.0, 4.78};
  const EkgGate gate(trace_of(r), {4, 0.2, 0.2});
  EXPECT_DOUBLE_EQ(gate.median_rr_s(), 0.8);
  std::vector<bool> rejected;
  for (const Beat& b : gate.beats()) rejected.push_back(b.rejected);
  EXPECT_EQ(rejected, (std::vector<bool>{false, false, true, true, false, false}));
  const GateResult g = gate.gate(1.7);
  EXPECT_EQ(g.status, GateResult::Status::arrhythmic_beat);
  EXPECT_EQ(g.beat, 2);
  EXPECT_NE(g.reason().find("arrhythmic beat 2"), std::string::npos);
  EXPECT_EQ(gate.gate(4.0 + 0.4).phase, 2);  // a 2.5% shorter beat is accepted
  // A tighter tolerance rejects that one too; 0.8 ± 37.5% keeps the premature beat.
  const EkgGate strict(trace_of(r), {4, 0.2, 0.02});
  EXPECT_EQ(strict.gate(4.4).status, GateResult::Status::arrhythmic_beat);
  const EkgGate loose(trace_of(r), {4, 0.2, 0.38});
  EXPECT_EQ(loose.gate(1.75).phase, 1);
}

TEST(EkgGate, OptionsAreValidated) {
  EXPECT_THROW(EkgGate(trace_of({0, 1}), {0, 0.1, 0.2}), InputError);
  EXPECT_THROW(EkgGate(trace_of({0, 1}), {3, -0.1, 0.2}), InputError);
  EXPECT_THROW(EkgGate(trace_of({0, 1}), {3, 0.1, 1.5}), InputError);
}

TEST(EkgCsv, ReadsAndValidates) {
  ScratchDir dir("ekg");
  const fs::path e = dir / "ekg.csv";
  spit(e, "beat,r_peak_s\n0,0.5\n1,1.3\n\n2,2.1\n");
  EXPECT_EQ(read_ekg_csv(e).r_peaks_s, (std::vector<double>{0.5, 1.3, 2.1}));
  auto problem = [&](const std::string& text) {
    spit(e, text);
    return error_of([&] { read_ekg_csv(e); });
  };
  EXPECT_NE(problem("t\n0.5\n").find("line 1: missing column 'r_peak_s'"), std::string::npos);
  EXPECT_NE(problem("r_peak_s\n0.5\n0.4\n").find("line 3: R wave at 0.4 s does not come after"),
            std::string::npos);
  EXPECT_NE(problem("r_peak_s\n0.5\nx\n").find("line 3: r_peak_s 'x' is not a finite number"),
            std::string::npos);
  EXPECT_NE(problem("r_peak_s\n0.5\n").find("at least two R waves"), std::string::npos);
}

// Decodes what OpenCV wrote in each format and compares with the pixels (lossless formats
// exactly; JPEG within its compression error).
TEST(FrameSource, StillImageFormatsBecomeUnitGrey) {
  ScratchDir dir("frames");
  cv::Mat grey8(12, 16, CV_8U), grey16(12, 16, CV_16U), colour(12, 16, CV_8UC3);
  for (int v = 0; v < 12; ++v)
    for (int c = 0; c < 16; ++c) {
      grey8.at<std::uint8_t>(v, c) = static_cast<std::uint8_t>(v * 16 + c);
      grey16.at<std::uint16_t>(v, c) = static_cast<std::uint16_t>(v * 5000 + c * 97);
      colour.at<cv::Vec3b>(v, c) = cv::Vec3b(static_cast<std::uint8_t>(10 * c),  // B
                                             static_cast<std::uint8_t>(20 * v),  // G
                                             static_cast<std::uint8_t>(200));    // R
    }
  auto decode = [&](const std::string& name, const cv::Mat& image) {
    const fs::path p = dir / name;
    EXPECT_TRUE(cv::imwrite(p.string(), image)) << name;
    return decode_still_image(read_file_bytes(p));
  };
  for (const char* ext : {".png", ".tif", ".bmp"}) {
    const cv::Mat u = decode(std::string("g8") + ext, grey8);
    ASSERT_EQ(u.type(), CV_32FC1) << ext;
    for (int v = 0; v < 12; ++v)
      for (int c = 0; c < 16; ++c)
        ASSERT_FLOAT_EQ(u.at<float>(v, c), static_cast<float>(v * 16 + c) / 255.0f) << ext;
  }
  for (const char* ext : {".png", ".tif"}) {
    const cv::Mat u = decode(std::string("g16") + ext, grey16);
    for (int v = 0; v < 12; ++v)
      for (int c = 0; c < 16; ++c)
        ASSERT_FLOAT_EQ(u.at<float>(v, c), static_cast<float>(v * 5000 + c * 97) / 65535.0f) << ext;
  }
  // Colour -> luminance 0.299 R + 0.587 G + 0.114 B (BT.601), to within OpenCV's 8-bit rounding.
  const cv::Mat lum = decode("rgb.png", colour);
  for (int v = 0; v < 12; ++v)
    for (int c = 0; c < 16; ++c)
      ASSERT_NEAR(lum.at<float>(v, c), (0.299 * 200 + 0.587 * 20 * v + 0.114 * 10 * c) / 255.0,
                  0.6 / 255.0);
  // JPEG is lossy: a smooth grey ramp comes back within a few grey levels at quality 95.
  const cv::Mat jpeg = decode("g8.jpg", grey8);
  for (int v = 0; v < 12; ++v)
    for (int c = 0; c < 16; ++c) ASSERT_NEAR(jpeg.at<float>(v, c), (v * 16 + c) / 255.0, 8 / 255.0);

  EXPECT_THROW(decode_still_image({}), FrameError);
  EXPECT_THROW(decode_still_image({'n', 'o', 'p', 'e'}), FrameError);
  EXPECT_THROW(unit_grey(cv::Mat(2, 2, CV_32F)), FrameError);
  EXPECT_THROW(read_file_bytes(dir / "absent.png"), FrameError);
}

}  // namespace
}  // namespace echo4d::acquisition
