#pragma once
// The pieces of the evaluation report, shared by its files: number formats, a table that
// renders as Markdown and HTML, the figures, and each section built from summary.json.

#include <algorithm>
#include <cctype>
#include <cmath>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "eval/report.h"
#include "util/html.h"

namespace titanrl {
namespace report {

// v in fixed notation with `decimals` decimals and thousands separators: 10,494 and 2,000.0.
inline std::string Grouped(double v, int decimals) {
  if (!std::isfinite(v)) return "n/a";
  std::ostringstream out;
  out << std::fixed << std::setprecision(decimals) << std::fabs(v);
  std::string text = out.str();
  const std::size_t point = std::min(text.find('.'), text.size());
  for (std::size_t at = point; at > 3; at -= 3) text.insert(at - 3, ",");
  const bool negative = v < 0.0 && text.find_first_not_of("0.,") != std::string::npos;
  return negative ? "-" + text : text;
}

// `significant` digits: plain with thousands separators from 0.001 up to 1e7 (663,300, 7,355,
// 1.189), scientific beyond (4.878e+09, 2.5e-05).
inline std::string Num(double v, int significant = 4) {
  if (!std::isfinite(v)) return "n/a";
  const double a = std::fabs(v);
  std::ostringstream out;
  if (a != 0.0 && (a >= 1e7 || a < 1e-3)) {
    out << std::scientific << std::setprecision(significant - 1) << v;
    return out.str();
  }
  if (a >= 1000.0) {
    // round to the significant digits, then write the integer grouped
    const double scale = std::pow(10.0, std::floor(std::log10(a)) + 1 - significant);
    return Grouped(std::round(v / scale) * scale, 0);
  }
  out << std::setprecision(significant) << v;
  return out.str();
}

inline std::string Percent(double v) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100.0 * v << " %";
  return out.str();
}

// A table in both formats. A column whose every entry is a number (or "-", "n/a") is
// right-aligned, any other left-aligned.
struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;

  bool NumericColumn(std::size_t column) const {
    auto numeric = [](const std::string& c) {
      if (c.empty() || c == "-" || c == "n/a") return true;
      const std::size_t at = (c[0] == '-' || c[0] == '+') ? 1 : 0;
      return at < c.size() && std::isdigit(static_cast<unsigned char>(c[at])) != 0;
    };
    return std::all_of(rows.begin(), rows.end(), [&](const std::vector<std::string>& r) {
      return column >= r.size() || numeric(r[column]);
    });
  }
  std::string Markdown() const {
    std::ostringstream out;
    out << "|";
    for (const auto& h : header) out << " " << h << " |";
    out << "\n|";
    for (std::size_t i = 0; i < header.size(); ++i)
      out << (NumericColumn(i) ? " ---: |" : " --- |");
    out << "\n";
    for (const auto& r : rows) {
      out << "|";
      for (const auto& c : r) out << " " << c << " |";
      out << "\n";
    }
    return out.str();
  }
  std::string HtmlTable() const {
    std::vector<const char*> align;
    for (std::size_t i = 0; i < header.size(); ++i) align.push_back(NumericColumn(i) ? "n" : "t");
    auto cell = [&](const char* tag, std::size_t i, const std::string& text) {
      return std::string("<") + tag + " class=\"" + (i < align.size() ? align[i] : "t") + "\">" +
             Html(text) + "</" + tag + ">";
    };
    std::ostringstream out;
    out << "<div class=\"table\"><table><thead><tr>";
    for (std::size_t i = 0; i < header.size(); ++i) out << cell("th", i, header[i]);
    out << "</tr></thead><tbody>";
    for (const auto& r : rows) {
      out << "<tr>";
      for (std::size_t i = 0; i < r.size(); ++i) out << cell("td", i, r[i]);
      out << "</tr>";
    }
    out << "</tbody></table></div>";
    return out.str();
  }
};

// p50 / p95 / max and the mean of a list (NaN when empty)
inline nlohmann::json Spread(std::vector<double> v) {
  if (v.empty())
    return {{"count", 0}, {"mean", nullptr}, {"p50", nullptr}, {"p95", nullptr}, {"max", nullptr}};
  std::sort(v.begin(), v.end());
  auto q = [&](double f) {
    const double at = f * static_cast<double>(v.size() - 1);
    const std::size_t lo = static_cast<std::size_t>(std::floor(at)),
                      hi = std::min(v.size() - 1, lo + 1);
    return v[lo] + (at - static_cast<double>(lo)) * (v[hi] - v[lo]);
  };
  double sum = 0.0;
  for (double x : v) sum += x;
  return {{"count", v.size()},
          {"mean", sum / static_cast<double>(v.size())},
          {"p50", q(0.5)},
          {"p95", q(0.95)},
          {"max", v.back()}};
}

inline double JsonNumber(const nlohmann::json& j) { return j.is_number() ? j.get<double>() : NAN; }

/// A figure of the report: its file under the output directory and its caption.
using ReportFigure = std::pair<std::string, std::string>;

/// Writes the report's figures into `stage`/plots (none with plot_format "none"); records the
/// training metrics it drew from in summary["inputs"].
std::vector<ReportFigure> WriteReportFigures(const std::string& stage, const ReportContext& c,
                                             const EvaluationResult& r, nlohmann::json* summary);
/// flights.csv: one row per flight and contender.
void WriteFlightsCsv(const std::string& path, const EvaluationResult& r);
/// replans.csv: one row per re-plan of the re-planning guidance's flights (a header only
/// when the guidance did not fly).
void WriteReplansCsv(const std::string& path, const EvaluationResult& r);

/// The sections, from summary.json's numbers.
struct Sections {
  std::vector<ReportFigure> figures;
  std::vector<std::pair<std::string, Table>> headlines;  ///< per scenario
  Table against_oracle, by_dispersion, worst, glossary, performance;
  Table dispersions, monte_carlo;  ///< what the cases draw; mean / 3-sigma / p99.7 per contender
  Table precision;                 ///< with a site: on target and the misses per contender
  std::string findings;            ///< "- ..." lines
  std::vector<std::pair<std::string, Table>> details;     ///< per scenario
  std::vector<std::pair<std::string, Table>> robustness;  ///< per stress family
  std::string intro, limits, inputs;
};
Sections BuildSections(const ReportContext& c, const EvaluationResult& r,
                       const nlohmann::json& summary);

}  // namespace report
}  // namespace titanrl
