// One writer per run directory (io::DirectoryLock, taken by
// RunDirectory::create and open): a second writer fails at once naming
// the holder's PID, even with --overwrite, and touches no file; the lock
// goes with its holder, however it ends.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "cli_runner.hpp"
#include "posa/algo/run_dir.hpp"
#include "posa/core/error.hpp"
#include "posa/io/dir_lock.hpp"

namespace posa {
namespace {

namespace fs = std::filesystem;

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(RunDirectoryLock, ASecondWriterFailsNamingTheHolder) {
  const fs::path d = testing::fresh_dir("lock");
  {
    algo::RunDirectory first = algo::RunDirectory::create(d, false);
    std::ofstream(d / "checkpoint.posa") << "the first writer's";
    const std::string pid = std::to_string(::getpid());
    for (const bool overwrite : {false, true}) {
      const std::string e = error_of([&] { algo::RunDirectory::create(d, overwrite); });
      EXPECT_EQ(e, d.string() + " is being written by process " + pid +
                       " (one writer per run directory): wait for it, stop it or choose another "
                       "directory");
    }
    EXPECT_NE(
        error_of([&] { algo::RunDirectory::open(d); }).find("being written by process " + pid),
        std::string::npos);
    EXPECT_TRUE(fs::exists(d / "checkpoint.posa"));  // the overwrite touched nothing
  }
  // Released with its holder.
  EXPECT_NO_THROW(algo::RunDirectory::create(d, true));
  fs::remove_all(d);
}

// A holder writes its PID just after it takes the lock: a second writer that
// arrives in between waits for the PID instead of naming no one (a race seen
// when two posa train start together).
TEST(RunDirectoryLock, ASecondWriterWaitsForTheHoldersPid) {
  const fs::path d = testing::fresh_dir("lock-pid-race");
  fs::create_directories(d);
  const int fd = ::open((d / ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  ASSERT_GE(fd, 0);
  ASSERT_EQ(::flock(fd, LOCK_EX | LOCK_NB), 0);  // locked, no PID yet
  std::thread writes_pid([fd] {
    std::this_thread::sleep_for(std::chrono::milliseconds(40));
    ASSERT_EQ(::pwrite(fd, "4242", 4, 0), 4);
  });
  const std::string e = error_of([&] { io::DirectoryLock lock(d); });
  writes_pid.join();
  EXPECT_NE(e.find("is being written by process 4242 "), std::string::npos) << e;
  ::close(fd);
  // Released, and the file emptied by the holder's destructor.
  { io::DirectoryLock lock(d); }
  EXPECT_EQ(fs::file_size(d / ".lock"), 0u);
  fs::remove_all(d);
}

TEST(RunDirectoryLock, OverwriteRemovesEveryFileOfTheOldRun) {
  const fs::path d = testing::fresh_dir("overwrite-all");
  fs::create_directories(d / "tb");
  for (const char* f : {"checkpoint.posa", "progress.csv", "config.json", "eval.csv", "best.posa",
                        "tb/events.out.tfevents.1.host"})
    std::ofstream(d / f) << "old";
  algo::RunDirectory::create(d, true);
  for (const char* f :
       {"checkpoint.posa", "progress.csv", "config.json", "eval.csv", "best.posa", "tb"})
    EXPECT_FALSE(fs::exists(d / f)) << f;
  fs::remove_all(d);
}

TEST(RunDirectoryLock, ASecondPosaTrainOnARunningRunFails) {
  const fs::path d = testing::fresh_dir("lock-cli");
  const std::string train = "train --env Hopper-v4 --steps 2000000 --quiet --out " + d.string();
  const std::string pid_file = (d.string() + ".pid");
  // The first run in the background; its progress.csv shows it has started.
  testing::run_shell("(" + std::string(POSA_CLI_PATH) + " " + train + " & echo $! > " + pid_file +
                     ") > /dev/null 2>&1");
  for (int i = 0; i < 600 && !fs::exists(d / "progress.csv"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(fs::exists(d / "progress.csv"));
  std::string pid;
  std::ifstream(pid_file) >> pid;
  const auto second = testing::run_cli(train + " --overwrite");
  EXPECT_EQ(second.exit_code, 1);
  EXPECT_NE(second.output.find("is being written by process " + pid), std::string::npos)
      << second.output;
  const auto resume = testing::run_cli("train --resume " + d.string());
  EXPECT_NE(resume.output.find("is being written by process " + pid), std::string::npos)
      << resume.output;
  testing::run_shell("kill -9 " + pid + "; while kill -0 " + pid +
                     " 2>/dev/null; do sleep 0.05; done");
  // Killed: the kernel released its lock, and the run resumes.
  const auto after =
      testing::run_cli("train --resume " + d.string() + " --quiet", "timeout -s INT 3");
  EXPECT_EQ(after.output.find("is being written"), std::string::npos) << after.output;
  fs::remove_all(d);
  fs::remove(pid_file);
}

}  // namespace
}  // namespace posa
