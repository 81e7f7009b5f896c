#pragma once
// Small file helpers: atomic writes (temporary file, then rename) so that no output is ever
// left half-written, and directory creation with clear errors.

#include <functional>
#include <iosfwd>
#include <optional>
#include <string>

namespace titanrl {

/// Writes a file through `writer` into TemporarySibling(path) and renames it over `path` on
/// success.
/// On any failure the temporary file is removed and the old `path` (if any) is untouched.
void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer);

/// The same for writers that take a file name (libtorch archives): `write` fills the
/// temporary path, which then replaces `path`; on failure it is removed.
void ReplaceAtomically(const std::string& path,
                       const std::function<void(const std::string&)>& write);

/// Writes `text` atomically to `path`.
void WriteTextAtomic(const std::string& path, const std::string& text);

/// The directory that holds the shipped configs/, data/ and models/: PREFIX/share/titanrl when
/// the running executable is PREFIX/bin/titanrl of an installed titanrl (`cmake --install`),
/// else the source tree the binary was built from.
std::string ShippedRoot();

/// `path` when it exists, is absolute or is empty; else the shipped file of that relative name
/// (configs/..., models/..., data/...) under ShippedRoot() when there is one; else `path`. So an
/// installed titanrl finds `configs/ddpg_landing.toml` from any working directory, and a file
/// of that name in the working directory still comes first.
std::string ShippedPath(const std::string& path);

/// Throws InputError naming `field` when `path` holds a NUL byte (the operating system would
/// read it as a shorter path: "policy.pt\0.txt" is not policy.pt) or is not valid UTF-8.
void RequirePathText(const std::string& path, const std::string& field);

/// Reads a whole text file (ShippedPath of `path`); throws InputError naming the path when it
/// cannot be read.
std::string ReadTextFile(const std::string& path, const std::string& what);

/// Creates `dir` and its parents; throws InputError naming the flag when that fails.
void EnsureDirectory(const std::string& dir, const std::string& what);

/// Throws InputError naming `flag` unless the directory that will hold the file `path` exists.
void RequireParentDirectory(const std::string& path, const std::string& flag);

/// A unique temporary sibling path for `path` ("path.titanrl-tmp-<pid>-<counter>").
std::string TemporarySibling(const std::string& path);

/// A name that titanrl itself generates for a temporary, parsed: "T.titanrl-tmp-<pid>-<n>" (a
/// file being written), "T.titanrl-partial-<pid>" (a staging directory), "T.titanrl-old-<pid>"
/// (the previous output set aside during a swap), ".titanrl-plot-<pid>-<n>.EXT" (a figure).
struct StaleTemporary {
  enum Kind { kFile, kStage, kSetAside, kPlot };
  Kind kind = kFile;
  std::string target;  ///< T: the name of the output it belongs to (empty for a figure)
  long pid = 0;        ///< the process that made it
};

/// The parse of `name` when it is exactly such a name, else nullopt.
std::optional<StaleTemporary> ParseTemporaryName(const std::string& name);

/// Writes through `writer` into a fresh file at `path` with a stream that never fails towards
/// the writer: a failed write (a full disk, a file-size limit) is remembered and reported by a
/// runtime_error after `writer` returns. For writers that must not see a failing stream, such
/// as libtorch's archive writer, which throws from its destructor when it does.
void WriteGuarded(const std::string& path, const std::function<void(std::ostream&)>& writer);

/// Removes the temporaries of `dir` (ParseTemporaryName: nothing else is ever touched) that a
/// process which no longer runs left there; with `target`, only those of the output named
/// exactly `target`. A set-aside previous output whose target is missing is the only copy of it
/// and is moved back instead of removed. Returns how many it removed.
int RemoveStaleTemporaries(const std::string& dir, const std::string& target = "");

/// A single-file output's rule, the counterpart of StagedDirectory's: `path` must name a file
/// in an existing directory, and may replace only a missing path, an empty regular file or a
/// regular file that `is_own` recognises as this output's kind (never a link, a device, a FIFO,
/// a directory or another file); else an InputError names `flag`, the path and `what` it would
/// have to be.
void RequireReplaceableFile(const std::string& path, const std::string& flag,
                            const std::string& what,
                            const std::function<bool(const std::string& path)>& is_own);

/// Writes a single-file output under that rule (checked again just before the swap), through
/// WriteFileAtomic, after removing its stale temporaries.
void WriteOutputFile(const std::string& path, const std::string& flag, const std::string& what,
                     const std::function<bool(const std::string& path)>& is_own,
                     const std::function<void(std::ostream&)>& writer);

/// True when the file at `path` begins with `prefix` (a signature for RequireReplaceableFile).
bool FileStartsWith(const std::string& path, const std::string& prefix);

/// An output directory built complete in a staging directory beside its target and swapped in
/// by Commit(). The target may be missing, an empty directory, or a directory that `command`
/// wrote before (it holds the marker file ".titanrl-<command>"); anything else is refused with
/// an InputError naming `flag`, and a directory holding a policy or a checkpoint is never
/// replaced. Without Commit() the staging directory is removed and the target is untouched.
class StagedDirectory {
 public:
  StagedDirectory(std::string target, std::string command, std::string flag);
  ~StagedDirectory();
  StagedDirectory(const StagedDirectory&) = delete;
  StagedDirectory& operator=(const StagedDirectory&) = delete;

  /// The staging directory that the command fills.
  const std::string& path() const { return stage_; }
  /// `name` inside the staging directory.
  std::string File(const std::string& name) const { return stage_ + "/" + name; }
  /// Writes the marker and swaps the staging directory in place of the target.
  void Commit();

  /// The marker file's name for `command`.
  static std::string Marker(const std::string& command) { return ".titanrl-" + command; }
  /// Throws unless `target` may be replaced by `command`'s output (the rule above).
  static void RequireReplaceable(const std::string& target, const std::string& command,
                                 const std::string& flag);

 private:
  std::string target_, command_, stage_;
  bool committed_ = false;
};

}  // namespace titanrl
