// ReadInChildProcess: fork, read in the child, hand the bytes back through a
// pipe, judge the child by its exit.
#include "tribo/dem/isolated_read.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <new>

#if defined(__SANITIZE_ADDRESS__)
#define TRIBO_ADDRESS_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define TRIBO_ADDRESS_SANITIZER 1
#endif
#endif
#ifdef TRIBO_ADDRESS_SANITIZER
#include <sanitizer/common_interface_defs.h>
#endif

namespace tribo::dem {

namespace {

// The first byte the child writes says how its read ended.
constexpr char kReadOk = 'O';
constexpr char kReadRefused = 'E';  // an InputError: its message follows
constexpr char kReadFailed = 'X';   // another exception: its message follows
constexpr char kOutOfMemory = 'M';
constexpr int kChildExit = 0;

bool WriteAll(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

// The child's address space at the fork, from /proc/self/statm (0 if unknown).
std::uint64_t AddressSpaceBytes() {
  std::ifstream statm("/proc/self/statm");
  std::uint64_t pages = 0;
  statm >> pages;
  return pages * static_cast<std::uint64_t>(::sysconf(_SC_PAGESIZE));
}

[[noreturn]] void RunChild(int out, const std::function<std::string()>& read, std::uint64_t file_bytes) {
  // A fault must end this process, not run the handlers the parent
  // installed (a fuzzer's or a debugger's), which assume they are the process.
  for (const int s : {SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT}) ::signal(s, SIG_DFL);
#ifdef TRIBO_ADDRESS_SANITIZER
  // The sanitizer still prints its report; the parent's callback (libFuzzer
  // writes its crash file there) is not this process's to run.
  __sanitizer_set_death_callback(nullptr);
#else
  // A damaged file may claim gigabytes; the child gets enough for any real
  // file. (Not under AddressSanitizer, which reserves terabytes of address
  // space for its shadow; there the allocator's own limit applies.)
  if (const std::uint64_t now = AddressSpaceBytes(); now > 0) {
    const std::uint64_t limit = now + (std::uint64_t{4} << 30) + 16 * file_bytes;
    const rlimit r{limit, limit};
    ::setrlimit(RLIMIT_AS, &r);
  }
#endif
  std::string message;
  char status = kReadOk;
  try {
    message = read();
  } catch (const InputError& e) {
    status = kReadRefused;
    message = e.what();
  } catch (const std::bad_alloc&) {
    status = kOutOfMemory;
    message.clear();
  } catch (const std::exception& e) {
    status = kReadFailed;
    message = e.what();
  } catch (...) {
    status = kReadFailed;
    message = "an unknown exception";
  }
  const bool written = WriteAll(out, &status, 1) && WriteAll(out, message.data(), message.size());
  ::close(out);
  // _exit: no atexit handlers or stdio buffers of the parent run twice.
  ::_exit(written ? kChildExit : 1);
}

std::string DescribeEnd(int status) {
  if (WIFSIGNALED(status)) {
    const int s = WTERMSIG(status);
    const char* name = ::strsignal(s);
    return "the process reading it was killed by signal " + std::to_string(s) + (name ? std::string(" (") + name + ")" : "");
  }
  if (WIFEXITED(status)) return "the process reading it exited with code " + std::to_string(WEXITSTATUS(status));
  return "the process reading it ended abnormally";
}

}  // namespace

std::string ReadInChildProcess(const std::string& path, const std::string& kind,
                               const std::function<std::string()>& read, double timeout_s) {
  if (const char* mode = std::getenv("TRIBOCAL_ISOLATED_READ"); mode && std::string(mode) == "off") return read();
  std::error_code ec;
  const std::uint64_t file_bytes = std::filesystem::file_size(path, ec);
  if (ec) return read();  // missing or unreadable: the read itself says so, without touching HDF5's parsers
  if (timeout_s <= 0) timeout_s = 30.0 + static_cast<double>(file_bytes) / 5e6;

  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return read();
  std::fflush(nullptr);  // what is buffered is written once, by this process
  const pid_t child = ::fork();
  if (child < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return read();
  }
  if (child == 0) {
    ::close(fds[0]);
    RunChild(fds[1], read, file_bytes);
  }
  ::close(fds[1]);

  const std::string where = path + ": cannot read the " + kind + ": ";
  std::string received;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  bool timed_out = false;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    pollfd p{fds[0], POLLIN, 0};
    const int ready = ::poll(&p, 1, static_cast<int>(std::min<long long>(left.count(), 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    char buffer[65536];
    const ssize_t n = ::read(fds[0], buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // end of the child's output
    received.append(buffer, static_cast<std::size_t>(n));
  }
  ::close(fds[0]);
  if (timed_out) ::kill(child, SIGKILL);
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  if (timed_out) {
    char seconds[32];
    std::snprintf(seconds, sizeof seconds, "%g", timeout_s);
    throw InputError(where + "the HDF5 library did not finish reading it in " + seconds +
                     " s (a damaged file can make it loop)");
  }
  const bool clean = WIFEXITED(status) && WEXITSTATUS(status) == kChildExit && !received.empty();
  if (!clean)
    throw InputError(where + DescribeEnd(status) +
                     "; the file is damaged or was not written by tribocal (HDF5 is not hardened against such files)");
  const char end = received[0];
  received.erase(0, 1);
  switch (end) {
    case kReadOk:
      return received;
    case kReadRefused:
      throw InputError(received);
    case kOutOfMemory:
      throw InputError(where + "reading it asked for more memory than the reading process may use (4 GiB plus 16 "
                       "times the file's size); the file is damaged");
    default:
      throw InputError(where + received);
  }
}

}  // namespace tribo::dem
