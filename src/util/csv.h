#pragma once
// Reading the project's own comma-separated outputs (a training's metrics.csv and
// evaluations.csv): no quoted cells, a header row first.

#include <string>
#include <vector>

namespace titanrl {

/// The rows of the file, each split at commas (empty when the file is missing).
std::vector<std::vector<std::string>> ReadCsvRows(const std::string& path);

/// The index of column `name` in a header row (-1 when absent).
long CsvColumn(const std::vector<std::string>& header, const std::string& name);

/// The numeric columns `names`, one vector each, over the rows whose cells in those columns
/// are all whole numbers (other rows are left out: a history read for a figure, not validated).
/// All empty when the file or a column is missing.
std::vector<std::vector<double>> ReadCsvNumbers(const std::string& path,
                                                const std::vector<std::string>& names);

}  // namespace titanrl
