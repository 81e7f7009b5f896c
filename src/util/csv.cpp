#include "util/csv.h"

#include <algorithm>
#include <fstream>
#include <sstream>

namespace titanrl {

std::vector<std::vector<std::string>> ReadCsvRows(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream cells_in(line);
    for (std::string cell; std::getline(cells_in, cell, ',');) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    rows.push_back(cells);
  }
  return rows;
}

long CsvColumn(const std::vector<std::string>& header, const std::string& name) {
  const auto it = std::find(header.begin(), header.end(), name);
  return it == header.end() ? -1 : static_cast<long>(it - header.begin());
}

std::vector<std::vector<double>> ReadCsvNumbers(const std::string& path,
                                                const std::vector<std::string>& names) {
  std::vector<std::vector<double>> out(names.size());
  const auto rows = ReadCsvRows(path);
  if (rows.empty()) return out;
  std::vector<long> index;
  for (const std::string& name : names) {
    const long c = CsvColumn(rows[0], name);
    if (c < 0) return out;
    index.push_back(c);
  }
  for (std::size_t r = 1; r < rows.size(); ++r) {
    std::vector<double> values;
    for (long i : index) {
      if (i >= static_cast<long>(rows[r].size())) break;
      const std::string& cell = rows[r][i];
      std::size_t used = 0;
      double v = 0.0;
      try {
        v = std::stod(cell, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used == 0 || used != cell.size()) break;
      values.push_back(v);
    }
    if (values.size() != names.size()) continue;
    for (std::size_t k = 0; k < names.size(); ++k) out[k].push_back(values[k]);
  }
  return out;
}

}  // namespace titanrl
