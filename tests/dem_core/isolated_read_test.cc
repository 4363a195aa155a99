// Reads in a child process (isolated_read.hpp): what the child read comes
// back intact; a child that crashes, hangs, runs out of memory or refuses
// the file gives one InputError naming the file, and the caller goes on.
#include "tribo/dem/isolated_read.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

namespace tribo::dem {
namespace {

// A small file to stand for the untrusted input (the reads below never open it).
class IsolatedRead : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = (std::filesystem::temp_directory_path() / ("tribocal_isolated_" + std::to_string(::getpid()) + ".h5")).string();
    std::ofstream(path_) << "not really HDF5";
  }
  void TearDown() override { std::filesystem::remove(path_); }
  std::string Message(const std::function<std::string()>& read, double timeout_s = 0) {
    try {
      ReadInChildProcess(path_, "test file", read, timeout_s);
    } catch (const InputError& e) {
      return e.what();
    }
    ADD_FAILURE() << "no InputError";
    return {};
  }
  std::string path_;
};

TEST_F(IsolatedRead, HandsBackWhatTheChildReadAndRunsItInAnotherProcess) {
  const pid_t parent = ::getpid();
  bool ran_here = false;
  const std::string bytes = ReadInChildProcess(path_, "test file", [&] {
    ran_here = true;  // set in the child's copy of the caller's memory
    ByteWriter w;
    w.String(std::to_string(::getpid()));
    w.Array(std::vector<double>{1.5, -2.0, 1e300});
    w.Strings({"a", "", std::string(100000, 'x')});  // more than a pipe holds at once
    return w.Take();
  });
  EXPECT_FALSE(ran_here);
  ByteReader r(bytes, path_);
  EXPECT_NE(r.String(), std::to_string(parent));
  EXPECT_EQ(r.Array<double>(), (std::vector<double>{1.5, -2.0, 1e300}));
  const std::vector<std::string> texts = r.Strings();
  ASSERT_EQ(texts.size(), 3u);
  EXPECT_EQ(texts[2].size(), 100000u);
  EXPECT_TRUE(r.AtEnd());
}

TEST_F(IsolatedRead, TheChildsRefusalIsRethrownWithItsMessage) {
  EXPECT_EQ(Message([]() -> std::string { throw InputError("t.h5: dataset /rh_percent must hold numbers"); }),
            "t.h5: dataset /rh_percent must hold numbers");
}

TEST_F(IsolatedRead, AChildThatCrashesIsOneErrorNamingTheFile) {
  const std::string m = Message([]() -> std::string {
    std::raise(SIGSEGV);
    return {};
  });
  EXPECT_NE(m.find(path_ + ": cannot read the test file: "), std::string::npos) << m;
  EXPECT_NE(m.find("killed by signal " + std::to_string(SIGSEGV)), std::string::npos) << m;
  EXPECT_NE(m.find("damaged"), std::string::npos) << m;
}

TEST_F(IsolatedRead, AChildThatHangsIsStoppedAtTheTimeout) {
  const std::string m = Message(
      []() -> std::string {
        std::this_thread::sleep_for(std::chrono::seconds(600));
        return {};
      },
      0.5);
  EXPECT_NE(m.find("did not finish reading it in 0.5 s"), std::string::npos) << m;
}

TEST_F(IsolatedRead, AChildOutOfMemoryIsOneError) {
  const std::string m = Message([]() -> std::string {
    std::vector<char> huge(std::size_t{1} << 46);  // 64 TiB
    return std::string(huge.begin(), huge.begin() + 1);
  });
  EXPECT_NE(m.find("more memory than the reading process may use"), std::string::npos) << m;
}

TEST_F(IsolatedRead, OtherExceptionsOfTheChildBecomeAnInputError) {
  const std::string m = Message([]() -> std::string { throw std::runtime_error("odd"); });
  EXPECT_EQ(m, path_ + ": cannot read the test file: odd");
}

TEST_F(IsolatedRead, CanBeTurnedOffForADebugger) {
  ::setenv("TRIBOCAL_ISOLATED_READ", "off", 1);
  bool ran_here = false;
  ReadInChildProcess(path_, "test file", [&] {
    ran_here = true;
    return std::string();
  });
  ::unsetenv("TRIBOCAL_ISOLATED_READ");
  EXPECT_TRUE(ran_here);
}

TEST_F(IsolatedRead, AMissingFileIsLeftToTheReadItself) {
  bool ran_here = false;
  ReadInChildProcess(path_ + ".missing", "test file", [&] {
    ran_here = true;
    return std::string();
  });
  EXPECT_TRUE(ran_here);
}

TEST(ByteReader, RefusesTruncatedOrOverlongData) {
  ByteWriter w;
  w.String("name");
  w.Array(std::vector<std::uint32_t>{1, 2, 3});
  const std::string bytes = w.Take();
  for (std::size_t cut = 0; cut < bytes.size(); ++cut) {
    ByteReader r(std::string_view(bytes).substr(0, cut), "f.h5");
    EXPECT_THROW(
        {
          r.String();
          r.Array<std::uint32_t>();
        },
        InputError)
        << cut;
  }
  // A count claiming more than the bytes left.
  ByteWriter liar;
  liar.Count(std::uint64_t{1} << 62);
  const std::string lie = liar.Take();
  ByteReader r(lie, "f.h5");
  EXPECT_THROW(r.Array<double>(), InputError);
  ByteReader s(lie, "f.h5");
  EXPECT_THROW(s.Strings(), InputError);
}

}  // namespace
}  // namespace tribo::dem
