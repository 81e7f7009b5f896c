#include "util/files.h"

#include <fcntl.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>
#include <streambuf>

#include "util/error.h"

namespace titanrl {

std::string TemporarySibling(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + ".titanrl-tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
}

namespace {

// A buffered stream over a file descriptor that accepts every byte: the first failed write is
// remembered (with its errno) and later bytes are dropped, so a writer never sees the failure.
class GuardedFileBuf : public std::streambuf {
 public:
  explicit GuardedFileBuf(int fd) : fd_(fd) { setp(buffer_, buffer_ + sizeof(buffer_)); }
  int error() const { return error_; }
  void Flush() {
    Drain(pbase(), pptr() - pbase());
    setp(buffer_, buffer_ + sizeof(buffer_));
  }

 protected:
  int_type overflow(int_type ch) override {
    Flush();
    if (!traits_type::eq_int_type(ch, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(ch);
      pbump(1);
    }
    return traits_type::not_eof(ch);
  }
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    if (n >= static_cast<std::streamsize>(sizeof(buffer_))) {
      Flush();
      Drain(s, n);
      return n;
    }
    return std::streambuf::xsputn(s, n);
  }
  int sync() override {
    Flush();
    return 0;
  }

 private:
  void Drain(const char* data, std::streamsize n) {
    while (n > 0 && error_ == 0) {
      const ssize_t done = ::write(fd_, data, static_cast<std::size_t>(n));
      if (done < 0 && errno == EINTR) continue;
      if (done <= 0) {
        error_ = done < 0 ? errno : EIO;
        return;
      }
      data += done;
      n -= done;
    }
  }
  int fd_;
  int error_ = 0;
  char buffer_[1 << 16];
};

bool ProcessRuns(long pid) {
  return pid == ::getpid() || ::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH;
}

}  // namespace

void WriteGuarded(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    throw std::runtime_error("cannot open " + path + " for writing: " + std::strerror(errno));
  GuardedFileBuf buf(fd);
  std::ostream out(&buf);
  try {
    writer(out);
  } catch (...) {
    ::close(fd);
    throw;
  }
  buf.Flush();
  int error = buf.error();
  if (::close(fd) != 0 && error == 0) error = errno;
  if (error != 0) throw std::runtime_error("writing " + path + " failed: " + std::strerror(error));
}

void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  ReplaceAtomically(path, [&](const std::string& tmp) { WriteGuarded(tmp, writer); });
}

void RequireParentDirectory(const std::string& path, const std::string& flag) {
  const std::filesystem::path p(path);
  const std::filesystem::path parent =
      p.has_parent_path() ? p.parent_path() : std::filesystem::path(".");
  std::error_code ec;
  Require(!path.empty() && p.has_filename(), flag, path, "must name a file");
  Require(std::filesystem::is_directory(parent, ec), flag, path,
          "its directory " + parent.string() + " does not exist");
}

std::optional<StaleTemporary> ParseTemporaryName(const std::string& name) {
  // the names TemporarySibling, StagedDirectory and WriteFigure generate, and no others: a
  // user's "x.tmp-1" or "x.old-2023" is never taken for one. PIDs have at most 9 digits here
  // (Linux's pid_max is at most 2^22), so a longer number is not a PID of ours.
  static const std::regex kTemporary(
      R"(^(.+)\.titanrl-(tmp|partial|old)-([1-9][0-9]{0,8})(-[0-9]{1,9})?$)");
  static const std::regex kPlot(
      R"(^\.titanrl-plot-([1-9][0-9]{0,8})-[0-9]{1,9}\.(png|svg|gp|log)$)");
  std::smatch m;
  StaleTemporary t;
  if (std::regex_match(name, m, kTemporary)) {
    const std::string kind = m[2].str();
    // a file temporary has its counter, a staging or set-aside directory none
    if ((kind == "tmp") != m[4].matched) return std::nullopt;
    t.target = m[1].str();
    t.kind = kind == "tmp"       ? StaleTemporary::kFile
             : kind == "partial" ? StaleTemporary::kStage
                                 : StaleTemporary::kSetAside;
    t.pid = std::stol(m[3].str());
    return t;
  }
  if (std::regex_match(name, m, kPlot)) {
    t.kind = StaleTemporary::kPlot;
    t.pid = std::stol(m[1].str());
    return t;
  }
  return std::nullopt;
}

