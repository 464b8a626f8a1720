// write_file_atomically: a failed write (missing directory, target that is a directory, a
// writer that throws, a disk that fills up mid-file) leaves the old file and no temporary;
// remove_stale_temporaries() removes exactly the temporaries no live writer owns.
#include <doctest/doctest.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "coneflow/io/atomic_file.hpp"
#include "coneflow/io/pvd_writer.hpp"

using namespace coneflow;

namespace {

namespace afs = std::filesystem;

afs::path atomic_test_dir(const std::string& name) {
  const afs::path d = afs::temp_directory_path() /
                      ("coneflow_atomic_test_" + std::to_string(::getpid()) + "_" + name);
  afs::remove_all(d);
  afs::create_directories(d);
  return d;
}

std::string atomic_read(const afs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void atomic_put(const afs::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

// File names in `d` that look like our temporaries ("<name>.tmp.<pid>.<n>").
std::vector<std::string> temporaries_in(const afs::path& d) {
  std::vector<std::string> out;
  for (const auto& e : afs::directory_iterator(d)) {
    std::string base;
    long pid = 0;
    unsigned long n = 0;
    if (detail::parse_temporary_name(e.path().filename().string(), base, pid, n))
      out.push_back(e.path().filename().string());
  }
  return out;
}

// A pid that certainly named a process once and names none now: a child that has exited and
// been reaped (the kernel hands pids out in increasing order, so it is not reused this soon).
long dead_pid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  return static_cast<long>(child);
}

// Limits the size of any file this process writes (RLIMIT_FSIZE), as a full disk would: a
// write() past the limit fails with EFBIG. SIGXFSZ, which would kill the process, is ignored.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    ::getrlimit(RLIMIT_FSIZE, &old_);
    old_handler_ = std::signal(SIGXFSZ, SIG_IGN);
    rlimit now = old_;
    now.rlim_cur = bytes;
    ::setrlimit(RLIMIT_FSIZE, &now);
  }
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &old_);
    std::signal(SIGXFSZ, old_handler_);
  }

 private:
  rlimit old_{};
  void (*old_handler_)(int) = nullptr;
};

}  // namespace

TEST_CASE("write_file_atomically: a failed write leaves the old file and no temporary") {
  const afs::path dir = atomic_test_dir("fail");
  const std::string path = (dir / "out.txt").string();
  atomic_put(path, "old contents\n");

  SUBCASE("the writer throws: its exception passes, the old file stays") {
    CHECK_THROWS_AS(write_file_atomically(path,
                                          [](std::ostream& out) {
                                            out << "half of the new";
                                            throw std::runtime_error("writer gave up");
                                          }),
                    std::runtime_error);
  }
  SUBCASE("the disk fills up in the middle of the file") {
    // 1 MiB against a 64 KiB limit: the failure comes from a write() in the middle of the file,
    // not from the open. Without the check of every write the rename would install a file cut
    // at 64 KiB.
    std::string message;
    {
      FileSizeLimit limit(64 * 1024);
      try {
        write_file_atomically(path, [](std::ostream& out) {
          const std::string line(1023, 'x');
          for (int k = 0; k < 1024; ++k) out << line << '\n';
        });
      } catch (const Error& e) {
        message = e.what();
      }
    }
    INFO(message);
    CHECK(message.find(path) != std::string::npos);
    CHECK(message.find("File too large") != std::string::npos);
    CHECK(message.find("unchanged") != std::string::npos);
  }
  SUBCASE("the target is a directory: the rename fails") {
    const afs::path sub = dir / "sub";
    afs::create_directories(sub);
    CHECK_THROWS_WITH_AS(write_file_atomically(sub.string(), [](std::ostream& out) { out << "x"; }),
                         doctest::Contains("cannot rename"), Error);
    CHECK(afs::is_directory(sub));
  }
  SUBCASE("the directory does not exist") {
    const std::string missing = (dir / "no_such_dir" / "out.txt").string();
    CHECK_THROWS_WITH_AS(write_file_atomically(missing, [](std::ostream& out) { out << "x"; }),
                         doctest::Contains(missing.c_str()), Error);
  }
  CHECK(atomic_read(path) == "old contents\n");
  CHECK(temporaries_in(dir).empty());

  // And a write that succeeds replaces the file completely.
  write_file_atomically(path, [](std::ostream& out) { out << "new\n"; });
  CHECK(atomic_read(path) == "new\n");
  CHECK(temporaries_in(dir).empty());
  afs::remove_all(dir);
}

