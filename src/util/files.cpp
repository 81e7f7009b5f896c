#include "util/files.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "util/error.h"

namespace titanrl {

std::string TemporarySibling(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  return path + ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
}

void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  ReplaceAtomically(path, [&](const std::string& tmp) {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot open " + tmp + " for writing");
    writer(out);
    out.flush();
    if (!out) throw std::runtime_error("write to " + tmp + " failed");
  });
}

void ReplaceAtomically(const std::string& path, const std::function<void(const std::string&)>& write) {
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

std::string ReadTextFile(const std::string& path, const std::string& what) {
  std::error_code ec;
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