int RemoveStaleTemporaries(const std::string& dir, const std::string& target) {
  namespace fs = std::filesystem;
  int removed = 0;
  std::error_code ec;
  const fs::path base(dir.empty() ? "." : dir);
  std::vector<fs::path> names;
  for (fs::directory_iterator it(base, ec), end; !ec && it != end; it.increment(ec)) {
    names.push_back(it->path());
  }
  for (const fs::path& path : names) {
    const std::optional<StaleTemporary> t = ParseTemporaryName(path.filename().string());
    if (!t) continue;
    if (!target.empty() && (t->kind == StaleTemporary::kPlot || t->target != target)) continue;
    if (ProcessRuns(t->pid)) continue;
    std::error_code rm;
    if (t->kind == StaleTemporary::kSetAside &&
        !fs::exists(fs::symlink_status(base / t->target, rm))) {
      // its owner was killed between moving the previous output aside and moving the new one
      // in: this is the only copy of the previous output, so it goes back where it was
      fs::rename(path, base / t->target, rm);
      if (rm) {
        throw std::runtime_error("cannot restore " + path.string() + " to " +
                                 (base / t->target).string() + ": " + rm.message());
      }
      spdlog::warn("restored {} from {} (a killed titanrl left it set aside)",
                   (base / t->target).string(), path.string());
      continue;
    }
    fs::remove_all(path, rm);
    if (!rm) ++removed;
  }
  return removed;
}

bool FileStartsWith(const std::string& path, const std::string& prefix) {
  std::ifstream in(path, std::ios::binary);
  std::string head(prefix.size(), '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  return in.gcount() == static_cast<std::streamsize>(prefix.size()) && head == prefix;
}

void RequireReplaceableFile(const std::string& path, const std::string& flag,
                            const std::string& what,
                            const std::function<bool(const std::string& path)>& is_own) {
  namespace fs = std::filesystem;
  RequireParentDirectory(path, flag);
  std::error_code ec;
  const fs::file_status status = fs::symlink_status(path, ec);
  if (!fs::exists(status)) return;
  Require(!fs::is_symlink(status), flag, path,
          "is a symbolic link: an output file never replaces a link");
  Require(fs::is_regular_file(status), flag, path,
          "exists and is not a regular file (a directory, device, FIFO or socket): an output "
          "file replaces only " +
              what);
  Require(fs::file_size(path, ec) == 0 || is_own(path), flag, path,
          "holds a file that is not " + what + ": it is never replaced; choose another path");
}

void WriteOutputFile(const std::string& path, const std::string& flag, const std::string& what,
                     const std::function<bool(const std::string& path)>& is_own,
                     const std::function<void(std::ostream&)>& writer) {
  const std::filesystem::path p(path);
  RequireReplaceableFile(path, flag, what, is_own);
  RemoveStaleTemporaries(p.has_parent_path() ? p.parent_path().string() : ".",
                         p.filename().string());
  ReplaceAtomically(path, [&](const std::string& tmp) {
    WriteGuarded(tmp, writer);
    RequireReplaceableFile(path, flag, what, is_own);
  });
}

void StagedDirectory::RequireReplaceable(const std::string& target, const std::string& command,
                                         const std::string& flag) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::exists(fs::symlink_status(target, ec))) return;
  if (fs::is_symlink(fs::symlink_status(target, ec)) || !fs::is_directory(target, ec)) {
    throw InputError(FieldMessage(
        flag, target, "exists and is not a directory: an output directory never replaces a file"));
  }
  for (const char* precious :
       {"policy.pt", "best_policy.pt", "checkpoint.pt", ".titanrl-train.lock"}) {
    if (fs::exists(fs::path(target) / precious, ec)) {
      throw InputError(FieldMessage(
          flag, target,
          std::string("holds ") + precious +
              " (a policy or a training run): it is never replaced; choose another directory"));
    }
  }
  if (fs::is_empty(target, ec) || fs::exists(fs::path(target) / Marker(command), ec)) return;
  throw InputError(FieldMessage(flag, target,
                                "holds files that no titanrl " + command + " wrote (no " +
                                    Marker(command) + "): choose another directory"));
}

StagedDirectory::StagedDirectory(std::string target, std::string command, std::string flag)
    : target_(std::move(target)), command_(std::move(command)) {
  namespace fs = std::filesystem;
  while (target_.size() > 1 && target_.back() == '/') target_.pop_back();
  Require(
      !target_.empty() && target_ != "." && target_ != "/" && fs::path(target_).filename() != "..",
      flag, target_, "must name a directory to create or replace (not . , .. or /)");
  const fs::path parent =
      fs::path(target_).has_parent_path() ? fs::path(target_).parent_path() : fs::path(".");
  if (fs::is_directory(parent)) {
    // first, so that a previous output that a killed run left set aside is back in place
    RemoveStaleTemporaries(parent.string(), fs::path(target_).filename().string());
  }
  RequireReplaceable(target_, command_, flag);
  EnsureDirectory(parent.string(), flag);
  stage_ = target_ + ".titanrl-partial-" + std::to_string(::getpid());
  std::error_code ec;
  fs::remove_all(stage_, ec);
  fs::create_directory(stage_, ec);
  if (ec)
    throw InputError(
        FieldMessage(flag, target_,
                     "cannot create its staging directory " + stage_ + " (" + ec.message() + ")"));
}

