// The `echo4d integrate` JSON contract through the real binary: bounds contain the shared
// 25-digit references, lines come back in input order with their ids echoed, numbers are written
// with 17 significant digits, bad lines get an error object (the others are still answered) and
// the exit status is 2, the single-case form works, and `--batch -` reads stdin.
#include <gtest/gtest.h>

#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

// `echo4d integrate ARGS [< stdin_file]`, stdout and stderr captured.
CliRun integrate(const ScratchDir& s, const std::string& args, const std::string& stdin_file = "") {
  return run_echo4d("integrate " + args, s.path(), stdin_file);
}

QJsonObject parse(const std::string& line) {
  QJsonParseError e;
  const QJsonDocument d = QJsonDocument::fromJson(QByteArray::fromStdString(line), &e);
  EXPECT_EQ(e.error, QJsonParseError::NoError) << line;
  return d.object();
}

std::vector<std::string> reference_lines() {
  std::ifstream in(ECHO4D_SOURCE_DIR "/tests/data/cell_integrals.jsonl");
  std::vector<std::string> v;
  for (std::string l; std::getline(in, l);)
    if (!l.empty()) v.push_back(l);
  return v;
}

// Every number in an output line must be written as %.17g writes it (round trip).
void expect_seventeen_digits(const std::string& line) {
  int found = 0;
  for (const char* key : {"estimate", "lower", "upper"}) {
    std::string tag = "\"";  // appends: GCC 12 warns falsely (-Wrestrict) on a + chain
    tag += key;
    tag += "\": ";
    const std::size_t at = line.find(tag);
    if (at == std::string::npos) continue;
    const std::size_t begin = at + tag.size();
    const std::size_t end = line.find_first_not_of("-+0123456789.eE", begin);
    const std::string text = line.substr(begin, end - begin);
    char again[40];
    std::snprintf(again, sizeof again, "%.17g", std::strtod(text.c_str(), nullptr));
    EXPECT_EQ(text, std::string(again)) << line;
    ++found;
  }
  EXPECT_EQ(found, 3) << line;
}

TEST(IntegrateCli, BatchBoundsContainTheSharedReferences) {
  ScratchDir s{"integrate"};
  const auto refs = reference_lines();
  std::string batch;
  for (const auto& l : refs) batch += l + "\n";
  const fs::path cases = s.file("cases.jsonl", batch);
  for (const char* rule : {"pcb", "trapezoid", "simpson", "power", "auto"}) {
    const bool pcb = std::string(rule) == "pcb";  // first order: a loose tolerance keeps it quick
    const double tol = pcb ? 1e-3 : 1e-9;
    const CliRun r =
        integrate(s, std::string("--rule ") + rule + " --tol " + (pcb ? "1e-3" : "1e-9") +
                         " --batch '" + cases.string() + "'");
    ASSERT_EQ(r.status, 0) << r.err;
    const auto lines = r.lines();
    ASSERT_EQ(lines.size(), refs.size());
    for (std::size_t i = 0; i < refs.size(); ++i) {
      const QJsonObject in = parse(refs[i]), out = parse(lines[i]);
      EXPECT_EQ(out["id"], in["id"]) << "order: line " << i;  // input order, id echoed
      // Compare in long double: the 25-digit reference, the 17-digit bounds.
      const long double exact = std::strtold(in["I"].toString().toStdString().c_str(), nullptr);
      const long double lower = out["lower"].toDouble(), upper = out["upper"].toDouble();
      EXPECT_LE(lower, exact) << rule << " " << lines[i];
      EXPECT_GE(upper, exact) << rule << " " << lines[i];
      EXPECT_LE(lower, out["estimate"].toDouble());
      EXPECT_LE(out["estimate"].toDouble(), upper);
      EXPECT_TRUE(out["met"].toBool()) << rule << " " << lines[i];
      EXPECT_LE(upper - lower, tol);
      EXPECT_GE(out["evaluations"].toInt(), 0);
      expect_seventeen_digits(lines[i]);
    }
  }
}

