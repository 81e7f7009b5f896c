#include "util/zip_archive.h"

#include <zlib.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace titanrl {

namespace {

class Bytes {
 public:
  explicit Bytes(std::vector<unsigned char> data) : data_(std::move(data)) {}
  std::size_t size() const { return data_.size(); }
  const unsigned char* at(std::uint64_t offset, std::uint64_t length) const {
    if (offset > data_.size() || length > data_.size() - offset)
      throw std::runtime_error("truncated zip archive");
    return data_.data() + offset;
  }
  std::uint64_t Read(std::uint64_t offset, int width) const {
    const unsigned char* p = at(offset, static_cast<std::uint64_t>(width));
    std::uint64_t value = 0;
    for (int i = width - 1; i >= 0; --i) value = (value << 8) | p[i];
    return value;
  }

 private:
  std::vector<unsigned char> data_;
};

constexpr std::uint32_t kEndOfCentralDirectory = 0x06054b50;
constexpr std::uint32_t kZip64Locator = 0x07064b50;
constexpr std::uint32_t kZip64End = 0x06064b50;
constexpr std::uint32_t kCentralEntry = 0x02014b50;
constexpr std::uint32_t kLocalHeader = 0x04034b50;

std::uint32_t Crc32(const unsigned char* data, std::uint64_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  while (n > 0) {
    const uInt chunk = static_cast<uInt>(std::min<std::uint64_t>(n, 1u << 30));
    crc = crc32(crc, data, chunk);
    data += chunk;
    n -= chunk;
  }
  return static_cast<std::uint32_t>(crc);
}

std::uint32_t InflatedCrc32(const unsigned char* data, std::uint64_t n,
                            std::uint64_t expected_size) {
  z_stream z{};
  if (inflateInit2(&z, -MAX_WBITS) != Z_OK) throw std::runtime_error("cannot start inflate");
  std::vector<unsigned char> out(1 << 16);
  uLong crc = crc32(0L, Z_NULL, 0);
  std::uint64_t produced = 0;
  z.next_in = const_cast<unsigned char*>(data);
  z.avail_in = static_cast<uInt>(n);
  int rc = Z_OK;
  while (rc != Z_STREAM_END) {
    z.next_out = out.data();
    z.avail_out = static_cast<uInt>(out.size());
    rc = inflate(&z, Z_NO_FLUSH);
    if (rc != Z_OK && rc != Z_STREAM_END) {
      inflateEnd(&z);
      throw std::runtime_error("corrupt deflated data");
    }
    const std::size_t got = out.size() - z.avail_out;
    crc = crc32(crc, out.data(), static_cast<uInt>(got));
    produced += got;
    if (got == 0 && rc != Z_STREAM_END && z.avail_in == 0) break;
  }
  inflateEnd(&z);
  if (produced != expected_size)
    throw std::runtime_error("inflated size differs from the recorded size");
  return static_cast<std::uint32_t>(crc);
}

}  // namespace

void VerifyZipArchive(const std::string& path, std::size_t max_bytes) {
  std::error_code ec;
  const auto file_size = std::filesystem::file_size(path, ec);
  if (ec) throw std::runtime_error("cannot read " + path);
  if (file_size > max_bytes)
    throw std::runtime_error("larger than " + std::to_string(max_bytes) + " bytes");
  std::vector<unsigned char> data(static_cast<std::size_t>(file_size));
  std::ifstream in(path, std::ios::binary);
  in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(data.size()));
  if (!in) throw std::runtime_error("cannot read " + path);
  const Bytes z(std::move(data));
  if (z.size() < 22) throw std::runtime_error("too short for a zip archive");

  // the end-of-central-directory record, with its comment of at most 65535 bytes
  std::uint64_t eocd = z.size() - 22;
  const std::uint64_t lowest = z.size() > 22 + 65535 ? z.size() - 22 - 65535 : 0;
  while (z.Read(eocd, 4) != kEndOfCentralDirectory) {
    if (eocd == lowest)
      throw std::runtime_error("no end of central directory (a truncated archive?)");
    --eocd;
  }
  std::uint64_t entries = z.Read(eocd + 10, 2);
  std::uint64_t directory_offset = z.Read(eocd + 16, 4);
  if (eocd >= 20 && z.Read(eocd - 20, 4) == kZip64Locator) {
    const std::uint64_t end64 = z.Read(eocd - 20 + 8, 8);
    if (z.Read(end64, 4) != kZip64End)
      throw std::runtime_error("bad zip64 end of central directory");
    entries = z.Read(end64 + 32, 8);
    directory_offset = z.Read(end64 + 48, 8);
  }
  if (entries == 0) throw std::runtime_error("an empty archive");

  std::uint64_t p = directory_offset;
  for (std::uint64_t k = 0; k < entries; ++k) {
    if (z.Read(p, 4) != kCentralEntry) throw std::runtime_error("corrupt central directory");
    const std::uint64_t method = z.Read(p + 10, 2);
    const std::uint32_t crc = static_cast<std::uint32_t>(z.Read(p + 16, 4));
    std::uint64_t compressed = z.Read(p + 20, 4), size = z.Read(p + 24, 4),
                  local = z.Read(p + 42, 4);
    const std::uint64_t name_length = z.Read(p + 28, 2), extra_length = z.Read(p + 30, 2);
    const std::uint64_t comment_length = z.Read(p + 32, 2);
    const std::string name(reinterpret_cast<const char*>(z.at(p + 46, name_length)), name_length);
    // zip64: the fields saturated at 0xFFFFFFFF follow in the extra field, in this order
    for (std::uint64_t e = p + 46 + name_length; e + 4 <= p + 46 + name_length + extra_length;) {
      const std::uint64_t id = z.Read(e, 2), length = z.Read(e + 2, 2);
      if (id == 0x0001) {
        std::uint64_t q = e + 4;
        if (size == 0xFFFFFFFF) size = z.Read(q, 8), q += 8;
        if (compressed == 0xFFFFFFFF) compressed = z.Read(q, 8), q += 8;
        if (local == 0xFFFFFFFF) local = z.Read(q, 8);
      }
      e += 4 + length;
    }
    if (z.Read(local, 4) != kLocalHeader) throw std::runtime_error(name + ": corrupt local header");
    const std::uint64_t start = local + 30 + z.Read(local + 26, 2) + z.Read(local + 28, 2);
    const unsigned char* bytes = z.at(start, compressed);
    std::uint32_t actual = 0;
    if (method == 0) {
      if (compressed != size) throw std::runtime_error(name + ": stored sizes differ");
      actual = Crc32(bytes, size);
    } else if (method == 8) {
      actual = InflatedCrc32(bytes, compressed, size);
    } else {
      throw std::runtime_error(name + ": unknown compression method " + std::to_string(method));
    }
    if (actual != crc) throw std::runtime_error(name + ": CRC-32 mismatch (a corrupted file)");
    p += 46 + name_length + extra_length + comment_length;
  }
}

}  // namespace titanrl