StagedDirectory::~StagedDirectory() {
  if (committed_) return;
  std::error_code ec;
  std::filesystem::remove_all(stage_, ec);
}

void StagedDirectory::Commit() {
  namespace fs = std::filesystem;
  WriteTextAtomic(File(Marker(command_)), "titanrl " + command_ + "\n");
  const std::string old = target_ + ".titanrl-old-" + std::to_string(::getpid());
  std::error_code ec;
  fs::remove_all(old, ec);
  if (fs::exists(fs::symlink_status(target_, ec))) {
    fs::rename(target_, old, ec);
    if (ec) throw std::runtime_error("cannot move " + target_ + " aside: " + ec.message());
  }
  fs::rename(stage_, target_, ec);
  if (ec) {
    std::error_code back;
    if (fs::exists(old, back)) fs::rename(old, target_, back);
    throw std::runtime_error("cannot move " + stage_ + " to " + target_ + ": " + ec.message());
  }
  committed_ = true;
  fs::remove_all(old, ec);
}

void ReplaceAtomically(const std::string& path,
                       const std::function<void(const std::string&)>& write) {
  const std::string tmp = TemporarySibling(path);
  try {
    write(tmp);
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + ec.message());
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw;
  }
}

void WriteTextAtomic(const std::string& path, const std::string& text) {
  WriteFileAtomic(path, [&](std::ostream& out) { out << text; });
}

#ifndef TITANRL_SOURCE_DIR
#define TITANRL_SOURCE_DIR "."
#endif

std::string ShippedRoot() {
  static const std::string root = [] {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec && exe.parent_path().filename() == "bin") {
      const fs::path share = exe.parent_path().parent_path() / "share" / "titanrl";
      if (fs::is_directory(share / "configs", ec)) return share.string();
    }
    return std::string(TITANRL_SOURCE_DIR);
  }();
  return root;
}

namespace {

// Whether this binary lies outside the tree it reads shipped files from: a build folder
// copied to another checkout, whose binary still reads the tree it was built in.
bool ReadsAnotherTree() {
  static const bool outside = [] {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path exe = fs::weakly_canonical(fs::read_symlink("/proc/self/exe", ec), ec);
    const fs::path root = fs::weakly_canonical(ShippedRoot(), ec);
    // an installed binary reads its share/titanrl, beside bin/, by design
    if (exe.empty() || root.empty() || ShippedRoot() != TITANRL_SOURCE_DIR) return false;
    const auto [end, _] = std::mismatch(root.begin(), root.end(), exe.begin(), exe.end());
    return end != root.end();
  }();
  return outside;
}

}  // namespace

std::string ShippedPath(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (path.empty() || fs::path(path).is_absolute() || fs::exists(fs::symlink_status(path, ec)))
    return path;
  const fs::path shipped = fs::path(ShippedRoot()) / path;
  if (!fs::exists(shipped, ec)) return path;
  static std::atomic<bool> warned{false};
  if (ReadsAnotherTree() && !warned.exchange(true)) {
    spdlog::warn(
        "{} is read from {}, the tree this binary was built from, not from the working "
        "directory (rebuild it here with tools/setup)",
        path, ShippedRoot());
  }
  return shipped.string();
}

void RequirePathText(const std::string& path, const std::string& field) {
  Require(path.find('\0') == std::string::npos, field, path, "must not contain a NUL byte");
  Require(IsValidUtf8(path), field, path, "must be valid UTF-8");
}

std::string ReadTextFile(const std::string& requested, const std::string& what) {
  RequirePathText(requested, what);
  std::error_code ec;
  const std::string path = ShippedPath(requested);
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(FieldMessage(what, path, "file does not exist or is not a regular file"));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(FieldMessage(what, path, "file cannot be read"));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

void EnsureDirectory(const std::string& dir, const std::string& what) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    throw InputError(FieldMessage(what, dir, "cannot create directory (" + ec.message() + ")"));
  }
}

}  // namespace titanrl
