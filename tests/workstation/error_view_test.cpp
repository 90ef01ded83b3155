// The error view's arithmetic (issue 16, core/error_view) on small synthetic images against
// numbers computed here another way: the width image is upper − lower per pixel, the
// difference |a − b|, both in grey levels of the reference's brightest / 255; the maximum and
// the 99th percentile are a sorted array's; the colour map reads back; the cursor readout is
// the pixel's values. Then on the sample study: the numbers are `echo4d compare`'s
// (compare_phase's max_error, mean_error, p99_error and certified_width, in its grey levels).
#include "app/workstation/core/error_view.h"

#include <QTest>
#include <algorithm>
#include <cmath>
#include <random>

#include "app/pipeline/compare.h"
#include "render/image_io.h"
#include "render/util/error.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;
namespace render = echo4d::render;

namespace {

// A 7 × 5 certified image with pseudo-random layers (lower <= estimate <= upper).
render::Image certified_image(unsigned seed, float scale) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> value(0.0f, scale), spread(0.0f, 0.1f * scale);
  render::Image image(7, 5);
  auto& est = image.add_layer("estimate");
  auto& lo = image.add_layer("lower");
  auto& hi = image.add_layer("upper");
  for (std::size_t n = 0; n < est.size(); ++n) {
    est[n] = value(random);
    lo[n] = est[n] - spread(random);
    hi[n] = est[n] + spread(random);
  }
  return image;
}

// The 99th percentile as a sorted array's element ⌊0.99 n⌋ (the last for n < 100).
double sorted_p99(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const auto k = std::min(
      v.size() - 1, static_cast<std::size_t>(std::floor(0.99 * static_cast<double>(v.size()))));
  return v[k];
}

}  // namespace

class ErrorViewTest : public QObject {
  Q_OBJECT

 private slots:
  void oneGreyLevelIsTheBrightestOver255() {
    const render::Image ref = certified_image(1, 3.0f);
    const double brightest = render::brightest(ref, "estimate");
    double largest = 0;
    for (const float v : ref.layer("estimate")) largest = std::max(largest, double(v));
    QCOMPARE(brightest, largest);
    QCOMPARE(grey_level(brightest), largest / 255.0);
    // A reference without a positive pixel: one grey level is 1 (compare_phase's rule).
    QCOMPARE(grey_level(0.0), 1.0);
  }

  void theWidthIsUpperMinusLowerInGreyLevels() {
    const render::Image image = certified_image(2, 2.0f);
    const double grey = 2.0 / 255.0;
    const ErrorField f = width_field(image, grey);
    QCOMPARE(f.kind, PanelView::width);
    QCOMPARE(f.width, 7);
    QCOMPARE(f.height, 5);
    std::vector<double> expected;
    for (int y = 0; y < 5; ++y)
      for (int x = 0; x < 7; ++x) {
        const double w = (double(image.at("upper", x, y)) - double(image.at("lower", x, y))) / grey;
        QCOMPARE(f.at(x, y), w);
        expected.push_back(w);
      }
    QCOMPARE(f.max, *std::max_element(expected.begin(), expected.end()));
    QCOMPARE(f.p99, sorted_p99(expected));
    // An uncertified image has no width.
    render::Image plain(3, 3);
    plain.add_layer("estimate");
    QVERIFY_THROWS_EXCEPTION(echo4d::InternalError, (void)width_field(plain, 1.0));
  }

  void theDifferenceIsTheAbsoluteDistanceInGreyLevels() {
    const render::Image a = certified_image(3, 1.0f);
    const render::Image b = certified_image(4, 1.0f);
    const double grey = grey_level(render::brightest(b, "estimate"));
    const ErrorField f = difference_field(a, b, grey);
    QCOMPARE(f.kind, PanelView::difference);
    std::vector<double> expected;
    double sum = 0;
    for (int y = 0; y < 5; ++y)
      for (int x = 0; x < 7; ++x) {
        const double d =
            std::abs(double(a.at("estimate", x, y)) - double(b.at("estimate", x, y))) / grey;
        QCOMPARE(f.at(x, y), d);
        expected.push_back(d);
        sum += d;
      }
    QCOMPARE(f.max, *std::max_element(expected.begin(), expected.end()));
    QCOMPARE(f.p99, sorted_p99(expected));
    QCOMPARE(f.mean, sum / 35.0);
    // Against itself: zero everywhere.
    const ErrorField zero = difference_field(b, b, grey);
    QCOMPARE(zero.max, 0.0);
    QCOMPARE(error_scale_top(zero), 1.0);
    render::Image other(3, 3);
    other.add_layer("estimate");
    QVERIFY_THROWS_EXCEPTION(echo4d::InternalError, (void)difference_field(a, other, grey));
  }

