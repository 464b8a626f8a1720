// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// @file
/// Writing a file atomically and durably: readers (ParaView, a restarted run) see the old file or
/// the new one, never half of one, also after a power cut; and the temporary files a killed run
/// leaves behind are removed by the next run.

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <mutex>
#include <ostream>
#include <set>
#include <streambuf>
#include <string>
#include <system_error>
#include <vector>

#if defined(__unix__) || defined(__APPLE__)
#define CONEFLOW_POSIX_FILES 1
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <unistd.h>
#endif

#include "coneflow/core/error.hpp"

namespace coneflow {
namespace detail {

/// The temporaries this process is writing right now, by their counter value n (the last part
/// of "<path>.tmp.<pid>.<n>"), so that remove_stale_temporaries() can tell a file of a killed
/// earlier run that had our pid (PID namespaces of containers restart at the same numbers) from
/// one another thread of this run is writing.
struct TemporaryRegistry {
  std::mutex mutex;
  std::set<unsigned long> live;
  unsigned long next = 0;
};

inline TemporaryRegistry& temporary_registry() {
  static TemporaryRegistry registry;
  return registry;
}

inline long current_pid() {
#ifdef CONEFLOW_POSIX_FILES
  return static_cast<long>(::getpid());
#else
  return 0;
#endif
}

/// Holds one counter value in the registry for the lifetime of one write.
class TemporaryTicket {
 public:
  TemporaryTicket() {
    auto& r = temporary_registry();
    std::lock_guard<std::mutex> lock(r.mutex);
    n_ = r.next++;
    r.live.insert(n_);
  }
  ~TemporaryTicket() {
    auto& r = temporary_registry();
    std::lock_guard<std::mutex> lock(r.mutex);
    r.live.erase(n_);
  }
  TemporaryTicket(const TemporaryTicket&) = delete;
  TemporaryTicket& operator=(const TemporaryTicket&) = delete;
  unsigned long n() const { return n_; }

 private:
  unsigned long n_ = 0;
};

/// Splits a file name "<base>.tmp.<pid>.<n>" (pid and n decimal digits); false if it is not one.
inline bool parse_temporary_name(const std::string& name, std::string& base, long& pid,
                                 unsigned long& n) {
  const std::size_t last = name.rfind('.');
  if (last == std::string::npos || last + 1 >= name.size()) return false;
  const std::size_t middle = last == 0 ? std::string::npos : name.rfind('.', last - 1);
  if (middle == std::string::npos || middle + 1 >= last) return false;
  static const std::string tag = ".tmp";
  if (middle < tag.size() + 1 || name.compare(middle - tag.size(), tag.size(), tag) != 0)
    return false;
  auto digits = [](const std::string& s, unsigned long long limit, unsigned long long& value) {
    if (s.empty() || s.size() > 19) return false;
    value = 0;
    for (char c : s) {
      if (c < '0' || c > '9') return false;
      value = value * 10 + static_cast<unsigned long long>(c - '0');
    }
    return value <= limit;
  };
  unsigned long long p = 0, k = 0;
  if (!digits(name.substr(middle + 1, last - middle - 1),
              static_cast<unsigned long long>(std::numeric_limits<long>::max()), p) ||
      !digits(name.substr(last + 1), std::numeric_limits<unsigned long>::max(), k))
    return false;
  base = name.substr(0, middle - tag.size());
  pid = static_cast<long>(p);
  n = static_cast<unsigned long>(k);
  return true;
}

/// True if the temporary of process `pid` with counter `n` can no longer be written by anyone:
/// our own pid but not one of our live writes (a killed earlier run that had the same pid), or
/// a process that does not exist. A pid that exists (perhaps reused by an unrelated process) is
/// kept: a leftover that survives is clutter, a removed live temporary would fail a write.
inline bool temporary_is_stale(long pid, unsigned long n) {
  if (pid == current_pid()) {
    auto& r = temporary_registry();
    std::lock_guard<std::mutex> lock(r.mutex);
    return r.live.count(n) == 0;
  }
#ifdef CONEFLOW_POSIX_FILES
  // pid 0 or a value pid_t cannot hold was not written by a POSIX run of ours (kill(0, 0) would
  // probe our own process group, not a process).
  if (pid <= 0 || pid > static_cast<long>(std::numeric_limits<pid_t>::max())) return true;
  return ::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
#else
  return false;  // no portable liveness test: keep
#endif
}

inline std::string errno_text(int error) { return std::system_category().message(error); }

#ifdef CONEFLOW_POSIX_FILES
/// A stream buffer that writes to a POSIX file descriptor (so that the file can be fsync'ed,
/// which std::ofstream cannot do) and remembers the first error instead of hiding it.
class FdOutBuffer : public std::streambuf {
 public:
  explicit FdOutBuffer(int fd) : fd_(fd), buffer_(1 << 16) {
    setp(buffer_.data(), buffer_.data() + buffer_.size());
  }
  /// errno of the first failed write, 0 if none.
  int error() const { return error_; }

 protected:
  int_type overflow(int_type c) override {
    if (!drain()) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    if (n <= epptr() - pptr()) {
      traits_type::copy(pptr(), s, static_cast<std::size_t>(n));
      pbump(static_cast<int>(n));
      return n;
    }
    // Large blocks (the arrays of a checkpoint) go straight to the file, not through the buffer.
    if (!drain() || !write_all(s, static_cast<std::size_t>(n))) return 0;
    return n;
  }
  int sync() override { return drain() ? 0 : -1; }

