#pragma once
// Pieces of self-contained HTML reports: text escaping and data: URIs.

#include <string>

namespace titanrl {

/// Standard base64 (RFC 4648, with padding): images embedded as data: URIs.
std::string Base64(const std::string& bytes);

/// Escapes &, <, > and " for HTML text and attribute values.
std::string Html(const std::string& text);

}  // namespace titanrl
