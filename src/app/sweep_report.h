#pragma once
// The tables and the report of `titanrl sweep`, from its finished trials' records (the
// contents of their trial.json): trials.csv columns, summary.csv and report.html.

#include <nlohmann/json.hpp>
#include <cstdint>
#include <string>
#include <vector>

#include "app/sweep.h"

namespace titanrl {

/// A JSON number as a double, NaN for anything else.
double JsonNumber(const nlohmann::json& j);

/// The columns of trials.csv, in order; a trial's record has every one of them.
const std::vector<std::string>& TrialColumns();
/// Why `record` is not a finished trial's record of `configuration` and `seed` (a trial.json
/// that is damaged, partial or another trial's), or "" when it is one: an object with every
/// column of TrialColumns() but "error", each of its kind (text, true/false, a number, or a
/// number or null where a result may be missing), status "finished".
std::string TrialRecordProblem(const nlohmann::json& record, const std::string& configuration,
                               std::uint64_t seed);
/// One CSV cell of a JSON value (RFC 4180 quoting where needed; null is empty).
std::string CsvCell(const nlohmann::json& value);

/// Writes OUT/summary.csv and OUT/report.html for the finished trials `records` of `spec`.
void WriteSweepReport(const SweepSpec& spec, const std::string& out,
                      const std::vector<nlohmann::json>& records, int ranks, double wall_s);

}  // namespace titanrl
