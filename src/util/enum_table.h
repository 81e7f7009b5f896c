#pragma once
// One table of names per enum, for both directions: parsing a config or flag value (an
// InputError naming the field, the value and the accepted names) and writing it back.

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "util/error.h"

namespace titanrl {

template <typename Enum>
using EnumTable = std::vector<std::pair<const char*, Enum>>;

/// The rule an unknown name breaks: "must be \"a\" or \"b\"", "must be \"a\", \"b\" or \"c\"",
/// and for longer tables "must be one of \"a\", \"b\", ...".
template <typename Enum>
std::string EnumRule(const EnumTable<Enum>& table) {
  std::string names;
  for (std::size_t i = 0; i < table.size(); ++i) {
    const bool last = i + 1 == table.size() && table.size() <= 3;
    names += std::string(i == 0 ? "" : last ? " or " : ", ") + "\"" + table[i].first + "\"";
  }
  return (table.size() <= 3 ? "must be " : "must be one of ") + names;
}

template <typename Enum>
Enum ParseEnum(const std::string& text, const std::string& field, const EnumTable<Enum>& table) {
  for (const auto& [name, value] : table) {
    if (text == name) return value;
  }
  throw InputError(FieldMessage(field, "\"" + text + "\"", EnumRule(table)));
}

template <typename Enum>
std::string EnumName(Enum v, const EnumTable<Enum>& table) {
  for (const auto& [name, value] : table) {
    if (value == v) return name;
  }
  return "unknown";
}

}  // namespace titanrl
