#include "render/util/atomic_file.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cstring>
#include <fstream>
#include <mutex>
#include <random>
#include <system_error>

#include "render/util/error.h"

namespace echo4d {
namespace fs = std::filesystem;

namespace {

std::mutex g_fault_mutex;
std::function<void(int)> g_rename_fault;

void before_rename(int step) {
  std::function<void(int)> fault;
  {
    std::lock_guard lock(g_fault_mutex);
    fault = g_rename_fault;
  }
  if (fault) fault(step);
}

// The name without its directory: what temporary_sibling puts between "." and ".tmp".
std::string stem_of(const fs::path& path) {
  return path.stem().string();
}

// If `name` is a temporary of a target with this stem and extension, its PID; else 0.
long temporary_pid(const std::string& name, const std::string& stem, const std::string& ext) {
  const std::string prefix = "." + stem + ".tmp";
  if (name.size() <= prefix.size() + ext.size() || name.rfind(prefix, 0) != 0) return 0;
  if (!ext.empty() && name.compare(name.size() - ext.size(), ext.size(), ext) != 0) return 0;
  const char* first = name.data() + prefix.size();
  const char* last = name.data() + name.size() - ext.size();
  long pid = 0;
  const auto [end, error] = std::from_chars(first, last, pid);
  // After the PID: "-<counter>-<random>" (older names: "-<counter>").
  if (error != std::errc() || end == last || *end != '-' || pid <= 0) return 0;
  for (const char* c = end; c != last; ++c)
    if (*c != '-' && !std::isxdigit(static_cast<unsigned char>(*c))) return 0;
  return pid;
}

bool process_is_gone(long pid) {
  return ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

fs::path resolved(const fs::path& p) {
  std::error_code ec;
  fs::path r = fs::weakly_canonical(fs::absolute(p, ec), ec);
  if (r.has_parent_path() && r.filename().empty()) r = r.parent_path();  // a trailing separator
  return r;
}

// The temporaries being filled, for the signal handler: fixed slots (no allocation, no lock in
// the handler). A slot is claimed (kClaimed), its path copied, then published (kActive).
constexpr int kSlots = 32;
constexpr std::size_t kPathBytes = 4096;
enum SlotState : int { kFree = 0, kClaimed = 1, kActive = 2 };
std::atomic<int> g_slot_state[kSlots];
char g_slot_path[kSlots][kPathBytes];

// Registers `path` for removal on a signal while it lives (RAII). A path too long for a slot, or
// more than kSlots at once, is simply not registered (the stale clean-up still removes it later).
class ActiveTemporary {
 public:
  explicit ActiveTemporary(const fs::path& path) {
    const std::string text = fs::absolute(path).string();
    if (text.size() >= kPathBytes) return;
    for (int i = 0; i < kSlots; ++i) {
      int expected = kFree;
      if (!g_slot_state[i].compare_exchange_strong(expected, kClaimed)) continue;
      std::memcpy(g_slot_path[i], text.c_str(), text.size() + 1);
      g_slot_state[i].store(kActive);
      slot_ = i;
      return;
    }
  }
  ~ActiveTemporary() {
    if (slot_ >= 0) g_slot_state[slot_].store(kFree);
  }
  ActiveTemporary(const ActiveTemporary&) = delete;
  ActiveTemporary& operator=(const ActiveTemporary&) = delete;

 private:
  int slot_ = -1;
};

// Only async-signal-safe calls: _Fork, execv, _exit, waitpid, signal, raise.
extern "C" void remove_temporaries_and_die(int sig) {
  for (int i = 0; i < kSlots; ++i) {
    if (g_slot_state[i].load() != kActive) continue;
    const pid_t child = ::_Fork();
    if (child == 0) {
      char rm[] = "/bin/rm", flags[] = "-rf", end_of_options[] = "--";
      char* argv[] = {rm, flags, end_of_options, g_slot_path[i], nullptr};
      ::execv(rm, argv);
      ::_exit(127);
    }
    if (child > 0) ::waitpid(child, nullptr, 0);
  }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

}  // namespace

void remove_temporaries_on_signal() {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction action {};
    action.sa_handler = remove_temporaries_and_die;
    sigemptyset(&action.sa_mask);
    // Further signals wait while the handler removes the temporaries.
    for (int other : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&action.sa_mask, other);
    ::sigaction(sig, &action, nullptr);
  }
}

fs::path temporary_sibling(const fs::path& path) {
  static std::atomic<unsigned> counter{0};
  static const unsigned salt = std::random_device{}();
  fs::path parent = path.parent_path();
  if (parent.empty()) parent = ".";
  const unsigned n = counter++;
  char random[16];
  // Mixed with the counter so that two calls never share the suffix.
  const auto end = std::to_chars(random, random + sizeof random, salt ^ (n * 2654435761u), 16).ptr;
  // Keep the extension last: several writers (OpenCV, OpenEXR) pick the format from it.
  // Built with appends: GCC 12 reports a false -Wrestrict for chained operator+ here.
  std::string name = ".";
  name += stem_of(path);
  name += ".tmp";
  name += std::to_string(::getpid());
  name += "-";
  name += std::to_string(n);
  name += "-";
  name.append(random, end);
  name += path.extension().string();
  return parent / name;
}

int remove_stale_temporaries(const fs::path& path) {
  fs::path parent = path.parent_path();
  if (parent.empty()) parent = ".";
  const std::string stem = stem_of(path), ext = path.extension().string();
  std::error_code ec;
  int removed = 0;
  fs::directory_iterator it(parent, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    const long pid = temporary_pid(it->path().filename().string(), stem, ext);
    if (pid == 0 || !process_is_gone(pid)) continue;
    std::error_code ignored;
    if (fs::remove_all(it->path(), ignored) > 0) ++removed;
  }
  return removed;
}

bool is_same_or_inside(const fs::path& inner, const fs::path& outer) {
  const fs::path a = resolved(inner), b = resolved(outer);
  const auto [ai, bi] = std::mismatch(a.begin(), a.end(), b.begin(), b.end());
  return bi == b.end();
}

void check_output_apart(const fs::path& out, std::span<const fs::path> inputs,
                        const std::string& option) {
  for (const fs::path& in : inputs) {
    if (in.empty()) continue;
    if (is_same_or_inside(in, out))
      throw InputError(out.string() + ": the output folder contains the input " + in.string() +
                       "; choose another " + option + " (inputs are never modified)");
    std::error_code ec;
    if (fs::is_directory(in, ec) && is_same_or_inside(out, in))
      throw InputError(out.string() + ": the output folder lies inside the input folder " +
                       in.string() + "; choose another " + option + " (inputs are never modified)");
  }
}

fs::path previous_output_name(const fs::path& path) {
  fs::path p = path;
  p += ".echo4d-previous";
  return p;
}

void write_file_atomically(const fs::path& path,
                           const std::function<void(const fs::path& tmp)>& write) {
  remove_stale_temporaries(path);
  const fs::path tmp = temporary_sibling(path);
  const ActiveTemporary active(tmp);
  try {
    write(tmp);
    if (!fs::exists(tmp)) throw InternalError("writer produced no file for " + path.string());
    fs::rename(tmp, path);
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void write_text_atomically(const fs::path& path, const std::string& contents) {
  write_file_atomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string() + ": cannot open for writing");
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
    out.close();
    if (!out) throw InputError(path.string() + ": write failed (disk full?)");
  });
}

void write_directory_atomically(const fs::path& path,
                                const std::function<void(const fs::path& tmp)>& fill) {
  std::error_code ignored;
  const fs::path previous = previous_output_name(path);
  // An earlier run that died during its swap: restore the previous output if the new one never
  // reached `path`, else drop it (the swap had completed but for the removal).
  if (fs::exists(previous, ignored)) {
    if (!fs::exists(path, ignored))
      fs::rename(previous, path);
    else
      fs::remove_all(previous, ignored);
  }
  remove_stale_temporaries(path);
  const fs::path tmp = temporary_sibling(path);
  const ActiveTemporary active(tmp);
  try {
    if (!fs::create_directory(tmp))  // never an existing folder's leftovers
      throw InternalError(tmp.string() + ": temporary folder exists already");
    fill(tmp);
    if (fs::exists(path)) {
      // At every instant a complete output sits at `path` or, between the two renames, at
      // `previous`, where the next run finds it.
      before_rename(1);
      fs::rename(path, previous);
      try {
        before_rename(2);
        fs::rename(tmp, path);
      } catch (...) {
        fs::rename(previous, path, ignored);
        throw;
      }
      fs::remove_all(previous, ignored);
    } else {
      before_rename(2);
      fs::rename(tmp, path);
    }
  } catch (...) {
    fs::remove_all(tmp, ignored);
    throw;
  }
}

namespace fault_injection {
void set_rename_fault(std::function<void(int step)> fault) {
  std::lock_guard lock(g_fault_mutex);
  g_rename_fault = std::move(fault);
}
}  // namespace fault_injection

}  // namespace echo4d
