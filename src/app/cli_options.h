#pragma once
// Options that several commands declare the same way.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace titanrl {

/// --set SECTION.KEY=VALUE (repeatable): config overrides, through the config file's rules.
inline CLI::Option* AddSetOption(CLI::App* cmd, std::vector<std::string>* overrides) {
  return cmd->add_option(
      "--set", *overrides,
      "override a config key: SECTION.KEY=VALUE (VALUE in TOML, a bare word is a "
      "string; repeatable)");
}

/// --plot-format: png, svg or none; `svg` false where the figures are embedded in a report
/// (png or none). `what` says which figures.
inline CLI::Option* AddPlotFormatOption(CLI::App* cmd, std::string* format, const std::string& what,
                                        bool svg = true) {
  const std::vector<std::string> choices = svg ? std::vector<std::string>{"png", "svg", "none"}
                                               : std::vector<std::string>{"png", "none"};
  return cmd
      ->add_option("--plot-format", *format,
                   (svg ? "png, svg or none" : "png or none") +
                       (what.empty() ? std::string() : " (" + what + ")"))
      ->check(CLI::IsMember(choices))
      ->capture_default_str();
}

}  // namespace titanrl
