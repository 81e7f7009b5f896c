#pragma once
// One table of names per enum, for both directions: parsing a config or flag value (an
// InputError naming the field, the value and the accepted names) and writing it back.

#include <string>
#include <utility>
#include <vector>

#include "util/error.h"

namespace titanrl {

template <typename Enum>
using EnumTable = std::vector<std::pair<const char*, Enum>>;

template <typename Enum>
Enum ParseEnum(const std::string& text, const std::string& field, const EnumTable<Enum>& table) {
  std::string names;
  for (const auto& [name, value] : table) {
    if (text == name) return value;
    names += std::string(names.empty() ? "" : ", ") + "\"" + name + "\"";
  }
  throw InputError(FieldMessage(field, "\"" + text + "\"", "must be one of " + names));
}

template <typename Enum>
std::string EnumName(Enum v, const EnumTable<Enum>& table) {
  for (const auto& [name, value] : table) {
    if (value == v) return name;
  }
  return "unknown";
}

}  // namespace titanrl