TEST(IntegrateCli, BadLinesGetErrorsOthersAreAnsweredExitTwo) {
  ScratchDir s{"integrate"};
  const std::string good =
      R"("sigma": [1,1,1,1,1,1,1,1], "emission": [0.5,0.5,0.5,0.5,0.5,0.5,0.5,0.5], "from": [0,0,0], "to": [1,0,0])";
  const std::vector<std::string> lines{
      R"({"id": 1, )" + good + "}",
      R"({"id": "no-sigma", "emission": [1,1,1,1,1,1,1,1], "from": [0,0,0], "to": [1,1,1]})",
      R"({"id": {"k": [1, 2]}, "sigma": [1,1,1], "emission": [1,1,1,1,1,1,1,1], "from": [0,0,0], "to": [1,1,1]})",
      R"({"id": 4, "sigma": [NaN,1,1,1,1,1,1,1], "emission": [1,1,1,1,1,1,1,1], "from": [0,0,0], "to": [1,1,1]})",
      R"({"id": 5, "sigma": [1,1,1,-2,1,1,1,1], "emission": [1,1,1,1,1,1,1,1], "from": [0,0,0], "to": [1,1,1]})",
      R"({"id": 6, "sigma": [1,1,1,1,1,1,1,1], "emission": [1,1,1,1,1,1,1,1], "from": [0,0,0], "to": [1,1.25,1]})",
      "this is not json",
      R"({"id": [7], "sigma": [1,1,1,1,1,1,1,"x"], "emission": [1,1,1,1,1,1,1,1], "from": [0,0,0], "to": [1,1,1]})",
      R"({"id": null, )" + good + "}",
  };
  std::string batch;
  for (const auto& l : lines) batch += l + "\n";
  const fs::path cases = s.file("bad.jsonl", batch);
  const CliRun r = integrate(s, "--rule auto --tol 1e-8 --batch '" + cases.string() + "'");
  EXPECT_EQ(r.status, 2);
  const auto out = r.lines();
  ASSERT_EQ(out.size(), lines.size()) << r.out;
  // Good lines answered, with the closed form I = ε/σ (1 - e^{-σ}) inside the bounds.
  const double exact = 0.5 * (1 - std::exp(-1.0));
  for (int i : {0, 8}) {
    const QJsonObject o = parse(out[i]);
    EXPECT_FALSE(o.contains("error")) << out[i];
    EXPECT_LE(o["lower"].toDouble(), exact);
    EXPECT_GE(o["upper"].toDouble(), exact);
  }
  EXPECT_EQ(parse(out[0])["id"].toInt(), 1);
  EXPECT_TRUE(parse(out[8])["id"].isNull());
  struct Expect {
    int line;
    QJsonValue id;
    const char* needle;
  };
  const Expect bad[] = {
      {1, QJsonValue("no-sigma"), "missing key \"sigma\""},
      {2, QJsonObject{{"k", QJsonArray{1, 2}}}, "expected 8"},
      {3, QJsonValue(), "line 4: not a JSON object"},  // NaN is not JSON
      {4, QJsonValue(5), "negative"},
      {5, QJsonValue(6), "outside the cell"},
      {6, QJsonValue(), "line 7: not a JSON object"},
      {7, QJsonArray{7}, "not a number"},
  };
  for (const Expect& e : bad) {
    const QJsonObject o = parse(out[e.line]);
    EXPECT_EQ(o["id"], e.id) << out[e.line];
    ASSERT_TRUE(o.contains("error")) << out[e.line];
    EXPECT_NE(o["error"].toString().toStdString().find(e.needle), std::string::npos) << out[e.line];
    EXPECT_EQ(o.size(), 2) << "an error line has only id and error: " << out[e.line];
  }
}

