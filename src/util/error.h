#pragma once
// Error types shared by every layer. Bad input (config files, CLI flags, data tables, policy
// files) throws InputError with a one-line message naming the field, the value and the rule;
// the CLI maps it to exit code 2. Expected outcomes (touchdown, solver status) are values,
// never exceptions.

#include <sstream>
#include <stdexcept>
#include <string>

namespace titanrl {

/// Invalid user input: the message names the field, the offending value and the rule.
class InputError : public std::runtime_error {
 public:
  explicit InputError(const std::string& message) : std::runtime_error(message) {}
};

/// Formats "field = value: rule", the shape of every validation message.
template <typename T>
std::string FieldMessage(const std::string& field, const T& value, const std::string& rule) {
  std::ostringstream out;
  out.precision(17);
  out << field << " = " << value << ": " << rule;
  return out.str();
}

/// Throws InputError("field = value: rule") unless ok.
template <typename T>
void Require(bool ok, const std::string& field, const T& value, const std::string& rule) {
  if (!ok) throw InputError(FieldMessage(field, value, rule));
}

}  // namespace titanrl
