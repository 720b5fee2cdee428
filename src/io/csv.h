#pragma once

#include <string>
#include <vector>

namespace pavemap {

// A comma-separated file with a header row, read whole (frame lists and GPS logs are small).
// Getters throw InputError naming the file, the line and the column on a bad value.
class CsvTable {
 public:
  const std::string& path() const { return path_; }
  const std::vector<std::string>& header() const { return header_; }
  int num_rows() const { return static_cast<int>(rows_.size()); }
  // 1-based line of the file that row `row` came from.
  int line(int row) const { return lines_[row]; }

  bool HasColumn(const std::string& name) const { return ColumnIndex(name) >= 0; }
  // InputError listing the missing columns and the header that was found.
  void RequireColumns(const std::vector<std::string>& names) const;

  const std::string& GetString(int row, const std::string& column) const;
  // A finite number; NaN/inf/text are errors.
  double GetDouble(int row, const std::string& column) const;
  // Like GetDouble, but an empty cell gives `fallback`.
  double GetDoubleOr(int row, const std::string& column, double fallback) const;

 private:
  friend CsvTable ReadCsv(const std::string& path);
  int ColumnIndex(const std::string& name) const;

  std::string path_;
  std::vector<std::string> header_;
  std::vector<std::vector<std::string>> rows_;
  std::vector<int> lines_;
};

// Reads a CSV file. Blank lines and lines starting with '#' are skipped; a row with a
// different number of cells than the header is an InputError naming its line.
CsvTable ReadCsv(const std::string& path);

// Writes a CSV file atomically (io/atomic_write.h) that ReadCsv reads back: the header, then
// one line per row. Throws std::invalid_argument when a row's size differs from the header's
// or a cell holds a comma, a line break or a leading '#' (this CSV dialect has no quoting).
void WriteCsv(const std::string& path, const std::vector<std::string>& header,
              const std::vector<std::vector<std::string>>& rows);

// Parses a finite double; false on anything else.
bool ParseFiniteDouble(const std::string& text, double* value);

}  // namespace pavemap
