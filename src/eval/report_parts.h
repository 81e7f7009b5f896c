#pragma once
// The pieces of the evaluation report, shared by its files: number formats, a table that
// renders as Markdown and HTML, the figures, and each section built from summary.json.

#include <algorithm>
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

inline std::string Num(double v, int significant = 4) {
  if (!std::isfinite(v)) return "n/a";
  std::ostringstream out;
  const double a = std::fabs(v);
  if (a != 0.0 && (a >= 1e6 || a < 1e-3)) {
    out << std::scientific << std::setprecision(significant - 1) << v;
  } else {
    out << std::setprecision(significant) << v;
  }
  return out.str();
}

inline std::string Percent(double v) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1) << 100.0 * v << " %";
  return out.str();
}

// a table in both formats
struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::string Markdown() const {
    std::ostringstream out;
    out << "|";
    for (const auto& h : header) out << " " << h << " |";
    out << "\n|";
    for (std::size_t i = 0; i < header.size(); ++i) out << (i == 0 ? " --- |" : " ---: |");
    out << "\n";
    for (const auto& r : rows) {
      out << "|";
      for (const auto& c : r) out << " " << c << " |";
      out << "\n";
    }
    return out.str();
  }
  std::string HtmlTable() const {
    std::ostringstream out;
    out << "<table><thead><tr>";
    for (const auto& h : header) out << "<th>" << Html(h) << "</th>";
    out << "</tr></thead><tbody>";
    for (const auto& r : rows) {
      out << "<tr>";
      for (const auto& c : r) out << "<td>" << Html(c) << "</td>";
      out << "</tr>";
    }
    out << "</tbody></table>";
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

/// The sections, from summary.json's numbers.
struct Sections {
  std::vector<ReportFigure> figures;
  Table headline, against_oracle, by_dispersion, worst, glossary, performance;
  std::string findings;                                ///< "- ..." lines
  std::vector<std::pair<std::string, Table>> details;  ///< per scenario and contender
  std::string intro, limits, inputs;
};
Sections BuildSections(const ReportContext& c, const EvaluationResult& r,
                       const nlohmann::json& summary);

}  // namespace report
}  // namespace titanrl
