#pragma once

// Accuracy tables in the paper's layout (Tables I/II): one row per flight, one column group
// per method with Mean / Median / RMSE / SD, then
//   Total  — the mean of the per-flight statistics, which is how the paper computes its Total
//            row (ours ATE mean (1.462 + 2.396) / 2 = 1.929), and
//   Pooled — the statistics of all samples of all flights together.
// Rendered as Markdown, CSV (full precision) and LaTeX (booktabs-free, like the paper).

#include <string>
#include <utility>
#include <vector>

#include "eval/statistics.h"

namespace pavemap {

class MetricTable {
 public:
  // E.g. title "ATE (horizontal)", unit "m".
  MetricTable(std::string title, std::string unit);

  // Adds the statistics of `method` on `flight` (rows and column groups keep the order of
  // first appearance). `samples`, when given, lets Pooled compute an exact median; without
  // them the pooled mean, RMSE, SD, min and max are still exact (from counts and moments)
  // and the pooled median is unknown. Adding a (flight, method) twice is an InputError.
  void Add(const std::string& flight, const std::string& method,
           const ErrorStatistics& statistics, const std::vector<double>* samples = nullptr);

  const std::string& title() const { return title_; }
  const std::vector<std::string>& flights() const { return flights_; }
  const std::vector<std::string>& methods() const { return methods_; }
  // nullptr when the method was not evaluated on that flight.
  const ErrorStatistics* Find(const std::string& flight, const std::string& method) const;

  // Mean over the flights that have `method` of each statistic (count: the sum; min/max: the
  // extremes). count 0 when no flight has it.
  ErrorStatistics Total(const std::string& method) const;
  ErrorStatistics Pooled(const std::string& method) const;

  // Said under the Markdown table when one of its cells is empty ("–"): why a metric can
  // have no samples (e.g. RPE on a flight too short for its pair distance).
  void set_empty_note(std::string note) { empty_note_ = std::move(note); }

  // Markdown and LaTeX print `decimals` decimals of the display unit: the table's unit, except
  // that a table in metres whose every value is below 0.1 m (errors against ground truth are
  // millimetres, where three decimals of a metre would print 0.000) prints in millimetres.
  // The CSV keeps the table's unit at full precision.
  std::string ToMarkdown(int decimals = 3) const;
  std::string ToCsv() const;
  std::string ToLatex(int decimals = 3) const;

  // The display unit's name and its size in the table's unit (1 or 1000).
  std::pair<std::string, double> DisplayUnit() const;

 private:
  struct Cell {
    std::string flight;
    std::string method;
    ErrorStatistics statistics;
    bool has_samples = false;
    std::vector<double> samples;
  };
  std::string title_;
  std::string unit_;
  std::vector<std::string> flights_;
  std::vector<std::string> methods_;
  std::vector<Cell> cells_;
  std::string empty_note_;
};

// Fixed-point text rounded half away from zero in decimal, as a reader rounds: a mean of
// 3.0935 shows as 3.094 although its binary value is 3.09349999…. NaN → "–".
std::string FormatFixed(double value, int decimals);

// A length for a log line: "0.240 m", or in millimetres below 0.1 m ("0.35 mm").
std::string FormatLength(double metres);

}  // namespace pavemap
