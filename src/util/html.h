#pragma once
// Pieces of self-contained HTML reports: text escaping and data: URIs.

#include <string>

namespace titanrl {

/// Standard base64 (RFC 4648, with padding): images embedded as data: URIs.
std::string Base64(const std::string& bytes);

/// Escapes &, <, > and " for HTML text and attribute values.
std::string Html(const std::string& text);

/// The stylesheet of titanrl's HTML reports (evaluation and sweep), as a <style> element.
inline constexpr const char* kReportStyle =
    "<style>body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;"
    "color:#222;line-height:1.45}table{border-collapse:collapse;margin:1em 0}th,td{border:1px "
    "solid #ccc;padding:4px 8px;text-align:right}th:first-child,td:first-child,td:nth-child(2)"
    "{text-align:left}th{background:#f0f0f0}img{max-width:100%;border:1px solid #ddd}"
    "figcaption{font-style:italic;margin-bottom:2em}pre{background:#f6f6f6;padding:1em;"
    "overflow-x:auto}code{background:#f3f3f3}div.table{overflow-x:auto}th{vertical-align:bottom}"
    "td{vertical-align:top}th.t,td.t{text-align:left}th.n,td.n{text-align:right}"
    "@media (max-width:1000px){body{padding:0 0.5em;margin:1em auto}table{font-size:0.85em}"
    "th,td{padding:3px 5px}}</style>";

}  // namespace titanrl
