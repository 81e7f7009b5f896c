#pragma once
// Small file helpers: atomic writes (temporary file, then rename) so that no output is ever
// left half-written, and directory creation with clear errors.

#include <functional>
#include <iosfwd>
#include <string>

namespace titanrl {

/// Writes a file through `writer` into "path.tmp-XXXX" and renames it over `path` on success.
/// On any failure the temporary file is removed and the old `path` (if any) is untouched.
void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer);

/// The same for writers that take a file name (libtorch archives): `write` fills the
/// temporary path, which then replaces `path`; on failure it is removed.
void ReplaceAtomically(const std::string& path, const std::function<void(const std::string&)>& write);

/// Writes `text` atomically to `path`.
void WriteTextAtomic(const std::string& path, const std::string& text);

/// Reads a whole text file; throws InputError naming the path when it cannot be read.
std::string ReadTextFile(const std::string& path, const std::string& what);

/// Creates `dir` and its parents; throws InputError naming the flag when that fails.
void EnsureDirectory(const std::string& dir, const std::string& what);

/// A unique temporary sibling path for `path` ("path.tmp-<pid>-<counter>").
std::string TemporarySibling(const std::string& path);

}  // namespace titanrl