TEST_CASE("remove_stale_temporaries: only temporaries that no live writer owns are removed") {
  const afs::path dir = atomic_test_dir("stale");
  const long dead = dead_pid();
  const long self = static_cast<long>(::getpid());
  const std::string dead_a = "a.vtu.tmp." + std::to_string(dead) + ".0";
  const std::string dead_b = "b.vtu.tmp." + std::to_string(dead) + ".7";
  // Our pid but no write of ours: a killed earlier run that had the same pid (containers).
  const std::string own_old = "a.vtu.tmp." + std::to_string(self) + ".4000000000";
  const std::string live = "a.vtu.tmp.1.0";  // pid 1 exists: another run may be writing it
  const std::vector<std::string> others = {"a.vtu", "notes.tmp.txt", "a.vtu.tmp.x.1",
                                           "a.vtu.tmp.12", "a.vtu.tmp.12.", ".tmp.5.5"};
  for (const auto& n : {dead_a, dead_b, own_old, live}) atomic_put(dir / n, "partial");
  for (const auto& n : others) atomic_put(dir / n, "keep");

  // A file path: only that file's temporaries.
  CHECK(remove_stale_temporaries((dir / "a.vtu").string()) == 2);
  CHECK(!afs::exists(dir / dead_a));
  CHECK(!afs::exists(dir / own_old));
  CHECK(afs::exists(dir / dead_b));
  // The directory: every temporary in it; a second call finds nothing more.
  CHECK(remove_stale_temporaries(dir.string()) == 1);
  CHECK(!afs::exists(dir / dead_b));
  CHECK(remove_stale_temporaries(dir.string()) == 0);
  CHECK(afs::exists(dir / live));
  for (const auto& n : others) CHECK(afs::exists(dir / n));

  // A write in progress in this process is never taken for a leftover.
  const std::string target = (dir / "c.vtu").string();
  std::size_t removed_during_write = 99;
  write_file_atomically(target, [&](std::ostream& out) {
    out << "written";
    out.flush();
    removed_during_write = remove_stale_temporaries(dir.string());
  });
  CHECK(removed_during_write == 0);
  CHECK(atomic_read(target) == "written");

  // A PvdWriter (where a run's output starts) cleans its directory.
  atomic_put(dir / dead_a, "partial");
  PvdWriter series((dir / "run.pvd").string());
  CHECK(!afs::exists(dir / dead_a));
  // Missing directories and paths are not errors: the clean-up must never stop a run.
  CHECK(remove_stale_temporaries((dir / "nowhere").string()) == 0);
  CHECK(remove_stale_temporaries((dir / "nowhere" / "x.vtu").string()) == 0);
  afs::remove_all(dir);
}

TEST_CASE("parse_temporary_name accepts exactly <base>.tmp.<pid>.<n>") {
  std::string base;
  long pid = 0;
  unsigned long n = 0;
  REQUIRE(detail::parse_temporary_name("out.tmp.a.tmp.123.45", base, pid, n));
  CHECK(base == "out.tmp.a");
  CHECK(pid == 123);
  CHECK(n == 45);
  for (const char* bad : {"out.tmp.123", "out.tmp..45", "out.tmp.123.", "out.tmp.1x.2",
                          ".tmp.1.2", "out.tnp.1.2", "out.tmp.1.99999999999999999999", "tmp.1.2"})
    CHECK_MESSAGE(!detail::parse_temporary_name(bad, base, pid, n), bad);
}
