#pragma once
// Writing the effective config: TOML values (strings escaped, floats in the shortest text
// that reads back) and a writer archive for the options structs' Serialize lists.

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace titanrl {

// A TOML basic string: quotes, backslashes and control characters escaped.
inline std::string TomlString(const std::string& s) {
  std::string out = "\"";
  for (char ch : s) {
    const unsigned char u = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += ch;
    } else if (ch == '\n') {
      out += "\\n";
    } else if (ch == '\t') {
      out += "\\t";
    } else if (u < 0x20 || u == 0x7f) {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\u%04x", u);
      out += buffer;
    } else {
      out += ch;
    }
  }
  return out + "\"";
}

// The shortest text that reads back as the same double ("0.006", not 0.0060000000000000001),
// with a decimal point so that TOML reads a float.
inline std::string TomlNumber(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto [end, error] = std::to_chars(buffer, buffer + sizeof buffer, v);
  std::string text(buffer, error == std::errc() ? end : buffer);
  if (text.find_first_of(".e") == std::string::npos) text += ".0";
  return text;
}

inline std::string TomlValue(double v) { return TomlNumber(v); }
inline std::string TomlValue(long v) { return std::to_string(v); }
inline std::string TomlValue(int v) { return std::to_string(v); }
inline std::string TomlValue(std::uint64_t v) { return std::to_string(v); }
inline std::string TomlValue(bool v) { return v ? "true" : "false"; }
inline std::string TomlValue(const std::string& v) { return TomlString(v); }
template <typename T>
std::string TomlValue(const std::vector<T>& values) {
  std::string text = "[";
  for (std::size_t i = 0; i < values.size(); ++i) text += (i ? ", " : "") + TomlValue(values[i]);
  return text + "]";
}

// Writes one section's fields through its Serialize list: "[name]", its keys, then its
// sub-tables.
class TomlWriter {
 public:
  explicit TomlWriter(std::string name) : name_(std::move(name)) {}
  template <typename T>
  void operator()(const char* key, T* value) {
    body_ += std::string(key) + " = " + TomlValue(*value) + "\n";
  }
  template <typename Enum, typename Parser>
  void operator()(const char* key, Enum* value, Parser) {
    body_ += std::string(key) + " = " + TomlString(ToString(*value)) + "\n";
  }
  void Clamped(const char* key, int* value, long, long) { (*this)(key, value); }
  template <typename Options>
  void Table(const char* key, Options* options) {
    TomlWriter sub(name_ + "." + key);
    options->Serialize(sub);
    tables_ += "\n" + sub.Text();
  }
  std::string Text() const { return "[" + name_ + "]\n" + body_ + tables_; }

 private:
  std::string name_, body_, tables_;
};

}  // namespace titanrl
