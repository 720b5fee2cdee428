#include "io/csv.h"

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <ostream>
#include <stdexcept>

#include "core/error.h"
#include "io/atomic_write.h"

namespace pavemap {
namespace {

std::string Trim(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  const size_t last = text.find_last_not_of(" \t\r");
  return text.substr(first, last - first + 1);
}

std::vector<std::string> SplitCells(const std::string& line) {
  std::vector<std::string> cells;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    cells.push_back(Trim(line.substr(start, comma - start)));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return cells;
}

}  // namespace

bool ParseFiniteDouble(const std::string& text, double* value) {
  if (text.empty()) return false;
  char* end = nullptr;
  *value = std::strtod(text.c_str(), &end);
  return end != text.c_str() && *end == '\0' && std::isfinite(*value);
}

CsvTable ReadCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInputError(path, "cannot open (missing or unreadable)");
  CsvTable table;
  table.path_ = path;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    std::vector<std::string> cells = SplitCells(trimmed);
    if (table.header_.empty()) {
      table.header_ = std::move(cells);
      continue;
    }
    if (cells.size() != table.header_.size()) {
      ThrowInputError(path, line_number,
                      "expected " + std::to_string(table.header_.size()) + " comma-separated " +
                          "values as in the header, got " + std::to_string(cells.size()));
    }
    table.rows_.push_back(std::move(cells));
    table.lines_.push_back(line_number);
  }
  if (table.header_.empty()) ThrowInputError(path, "empty file: expected a header row");
  return table;
}

void WriteCsv(const std::string& path, const std::vector<std::string>& header,
              const std::vector<std::vector<std::string>>& rows) {
  const auto check_cell = [&path](const std::string& cell) {
    if (cell.find_first_of(",\r\n") != std::string::npos || (!cell.empty() && cell[0] == '#')) {
      throw std::invalid_argument(path + ": CSV cell '" + cell +
                                  "' holds a comma, a line break or a leading '#'");
    }
  };
  const auto write_row = [&](std::ostream& out, const std::vector<std::string>& cells) {
    for (size_t i = 0; i < cells.size(); ++i) {
      check_cell(cells[i]);
      out << (i == 0 ? "" : ",") << cells[i];
    }
    out << "\n";
  };
  for (const std::vector<std::string>& row : rows) {
    if (row.size() != header.size()) {
      throw std::invalid_argument(path + ": CSV row of " + std::to_string(row.size()) +
                                  " cells for a header of " + std::to_string(header.size()));
    }
  }
  WriteFileAtomically(path, [&](std::ostream& out) {
    write_row(out, header);
    for (const std::vector<std::string>& row : rows) write_row(out, row);
  });
}

int CsvTable::ColumnIndex(const std::string& name) const {
  for (size_t i = 0; i < header_.size(); ++i) {
    if (header_[i] == name) return static_cast<int>(i);
  }
  return -1;
}

void CsvTable::RequireColumns(const std::vector<std::string>& names) const {
  std::string missing;
  for (const std::string& name : names) {
    if (!HasColumn(name)) missing += (missing.empty() ? "'" : ", '") + name + "'";
  }
  if (missing.empty()) return;
  std::string found;
  for (const std::string& name : header_) found += (found.empty() ? "" : ",") + name;
  ThrowInputError(path_, 1, "missing column " + missing + " (header is '" + found + "')");
}

const std::string& CsvTable::GetString(int row, const std::string& column) const {
  const int index = ColumnIndex(column);
  if (index < 0) ThrowInputError(path_, "missing column '" + column + "'");
  return rows_[row][index];
}

double CsvTable::GetDouble(int row, const std::string& column) const {
  double value = 0.0;
  const std::string& text = GetString(row, column);
  if (!ParseFiniteDouble(text, &value)) {
    ThrowInputError(path_, lines_[row],
                    "column '" + column + "': expected a finite number, got '" + text + "'");
  }
  return value;
}

double CsvTable::GetDoubleOr(int row, const std::string& column, double fallback) const {
  if (!HasColumn(column) || GetString(row, column).empty()) return fallback;
  return GetDouble(row, column);
}

}  // namespace pavemap
