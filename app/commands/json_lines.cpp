#include "app/commands/json_lines.h"

#include <QFile>
#include <QJsonArray>
#include <QJsonDocument>
#include <QString>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "render/util/error.h"

namespace echo4d::cli {

std::string json_number(double v) {
  if (!std::isfinite(v)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void write_stdout(const std::string& text) {
  errno = 0;
  const std::size_t written = std::fwrite(text.data(), 1, text.size(), stdout);
  if (written != text.size() || std::fflush(stdout) != 0 || std::ferror(stdout))
    throw OutputError(std::string("cannot write the results to standard output (") +
                      (errno ? std::strerror(errno) : "write failed") + ")");
}

std::string json_text(const QJsonValue& value) {
  // QJsonDocument holds only arrays and objects: serialise [value] and strip the brackets.
  const QByteArray wrapped = QJsonDocument(QJsonArray{value}).toJson(QJsonDocument::Compact);
  return wrapped.mid(1, wrapped.size() - 2).toStdString();
}

std::string json_string(const std::string& s) {
  return json_text(QJsonValue(QString::fromStdString(s)));
}

std::string certified_ray_fields(const render::Amended& intensity,
                                 const render::Amended& transparency, bool met, long quadratures,
                                 long segments) {
  std::string out = ", \"estimate\": " + json_number(intensity.estimate);
  out += ", \"lower\": " + json_number(intensity.lower);
  out += ", \"upper\": " + json_number(intensity.upper);
  out += ", \"transparency\": " + json_number(transparency.estimate);
  out += ", \"transparency_lower\": " + json_number(transparency.lower);
  out += ", \"transparency_upper\": " + json_number(transparency.upper);
  out += ", \"met\": ";
  out += met ? "true" : "false";
  out += ", \"quadratures\": " + std::to_string(quadratures);
  out += ", \"segments\": " + std::to_string(segments);
  return out;
}

std::string uncertified_ray_fields(double intensity, double transparency) {
  std::string out = ", \"estimate\": " + json_number(intensity);
  out += ", \"transparency\": " + json_number(transparency);
  return out;
}

std::vector<QByteArray> read_batch_lines(const std::string& path, const std::string& what) {
  QFile file;
  if (path == "-") {
    if (!file.open(stdin, QIODevice::ReadOnly)) throw InputError("cannot read standard input");
  } else {
    if (const std::string problem = not_regular_file_problem(path); !problem.empty())
      throw InputError(path + ": the " + what + " " + problem + " (use - for standard input)");
    file.setFileName(QString::fromStdString(path));
    if (!file.open(QIODevice::ReadOnly)) throw InputError(path + ": cannot open the " + what);
  }
  std::vector<QByteArray> lines;
  while (!file.atEnd()) lines.push_back(file.readLine());
  return lines;
}

}  // namespace echo4d::cli