 private:
  bool drain() {
    const std::size_t n = static_cast<std::size_t>(pptr() - pbase());
    setp(buffer_.data(), buffer_.data() + buffer_.size());
    return write_all(buffer_.data(), n);
  }
  bool write_all(const char* p, std::size_t n) {
    if (error_) return false;
    while (n > 0) {
      const ssize_t w = ::write(fd_, p, n);
      if (w < 0) {
        if (errno == EINTR) continue;
        error_ = errno;
        return false;
      }
      p += w;
      n -= static_cast<std::size_t>(w);
    }
    return true;
  }

  int fd_;
  std::vector<char> buffer_;
  int error_ = 0;
};
#endif

}  // namespace detail

/// Writes `path` by calling `write` on a stream to a temporary file next to it
/// ("<path>.tmp.<pid>.<n>"), flushing it to the disk (fsync), checking that every write and the
/// close succeeded, renaming it over `path` (atomic on POSIX file systems) and flushing the
/// directory, so that after a crash or power cut `path` is the old file or the complete new one.
/// If `write` throws (the exception is passed on) or any step fails (Error naming `path` and the
/// system's reason, e.g. "No space left on device"), the temporary is removed and an existing
/// `path` is left untouched. One exception: if only the final flush of the directory fails, the
/// new file is already in place and the Error says so.
inline void write_file_atomically(const std::string& path,
                                  const std::function<void(std::ostream&)>& write) {
  detail::TemporaryTicket ticket;
  const std::string tmp = detail::concat(path, ".tmp.", detail::current_pid(), ".", ticket.n());
#ifdef CONEFLOW_POSIX_FILES
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0)
    throw Error(detail::concat("cannot create '", tmp, "' (writing '", path,
                               "'): ", detail::errno_text(errno)));
  auto discard = [&]() {
    if (fd >= 0) ::close(fd);
    fd = -1;
    ::unlink(tmp.c_str());
  };
  auto fail = [&](const char* step, int error) {
    discard();
    throw Error(detail::concat("writing '", path, "' failed (", step, ": ", detail::errno_text(error),
                               "); '", path, "' unchanged"));
  };
  {
    detail::FdOutBuffer buffer(fd);
    std::ostream out(&buffer);
    try {
      write(out);
      out.flush();
    } catch (...) {
      discard();
      throw;
    }
    if (buffer.error()) fail("write", buffer.error());
    if (!out) fail("stream", EIO);
  }
  if (::fsync(fd) != 0) fail("fsync", errno);
  const int closed = ::close(fd);
  fd = -1;
  if (closed != 0) fail("close", errno);
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int error = errno;
    ::unlink(tmp.c_str());
    throw Error(detail::concat("cannot rename '", tmp, "' to '", path,
                               "': ", detail::errno_text(error), "; '", path, "' unchanged"));
  }
  // The rename is durable only once the directory entry is on the disk. A directory we may not
  // open for reading, or a file system without directory fsync (EINVAL), cannot be flushed: the
  // rename stands, as it would without this step.
  std::string directory = std::filesystem::path(path).parent_path().string();
  if (directory.empty()) directory = ".";
  const int dir = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    const int synced = ::fsync(dir);
    const int error = errno;
    ::close(dir);
    if (synced != 0 && error != EINVAL && error != EROFS)
      throw Error(detail::concat("'", path, "' was written, but flushing its directory '", directory,
                                 "' failed (", detail::errno_text(error),
                                 "): after a power cut it may be the old file"));
  }
#else
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(detail::concat("cannot create '", tmp, "' (writing '", path, "')"));
    try {
      write(out);
      out.flush();
    } catch (...) {
      out.close();
      std::remove(tmp.c_str());
      throw;
    }
    out.close();
    if (!out) {
      std::remove(tmp.c_str());
      throw Error(detail::concat("writing '", path, "' failed (disk full?); '", path, "' unchanged"));
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    throw Error(detail::concat("cannot rename '", tmp, "' to '", path, "'"));
  }
#endif
}

/// Removes the temporary files that write_file_atomically() calls of killed runs left behind
/// ("<name>.tmp.<pid>.<n>"), and returns how many it removed. Given a directory, it looks at
/// every file of that pattern in it; given a file path (existing or not), only at that file's
/// temporaries ("<path>.tmp.<pid>.<n>"). A temporary is removed only if no one can be writing
/// it: its process no longer exists, or it carries this process's pid but is not one of this
/// process's writes in progress (a killed earlier run with the same pid, as in containers).
/// Temporaries of a live process (another run writing into the same directory) are kept; so is
/// a leftover whose pid was reused by an unrelated process (harmless clutter). Errors (a missing
/// or unreadable directory, a file that cannot be removed) are not raised: the clean-up must
/// never stop a run. Call it once where a run starts writing (PvdWriter's constructor and
/// read_checkpoint() do; a driver that writes other files should call it on its output directory).
inline std::size_t remove_stale_temporaries(const std::string& directory_or_path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path directory(directory_or_path);
  std::string only_base;  // empty: every temporary in the directory
  if (!fs::is_directory(directory, ec)) {
    only_base = directory.filename().string();
    if (only_base.empty()) return 0;
    directory = directory.parent_path();
    if (directory.empty()) directory = ".";
  }
  std::vector<fs::path> stale;
  fs::directory_iterator it(directory, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    std::error_code type_ec;
    if (!it->is_regular_file(type_ec)) continue;
    std::string base;
    long pid = 0;
    unsigned long n = 0;
    if (!detail::parse_temporary_name(it->path().filename().string(), base, pid, n)) continue;
    if (!only_base.empty() && base != only_base) continue;
    if (detail::temporary_is_stale(pid, n)) stale.push_back(it->path());
  }
  std::size_t removed = 0;
  for (const fs::path& p : stale) {
    std::error_code remove_ec;
    if (fs::remove(p, remove_ec)) ++removed;
  }
  return removed;
}

}  // namespace coneflow
