// The pieces of the JSON Lines contracts (`echo4d integrate`, `echo4d ray`) every command writes
// the same way: numbers in round-trip precision, echoed ids, and the certified / uncertified
// result fields of one ray (docs/formats.md §4).
#pragma once

#include <QByteArray>
#include <QJsonValue>
#include <stdexcept>
#include <string>
#include <vector>

#include "render/amended.h"
#include "render/util/error.h"

namespace echo4d::cli {

// 17 significant digits: every double round-trips. JSON has no NaN nor infinity: a value that is
// not finite is written `null` (docs/formats.md §4 says what each field's null means).
std::string json_number(double v);

// Writes `text` to standard output and flushes it; a failed write (a full disk, a closed pipe)
// throws OutputError, so the command exits 1 with a message instead of losing results silently.
void write_stdout(const std::string& text);

// A JSON value (e.g. an echoed id) as compact text.
std::string json_text(const QJsonValue& value);
std::string json_string(const std::string& s);

// The fields after the id, starting with ", ": estimate, lower, upper, transparency,
// transparency_lower, transparency_upper, met, quadratures, segments.
std::string certified_ray_fields(const render::Amended& intensity,
                                 const render::Amended& transparency, bool met, long quadratures,
                                 long segments);
// ", estimate, transparency" of an uncertified method.
std::string uncertified_ray_fields(double intensity, double transparency);

// The lines of a batch file, or of standard input for "-". Throws InputError naming the file.
std::vector<QByteArray> read_batch_lines(const std::string& path, const std::string& what);

}  // namespace echo4d::cli
