// What every command-line test needs: a scratch folder removed afterwards, whole-file reads, and
// running the real echo4d binary with stdout and stderr captured. One copy for all CLI suites.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <QByteArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "tests/scratch_dir.h"

namespace echo4d::testing {

namespace fs = std::filesystem;

struct CliRun {
  int status = -1;  // exit status, -1 if the process did not exit normally (a crash)
  std::string out, err;
  std::vector<std::string> lines() const {
    std::vector<std::string> v;
    std::istringstream in(out);
    for (std::string l; std::getline(in, l);) v.push_back(l);
    return v;
  }
};

// Runs `echo4d ARGS [< stdin_file]` (ARGS is shell-quoted by the caller), capturing stdout and
// stderr in files in `logs` (removed afterwards).
inline CliRun run_echo4d(const std::string& args, const fs::path& logs,
                         const std::string& stdin_file = "") {
  static std::atomic<int> counter{0};
  const std::string tag = std::to_string(counter++);
  const fs::path out = logs / ("stdout" + tag + ".txt"), err = logs / ("stderr" + tag + ".txt");
  std::string command = std::string("'") + ECHO4D_BINARY + "' " + args;
  if (!stdin_file.empty()) command += " <'" + stdin_file + "'";
  command += " >'" + out.string() + "' 2>'" + err.string() + "'";
  const int raw = std::system(command.c_str());
  CliRun r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = read_file(out);
  r.err = read_file(err);
  std::error_code ignored;
  fs::remove(out, ignored);
  fs::remove(err, ignored);
  return r;
}

// A run of a command that answers one JSON object a line (`ray`), with stdout also parsed.
struct JsonCliRun : CliRun {
  std::vector<QJsonObject> objects;  // one per stdout line
};

// run_echo4d, then each stdout line parsed; a line that is not a JSON object fails the test (and
// stands as an empty object, so the line count still says how many lines were written).
inline JsonCliRun run_echo4d_json(const std::string& args, const fs::path& logs) {
  JsonCliRun r{run_echo4d(args, logs), {}};
  for (const std::string& line : r.lines()) {
    const QJsonDocument doc = QJsonDocument::fromJson(QByteArray::fromStdString(line));
    EXPECT_TRUE(doc.isObject()) << "not a JSON object: " << line;
    r.objects.push_back(doc.object());
  }
  return r;
}

// Single-quotes a path for the shell command line.
inline std::string quoted(const fs::path& p) {
  std::string q = "'";
  q += p.string();
  q += "'";
  return q;
}

}  // namespace echo4d::testing
