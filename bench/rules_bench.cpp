// Thesis Fig. 4.10 reproduced: time for 10,000 random single-cell integrals (corners uniform in
// [0,1], chords between random points on two different faces of the cell) against requested
// precision, absolute tolerance 2^-bits for bits = 4 … 52, for each rule and `auto`. Each
// benchmark iteration integrates all 10,000 cases through the public path integrate_chord
// (validation, restriction to the chord, the rule), so integrals/s is what a caller gets.
// Counters: integrals/s (items_per_second), the fraction with met = true, mean evaluations.
//
// pcb (first order) and trapezoid (second order) are only run where they finish in reasonable
// time (pcb ≤ 12 bits, trapezoid ≤ 28 bits: already ~0.1 s and ~1 s per 10,000 there).
// Run on one thread (the script sets OMP_NUM_THREADS=1): the numbers are per core.
#include <benchmark/benchmark.h>

#include <random>
#include <string>
#include <vector>

#include "render/rules.h"
#include "render/segment.h"
#include "render/trilinear_line.h"

namespace {

using echo4d::render::CellValues;
using echo4d::render::Rule;

struct Case {
  CellValues cell;
  Eigen::Vector3d from, to;
};

constexpr int kCases = 10'000;
constexpr std::uint64_t kSeed = 1993;  // the thesis's year; any fixed seed

const std::vector<Case>& cases() {
  static const std::vector<Case> all = [] {
    std::mt19937_64 rng(kSeed);
    std::uniform_real_distribution<double> d(0, 1);
    auto on_face = [&](int face) {
      Eigen::Vector3d p(d(rng), d(rng), d(rng));
      p[face / 2] = face % 2;
      return p;
    };
    std::vector<Case> v(kCases);
    for (Case& c : v) {
      for (double& s : c.cell.sigma) s = d(rng);
      for (double& e : c.cell.emission) e = d(rng);
      const int f0 = int(rng() % 6);
      int f1 = int(rng() % 5);
      if (f1 >= f0) ++f1;  // a different face
      c.from = on_face(f0);
      c.to = on_face(f1);
    }
    return v;
  }();
  return all;
}

// Integrates all cases with integrate(case, tol) in every iteration; counters: integrals/s,
// the CLI contract's met fraction, mean evaluations.
template <class Integrate>
void run_cases(benchmark::State& state, int bits, Integrate&& integrate) {
  const double tol = std::ldexp(1.0, -bits);
  const auto& all = cases();
  long met = 0, evaluations = 0, iterations = 0;
  for (auto _ : state) {
    for (const Case& c : all) {
      const echo4d::render::SegmentResult r = integrate(c, tol);
      benchmark::DoNotOptimize(r.intensity.estimate);
      met += r.intensity.upper - r.intensity.lower <= tol;
      evaluations += r.evaluations;
    }
    ++iterations;
  }
  const double n = double(iterations) * kCases;
  state.SetItemsProcessed(static_cast<std::int64_t>(n));
  state.counters["met_fraction"] = double(met) / n;
  state.counters["evaluations"] = double(evaluations) / n;
  state.counters["bits"] = bits;
}

void integrate_all(benchmark::State& state, Rule rule, int bits) {
  run_cases(state, bits, [rule](const Case& c, double tol) {
    return echo4d::render::integrate_chord(c.cell, c.from, c.to, rule, tol);
  });
}

// The power rule with and without its plain-double series (render/series_double.h), side by
// side on the same cases: both through restrict_to_segment and the rule directly (no input
// validation), so the ratio is what the double path saves.
void power_paths(benchmark::State& state, bool balls, int bits) {
  run_cases(state, bits, [balls](const Case& c, double tol) {
    const auto segment = echo4d::render::restrict_to_segment(
        c.cell, c.from, c.to, echo4d::render::euclidean_length(c.from, c.to));
    return balls ? echo4d::render::integrate_power_balls(segment, tol)
                 : echo4d::render::integrate_power(segment, tol);
  });
}

void register_all() {
  const struct {
    Rule rule;
    const char* name;
    int max_bits;
  } rules[] = {{Rule::pcb, "pcb", 12},
               {Rule::trapezoid, "trapezoid", 28},
               {Rule::simpson, "simpson", 52},
               {Rule::power, "power", 52},
               {Rule::automatic, "auto", 52}};
  for (const auto& r : rules) {
    for (int bits = 4; bits <= r.max_bits; bits += 4) {
      const std::string name = std::string("Fig4_10/") + r.name + "/bits:" + std::to_string(bits);
      benchmark::RegisterBenchmark(name.c_str(), integrate_all, r.rule, bits)
          ->Unit(benchmark::kMillisecond)
          ->MinTime(0.2);
    }
  }
  for (const bool balls : {true, false}) {
    for (int bits = 4; bits <= 52; bits += 4) {
      const std::string name = std::string("PowerPath/") + (balls ? "balls" : "double") +
                               "/bits:" + std::to_string(bits);
      benchmark::RegisterBenchmark(name.c_str(), power_paths, balls, bits)
          ->Unit(benchmark::kMillisecond)
          ->MinTime(0.2);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  register_all();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
