// Errors that cross module boundaries, and checks that stay on in release builds.
//
// Bad input (a file, a manifest line, a command-line value) throws InputError: the command line
// turns it into a message on stderr and exit status 2. Anything else that escapes is an internal
// failure (exit status 1). ECHO4D_CHECK guards invariants in every build type, printing the
// operands, because a silently wrong certified bound is worse than a stopped program.
#pragma once

#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <string>

namespace echo4d {

// A problem with what the user gave us. The message names the file/line/field and the problem.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An output could not be written (a full disk, a closed pipe on standard output): exit status
// 1 with the message; the input was fine.
class OutputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Throws InputError "<path>: <what> is not a regular file (...)" if `path` exists and is a
// folder, FIFO, socket or device: opening a FIFO would block for ever, a device could be read
// for ever. A missing path passes: the caller's own open reports it.
void require_regular_file(const std::filesystem::path& path, const std::string& what);
// The same check for callers with their own error type: the problem in words, or "" if none.
std::string not_regular_file_problem(const std::filesystem::path& path);

// A broken invariant inside echo4d: a bug, never the user's fault.
class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

namespace detail {
[[noreturn]] void check_failed(const char* file, int line, const char* expr,
                               const std::string& detail);
}  // namespace detail

}  // namespace echo4d

// ECHO4D_CHECK(x) and ECHO4D_CHECK_MSG(x, stream-expression) throw InternalError on failure.
#define ECHO4D_CHECK(cond)                                                      \
  do {                                                                          \
    if (!(cond)) ::echo4d::detail::check_failed(__FILE__, __LINE__, #cond, ""); \
  } while (0)

#define ECHO4D_CHECK_MSG(cond, msg)                                                      \
  do {                                                                                   \
    if (!(cond)) {                                                                       \
      std::ostringstream echo4d_check_os_;                                               \
      echo4d_check_os_ << msg;                                                           \
      ::echo4d::detail::check_failed(__FILE__, __LINE__, #cond, echo4d_check_os_.str()); \
    }                                                                                    \
  } while (0)
