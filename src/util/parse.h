#pragma once
// Numbers read from the cells of a text table (CSV files, a run's history): the whole cell
// must be the number, and the error names where it was.

#include <string>

#include "util/error.h"

namespace titanrl {

/// The double in `text`; throws InputError naming `where` when it is empty or not all a number.
inline double ParseNumberCell(const std::string& text, const std::string& where) {
  if (text.empty()) throw InputError(FieldMessage(where, "\"\"", "value is missing"));
  std::size_t used = 0;
  double value = 0.0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size()) throw InputError(FieldMessage(where, "\"" + text + "\"", "must be a number"));
  return value;
}

/// The integer in `text`, by the same rules.
inline long ParseIntegerCell(const std::string& text, const std::string& where) {
  if (text.empty()) throw InputError(FieldMessage(where, "\"\"", "value is missing"));
  std::size_t used = 0;
  long value = 0;
  try {
    value = std::stol(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size()) throw InputError(FieldMessage(where, "\"" + text + "\"", "must be an integer"));
  return value;
}

}  // namespace titanrl
