#pragma once
// Error types shared by every layer. Bad input (config files, CLI flags, data tables, policy
// files) throws InputError with a one-line message naming the field, the value and the rule;
// the CLI maps it to exit code 2. Expected outcomes (touchdown, solver status) are values,
// never exceptions.

#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>

namespace titanrl {

/// Invalid user input: the message names the field, the offending value and the rule.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

/// The length of the valid UTF-8 sequence at the start of `text` (1 to 4 bytes), or 0 when
/// it does not start with one (a stray continuation byte, an overlong form, a surrogate, a
/// truncated sequence or a code point above U+10FFFF).
inline std::size_t Utf8SequenceLength(std::string_view text) {
  if (text.empty()) return 0;
  const auto byte = [&](std::size_t i) { return static_cast<unsigned char>(text[i]); };
  const unsigned char b0 = byte(0);
  if (b0 < 0x80) return 1;
  std::size_t n = 0;
  unsigned char low = 0x80, high = 0xBF;  // the second byte's range
  if (b0 >= 0xC2 && b0 <= 0xDF) {
    n = 2;
  } else if (b0 >= 0xE0 && b0 <= 0xEF) {
    n = 3;
    if (b0 == 0xE0) low = 0xA0;
    if (b0 == 0xED) high = 0x9F;
  } else if (b0 >= 0xF0 && b0 <= 0xF4) {
    n = 4;
    if (b0 == 0xF0) low = 0x90;
    if (b0 == 0xF4) high = 0x8F;
  } else {
    return 0;
  }
  if (text.size() < n || byte(1) < low || byte(1) > high) return 0;
  for (std::size_t i = 2; i < n; ++i) {
    if (byte(i) < 0x80 || byte(i) > 0xBF) return 0;
  }
  return n;
}

/// True when `text` is valid UTF-8.
inline bool IsValidUtf8(std::string_view text) {
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t n = Utf8SequenceLength(text.substr(i));
    if (n == 0) return false;
    i += n;
  }
  return true;
}

/// `text` as one printable line of valid UTF-8: newline, tab and carriage return as \n, \t,
/// \r, every other control character and every byte that is not part of valid UTF-8 as \xNN.
/// Every message that echoes what a user gave passes through it.
inline std::string PrintableText(std::string_view text) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t n = Utf8SequenceLength(text.substr(i));
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (n > 1) {
      out.append(text.substr(i, n));
      i += n;
      continue;
    }
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c == '\r') {
      out += "\\r";
    } else if (n == 0 || c < 0x20 || c == 0x7f) {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    } else {
      out += static_cast<char>(c);
    }
    ++i;
  }
  return out;
}

/// Formats "field = value: rule", the shape of every validation message; a text value is
/// shown through PrintableText, so the message stays one line, and by its first 200 bytes
/// when it is much longer.
template <typename T>
std::string FieldMessage(const std::string& field, const T& value, const std::string& rule) {
  std::ostringstream out;
  out.precision(17);
  out << PrintableText(field) << " = ";
  if constexpr (std::is_convertible_v<const T&, std::string_view>) {
    // a long value is shown by its start and its length: the message stays readable
    const std::string_view text(value);
    constexpr std::size_t kShown = 200;
    if (text.size() > kShown + 40) {
      out << PrintableText(text.substr(0, kShown)) << "... (" << text.size() << " bytes)";
    } else {
      out << PrintableText(text);
    }
  } else {
    out << value;
  }
  out << ": " << rule;
  return out.str();
}

/// Throws InputError("field = value: rule") unless ok.
template <typename T>
void Require(bool ok, const std::string& field, const T& value, const std::string& rule) {
  if (!ok) throw InputError(FieldMessage(field, value, rule));
}

}  // namespace titanrl
