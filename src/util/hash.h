#pragma once
// A content fingerprint (64-bit FNV-1a) for telling inputs apart, not for security.

#include <cstdint>
#include <iomanip>
#include <sstream>
#include <string>

namespace titanrl {

inline std::uint64_t Fnv1a(const std::string& text) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ull;
  return h;
}

/// 16 lower-case hex digits.
inline std::string Hex(std::uint64_t v) {
  std::ostringstream out;
  out << std::hex << std::setw(16) << std::setfill('0') << v;
  return out.str();
}

}  // namespace titanrl
