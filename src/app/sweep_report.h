#pragma once
// The tables and the report of `titanrl sweep`, from its finished trials' records (the
// contents of their trial.json): trials.csv columns, summary.csv and report.html.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app/sweep.h"

namespace titanrl {

/// A JSON number as a double, NaN for anything else.
double JsonNumber(const nlohmann::json& j);

/// The columns of trials.csv, in order; a trial's record has every one of them.
const std::vector<std::string>& TrialColumns();
/// One CSV cell of a JSON value (RFC 4180 quoting where needed; null is empty).
std::string CsvCell(const nlohmann::json& value);

/// Writes OUT/summary.csv and OUT/report.html for the finished trials `records` of `spec`.
void WriteSweepReport(const SweepSpec& spec, const std::string& out,
                      const std::vector<nlohmann::json>& records, int ranks, double wall_s);

}  // namespace titanrl
