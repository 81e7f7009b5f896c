#pragma once
// Numbers read from the cells of a text table (CSV files, a run's history): the whole cell
// must be the number, and the error names where it was.

#include <string>

#include "util/error.h"

namespace titanrl {

/// `convert(text, &used)` (std::stod, std::stol) on the whole of `text`; throws InputError
/// naming `where` when the cell is empty or not all `rule` says.
template <class T, class Convert>
T ParseCell(const std::string& text, const std::string& where, Convert convert, const char* rule) {
  if (text.empty()) throw InputError(FieldMessage(where, "\"\"", "value is missing"));
  std::size_t used = 0;
  T value{};
  try {
    value = convert(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size()) throw InputError(FieldMessage(where, "\"" + text + "\"", rule));
  return value;
}

/// The double in a cell.
inline double ParseNumberCell(const std::string& text, const std::string& where) {
  return ParseCell<double>(
      text, where, [](const std::string& t, std::size_t* used) { return std::stod(t, used); },
      "must be a number");
}

/// The integer in a cell.
inline long ParseIntegerCell(const std::string& text, const std::string& where) {
  return ParseCell<long>(
      text, where, [](const std::string& t, std::size_t* used) { return std::stol(t, used); },
      "must be an integer");
}

}  // namespace titanrl
