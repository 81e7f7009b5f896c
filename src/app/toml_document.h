#pragma once
// Parsing a TOML document (a config, a sweep spec) with the bounds every input file gets.

#include <toml++/toml.h>

#include <string>

namespace titanrl {

/// Parses `text`, read from `source` (named in errors). Throws InputError for more than 1 MiB,
/// for nesting deeper than 32 levels (toml++ recurses per level, so a hostile file could
/// otherwise exhaust the stack) and for a syntax error, naming its line and column.
toml::table ParseTomlDocument(const std::string& text, const std::string& source);

}  // namespace titanrl