TEST(IntegrateCli, StdinAndSingleCase) {
  ScratchDir s{"integrate"};
  const auto refs = reference_lines();
  const fs::path one = s.file("one.jsonl", refs[0] + "\n\n");  // a blank line is not a case
  const CliRun piped = integrate(s, "--rule power --tol 1e-12 --batch -", one.string());
  ASSERT_EQ(piped.status, 0) << piped.err;
  ASSERT_EQ(piped.lines().size(), 1u);
  const QJsonObject ref = parse(refs[0]), via_stdin = parse(piped.lines()[0]);

  // The same case through --sigma/--emission/--from/--to.
  auto csv = [&](const char* key) {
    std::string t;
    for (const auto& v : ref[key].toArray()) {
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.17g", v.toDouble());
      if (!t.empty()) t += ',';
      t += buf;
    }
    return t;
  };
  const CliRun single =
      integrate(s, "--rule power --tol 1e-12 --sigma " + csv("sigma") + " --emission " +
                       csv("emission") + " --from " + csv("from") + " --to " + csv("to"));
  ASSERT_EQ(single.status, 0) << single.err;
  ASSERT_EQ(single.lines().size(), 1u);
  const QJsonObject o = parse(single.lines()[0]);
  EXPECT_EQ(o["lower"].toDouble(), via_stdin["lower"].toDouble());
  EXPECT_EQ(o["upper"].toDouble(), via_stdin["upper"].toDouble());
  EXPECT_TRUE(o["met"].toBool());
  expect_seventeen_digits(single.lines()[0]);
}

// Issue 18: σ = 1e308 never returned for trapezoid, simpson, power and auto. Every rule now
// answers at once, unmet, with bounds that hold (the exact value is about 1e-308).
TEST(IntegrateCli, HugeAbsorptionIsAnsweredUnmet) {
  ScratchDir s{"integrate"};
  const fs::path cases = s.file(
      "huge.jsonl",
      "{\"id\": 1, \"sigma\": [1e308,1e308,1e308,1e308,1e308,1e308,1e308,1e308], \"emission\": "
      "[1,1,1,1,1,1,1,1], \"from\": [0,0,0], \"to\": [1,1,1]}\n");
  for (const char* rule : {"pcb", "trapezoid", "simpson", "power", "auto"}) {
    const CliRun r =
        integrate(s, std::string("--rule ") + rule + " --tol 1e-6 --batch " + cases.string());
    ASSERT_EQ(r.status, 0) << rule << ": " << r.err;
    ASSERT_EQ(r.lines().size(), 1u) << rule;
    const QJsonObject o = parse(r.lines()[0]);
    EXPECT_FALSE(o["met"].toBool()) << rule << ": " << r.out;
    EXPECT_EQ(o["lower"].toDouble(), 0.0) << rule << ": " << r.out;
    EXPECT_TRUE(o["upper"].isDouble() && o["upper"].toDouble() >= 0) << rule << ": " << r.out;
    EXPECT_LE(o["estimate"].toDouble(), o["upper"].toDouble()) << rule << ": " << r.out;
  }
}

TEST(IntegrateCli, BadArgumentsExitTwoWithAMessage) {
  ScratchDir s{"integrate"};
  const std::string cell =
      " --sigma 1,1,1,1,1,1,1,1 --emission 1,1,1,1,1,1,1,1 --from 0,0,0 --to 1,1,1";
  const struct {
    std::string args, needle;
  } cases[] = {
      {"--rule simpsons --tol 1e-6" + cell, "rule"},
      {"--rule auto --tol -1" + cell, "--tol"},
      {"--rule auto --tol nan" + cell, "--tol"},
      {"--rule auto --tol 1e-6 --sigma 1,1,1 --emission 1,1,1,1,1,1,1,1 --from 0,0,0 --to 1,1,1",
       "8"},
      {"--rule auto --tol 1e-6 --sigma 1,1,1,1,1,1,1,-1 --emission 1,1,1,1,1,1,1,1 --from 0,0,0 "
       "--to 1,1,1",
       "negative"},
      {"--rule auto --tol 1e-6 --sigma 1,1,1,1,1,1,1,1 --emission 1,1,1,1,1,1,1,1 --from 0,0,0 "
       "--to 2,1,1",
       "outside"},
      {"--rule auto --tol 1e-6 --batch /nonexistent/cases.jsonl", "cannot open"},
  };
  for (const auto& c : cases) {
    const CliRun r = integrate(s, c.args);
    EXPECT_EQ(r.status, 2) << c.args;
    EXPECT_TRUE(r.out.empty()) << c.args << ": " << r.out;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << c.args << ": " << r.err;
  }
}

}  // namespace
}  // namespace echo4d::testing
