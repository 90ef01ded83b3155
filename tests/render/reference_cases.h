// The shared reference integrals (tests/data/cell_integrals.jsonl, 25 significant digits),
// parsed with Qt's JSON reader. Header-only because tests/render compiles only *_test.cpp.
#pragma once

#include <QByteArray>
#include <QFile>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <stdexcept>
#include <string>
#include <vector>

#include "tests/render/reference_integral.h"

namespace echo4d::test {

struct ReferenceCase {
  int id = 0;
  std::string family;
  ReferenceCell cell;
  std::string intensity, transparency;  // decimal strings, parsed as __float128 when compared
};

inline std::vector<ReferenceCase> load_reference_cases() {
  const QString path = QStringLiteral(ECHO4D_SOURCE_DIR "/tests/data/cell_integrals.jsonl");
  QFile file(path);
  if (!file.open(QIODevice::ReadOnly))
    throw std::runtime_error("cannot open " + path.toStdString());
  std::vector<ReferenceCase> out;
  while (!file.atEnd()) {
    const QByteArray line = file.readLine().trimmed();
    if (line.isEmpty()) continue;
    const QJsonObject o = QJsonDocument::fromJson(line).object();
    ReferenceCase c;
    c.id = o["id"].toInt();
    c.family = o["family"].toString().toStdString();
    auto fill = [&](const char* key, auto& dst) {
      const QJsonArray a = o[key].toArray();
      if (std::size_t(a.size()) != dst.size()) throw std::runtime_error(std::string("bad ") + key);
      for (std::size_t i = 0; i < dst.size(); ++i) dst[i] = a[int(i)].toDouble();
    };
    fill("sigma", c.cell.sigma);
    fill("emission", c.cell.emission);
    fill("from", c.cell.from);
    fill("to", c.cell.to);
    c.intensity = o["I"].toString().toStdString();
    c.transparency = o["T"].toString().toStdString();
    out.push_back(c);
  }
  return out;
}

}  // namespace echo4d::test
