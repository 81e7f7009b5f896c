// The output rules of util/files and the message rules of util/error: which names are
// temporaries of titanrl's, what a cleanup removes and restores, what a single-file output may
// replace, and how a value is shown in a one-line message.
#include "util/files.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "../test_util.h"
#include "util/error.h"

namespace titanrl {
namespace {

namespace fs = std::filesystem;

void Write(const std::string& path, const std::string& text) {
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream(path) << text;
}

std::string Read(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// A process id that no process has: a child that has exited and been reaped.
long DeadPid() {
  const pid_t child = fork();
  if (child == 0) _exit(0);
  int status = 0;
  waitpid(child, &status, 0);
  return child;
}

TEST(FilesTest, TemporaryNamesAreExactlyTheGeneratedOnes) {
  const auto file = ParseTemporaryName("report.html.titanrl-tmp-123-4");
  ASSERT_TRUE(file);
  EXPECT_EQ(file->kind, StaleTemporary::kFile);
  EXPECT_EQ(file->target, "report.html");
  EXPECT_EQ(file->pid, 123);
  const auto stage = ParseTemporaryName("e.titanrl-partial-77");
  ASSERT_TRUE(stage);
  EXPECT_EQ(stage->kind, StaleTemporary::kStage);
  EXPECT_EQ(stage->target, "e");
  const auto old = ParseTemporaryName("run.titanrl-old-9");
  ASSERT_TRUE(old);
  EXPECT_EQ(old->kind, StaleTemporary::kSetAside);
  const auto plot = ParseTemporaryName(".titanrl-plot-12-0.png");
  ASSERT_TRUE(plot);
  EXPECT_EQ(plot->kind, StaleTemporary::kPlot);
  for (const char* user :
       {"evaluation.tmp-77777", "eval.old-2023", "e.partial-1", "e.tmp-1-0", "e.titanrl-tmp-1",
        "e.titanrl-partial-1-2", "e.titanrl-old-0", "e.titanrl-tmp-99999999999999999999-0",
        "e.titanrl-old-abc", ".titanrl-plot-1-1.pdf", "e.TITANRL-OLD-1", ".titanrl-tmp-1-1",
        "x.titanrl-tmp-1-1 ", "titanrl-old-5"}) {
    EXPECT_FALSE(ParseTemporaryName(user)) << user;
  }
  // the name TemporarySibling makes parses back to its target and this process
  const auto mine = ParseTemporaryName(fs::path(TemporarySibling("/a/b/out.csv")).filename());
  ASSERT_TRUE(mine);
  EXPECT_EQ(mine->target, "out.csv");
  EXPECT_EQ(mine->pid, ::getpid());
}

TEST(FilesTest, CleanupRemovesOnlyDeadTemporariesOfItsTargetAndRestoresAnOnlyCopy) {
  testing::TempDir dir;
  const std::string d = dir.path();
  const long dead = DeadPid();
  const std::string pid = std::to_string(dead), live = std::to_string(::getpid());
  Write(d + "/e.titanrl-tmp-" + pid + "-0", "dead file temporary");
  Write(d + "/e.titanrl-partial-" + pid + "/x", "dead stage");
  Write(d + "/e.titanrl-tmp-" + live + "-0", "a live process's");
  Write(d + "/other.titanrl-tmp-" + pid + "-0", "another target's");
  Write(d + "/e.tmp-" + pid, "a user's file");
  Write(d + "/e.titanrl-old-" + pid + "/report.md", "the only copy");
  {
    testing::ExpectLogWarnings restored;  // "restored .../e from .../e.titanrl-old-PID"
    EXPECT_EQ(RemoveStaleTemporaries(d, "e"), 2);
  }
  EXPECT_FALSE(fs::exists(d + "/e.titanrl-tmp-" + pid + "-0"));
  EXPECT_FALSE(fs::exists(d + "/e.titanrl-partial-" + pid));
  EXPECT_TRUE(fs::exists(d + "/e.titanrl-tmp-" + live + "-0"));
  EXPECT_TRUE(fs::exists(d + "/other.titanrl-tmp-" + pid + "-0"));
  EXPECT_EQ(Read(d + "/e.tmp-" + pid), "a user's file");
  // the set-aside output had no target: it is back in place
  EXPECT_FALSE(fs::exists(d + "/e.titanrl-old-" + pid));
  EXPECT_EQ(Read(d + "/e/report.md"), "the only copy");
  // with the target in place, a set-aside copy is the superseded output and goes
  Write(d + "/e.titanrl-old-" + pid + "/report.md", "superseded");
  EXPECT_EQ(RemoveStaleTemporaries(d, "e"), 1);
  EXPECT_EQ(Read(d + "/e/report.md"), "the only copy");
  // without a target name: every dead temporary of the directory, nothing else
  EXPECT_EQ(RemoveStaleTemporaries(d), 1);
  EXPECT_FALSE(fs::exists(d + "/other.titanrl-tmp-" + pid + "-0"));
  EXPECT_TRUE(fs::exists(d + "/e.titanrl-tmp-" + live + "-0"));
  EXPECT_TRUE(fs::exists(d + "/e.tmp-" + pid));
}

TEST(FilesTest, SingleFileOutputsReplaceOnlyTheirOwnKind) {
  testing::TempDir dir;
  const std::string d = dir.path();
  const auto own = [](const std::string& path) { return FileStartsWith(path, "mine,"); };
  const auto writes = [&](const std::string& path) {
    WriteOutputFile(path, "--csv", "a CSV of mine", own,
                    [](std::ostream& out) { out << "mine,new\n"; });
  };
  writes(d + "/fresh.csv");  // a missing path
  EXPECT_EQ(Read(d + "/fresh.csv"), "mine,new\n");
  Write(d + "/empty.csv", "");
  writes(d + "/empty.csv");  // an empty file
  Write(d + "/earlier.csv", "mine,old\n");
  writes(d + "/earlier.csv");  // its own kind
  EXPECT_EQ(Read(d + "/earlier.csv"), "mine,new\n");
  Write(d + "/notes.txt", "my notes\n");
  ::mkfifo((d + "/fifo").c_str(), 0644);
  fs::create_directories(d + "/dir");
  fs::create_symlink(d + "/earlier.csv", d + "/link.csv");
  for (const char* name : {"notes.txt", "fifo", "dir", "link.csv", "missing/x.csv"}) {
    try {
      writes(d + "/" + name);
      ADD_FAILURE() << name << " was replaced";
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("--csv = " + d + "/" + name, 0), 0u) << e.what();
    }
  }
  EXPECT_EQ(Read(d + "/notes.txt"), "my notes\n");
  EXPECT_TRUE(fs::is_fifo(d + "/fifo"));
  EXPECT_TRUE(fs::is_symlink(d + "/link.csv"));
  EXPECT_TRUE(fs::is_directory(d + "/dir"));
  for (const auto& e : fs::directory_iterator(d)) {
    EXPECT_FALSE(ParseTemporaryName(e.path().filename())) << "left behind: " << e.path();
  }
}

TEST(ErrorTest, MessagesShowValuesOnOneLineOfUtf8) {
  EXPECT_EQ(PrintableText("a\nb\tc\rd"), "a\\nb\\tc\\rd");
  EXPECT_EQ(PrintableText(std::string("nul\0x", 5)), "nul\\x00x");
  EXPECT_EQ(PrintableText("\x01\x7f"), "\\x01\\x7f");
  EXPECT_EQ(PrintableText("ev_\xff\xfe"), "ev_\\xff\\xfe");
  EXPECT_EQ(PrintableText("t\xc3\xa4tan \xe3\x82\xbf"), "t\xc3\xa4tan \xe3\x82\xbf");  // kept
  EXPECT_EQ(PrintableText("\xc3"), "\\xc3");           // a truncated sequence
  EXPECT_EQ(PrintableText("\xc0\xaf"), "\\xc0\\xaf");  // an overlong '/'
  EXPECT_EQ(PrintableText("\xed\xa0\x80"), "\\xed\\xa0\\x80");  // a surrogate
  EXPECT_TRUE(IsValidUtf8("plain ascii and \xf0\x9f\x9a\x80"));
  EXPECT_FALSE(IsValidUtf8("\xf4\x90\x80\x80"));  // above U+10FFFF
  EXPECT_EQ(FieldMessage("--only-cases", std::string("1\n2"), "must be an integer"),
            "--only-cases = 1\\n2: must be an integer");
  EXPECT_EQ(FieldMessage("x", 0.1, "rule"), "x = 0.10000000000000001: rule");
  const std::string long_value(5000, '1');
  const std::string m = FieldMessage("override", long_value, "too long");
  EXPECT_LT(m.size(), 300u);
  EXPECT_NE(m.find("... (5000 bytes): too long"), std::string::npos) << m;
}

TEST(FilesTest, PathsWithANulByteOrNotUtf8AreRefused) {
  EXPECT_THROW(RequirePathText(std::string("policy.pt\0.txt", 14), "path"), InputError);
  EXPECT_THROW(RequirePathText("x_\xff.pt", "path"), InputError);
  EXPECT_NO_THROW(RequirePathText("models/t\xc3\xa4tan.pt", "path"));
  EXPECT_THROW(ReadTextFile(std::string("README.md\0x", 11), "--config"), InputError);
}

}  // namespace
}  // namespace titanrl
