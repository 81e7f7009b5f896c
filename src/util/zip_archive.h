#pragma once
// Integrity of the zip archives libtorch writes (policies, checkpoints): libtorch's reader does
// not check the CRC-32 of what it reads, so a flipped byte in a weight would load silently.

#include <string>

namespace titanrl {

/// Checks that `path` is a complete zip archive whose every entry is stored uncompressed or
/// deflated with the CRC-32 its central directory records (zip64 included). Throws
/// std::runtime_error naming the first entry that fails; the file is read once, up to
/// `max_bytes`.
void VerifyZipArchive(const std::string& path, std::size_t max_bytes = std::size_t{1} << 32);

}  // namespace titanrl