  void thePercentileIsASortedArraysOnLongLists() {
    // 1000 values: p99 is the sorted element 990, not the maximum.
    std::vector<double> values;
    std::mt19937 random(5);
    std::exponential_distribution<double> e(1.0);
    for (int n = 0; n < 1000; ++n) values.push_back(e(random));
    const ErrorSummary s = summarize_errors(values);
    std::vector<double> sorted = values;
    std::sort(sorted.begin(), sorted.end());
    QCOMPARE(s.p99, sorted[990]);
    QCOMPARE(s.max, sorted.back());
    QVERIFY(s.p99 < s.max);
    QCOMPARE(summarize_errors({}).max, 0.0);
  }

  void theColourMapReadsBack() {
    const std::array<Rgb, 256>& c = error_colours();
    for (int i = 0; i < 256; ++i)
      QCOMPARE(error_colour_inverse(c[static_cast<std::size_t>(i)]).value_or(-1), i);
    QCOMPARE(c[0], (Rgb{0, 0, 0}));
    QCOMPARE(c[255], (Rgb{255, 255, 255}));
    QVERIFY(!error_colour_inverse(Rgb{1, 2, 3}));
    // Brighter as the error grows.
    for (int i = 1; i < 256; ++i) {
      const Rgb a = c[static_cast<std::size_t>(i - 1)], b = c[static_cast<std::size_t>(i)];
      QVERIFY(a.r + a.g + a.b < b.r + b.g + b.b);
    }
    QCOMPARE(error_colour_index(0.0, 2.0), 0);
    QCOMPARE(error_colour_index(2.0, 2.0), 255);
    QCOMPARE(error_colour_index(1.0, 2.0), 128);  // round(127.5)
    QCOMPARE(error_colour_index(5.0, 2.0), 255);
    QCOMPARE(error_colour_index(-1.0, 2.0), 0);
    QCOMPARE(error_colour_index(NAN, 2.0), 0);
  }

  void theReadoutIsThePixelsValues() {
    const render::Image image = certified_image(6, 1.0f);
    const double grey = 0.5 / 255.0;
    const ErrorField f = width_field(image, grey);
    const PixelReadout r = read_pixel(image, 4, 2, grey, &f);
    QCOMPARE(r.estimate, double(image.at("estimate", 4, 2)));
    QCOMPARE(*r.lower, double(image.at("lower", 4, 2)));
    QCOMPARE(*r.upper, double(image.at("upper", 4, 2)));
    QCOMPARE(*r.error_grey, f.at(4, 2));
    const QString text = QString::fromStdString(readout_text(r));
    QVERIFY2(text.startsWith("(4, 2): estimate "), qPrintable(text));
    QVERIFY2(text.contains(QString::number(r.estimate / grey, 'g', 4) + " grey"), qPrintable(text));
    QVERIFY2(text.contains("width " + QString::number(f.at(4, 2), 'g', 4) + " grey"),
             qPrintable(text));
    render::Image plain(3, 3);
    plain.add_layer("estimate")[4] = 0.25f;
    const PixelReadout p = read_pixel(plain, 1, 1, grey);
    QCOMPARE(p.estimate, 0.25);
    QVERIFY(!p.lower && !p.error_grey);
    QVERIFY(!QString::fromStdString(readout_text(p)).contains("["));
  }

  // The window's numbers are the report's: compare_phase at 32 × 32 with cylcp the reference.
  void theNumbersAreTheComparisonsOnTheSampleStudy() {
    echo4d::app::CompareOptions options;
    options.width = options.height = 32;
    options.reference = "cylcp";
    options.methods = {"splat", "cylpc"};
    options.mapping = echo4d::recon::EchoMapping::preset("myocardium");
    const echo4d::app::PhaseOutcome out =
        echo4d::app::compare_phase(testing::sample()->echo(0), 0, options);
    const render::Image& ref = out.methods.front().image;
    const double grey = grey_level(render::brightest(ref, "estimate"));
    QCOMPARE(grey, out.grey_level);
    for (const echo4d::app::MethodOutcome& m : out.methods) {
      const ErrorField d = difference_field(m.image, ref, grey);
      QCOMPARE(d.max, m.max_error);
      QCOMPARE(d.mean, m.mean_error);
      QCOMPARE(d.p99, m.p99_error);
    }
    // The certified width: the report's is the render's widest interval (before the layers
    // were rounded outward to floats), so the float layers' is at least it and within floats'
    // rounding of it.
    const ErrorField w = width_field(ref, grey);
    const double report = out.methods.front().certified_width;
    QVERIFY2(w.max >= report * (1 - 1e-12) && w.max <= report + 1e-5 * (1 + report),
             qPrintable(QString("%1 vs %2").arg(w.max).arg(report)));
  }
};

QTEST_GUILESS_MAIN(ErrorViewTest)
#include "error_view_test.moc"
