#include "eval/tables.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "core/error.h"

namespace pavemap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string FormatFull(double value) {
  if (!std::isfinite(value)) return "";
  char text[64];
  std::snprintf(text, sizeof(text), "%.17g", value);
  return text;
}

// CSV field: quoted when it holds a comma or a quote.
std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (char c : text) {
    if (c == '"') quoted += '"';
    quoted += c;
  }
  return quoted + "\"";
}

std::string LatexEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (c == '_' || c == '&' || c == '%' || c == '#' || c == '$') out += '\\';
    out += c;
  }
  return out;
}

std::string MarkdownEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

}  // namespace

std::string FormatFixed(double value, int decimals) {
  if (!std::isfinite(value)) return "–";
  const double power = std::pow(10.0, decimals);
  const double scaled = value * power;
  // Values that are a half in decimal (sums of decimals divided by two) sit a few ulps below
  // or above .5 in binary; nudge by far less than one printed unit so they round away from
  // zero like the decimal number they stand for.
  const double nudge = std::copysign(1e-9 * std::max(1.0, std::abs(scaled)), scaled);
  const double rounded = std::round(scaled + nudge) / power;
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", decimals, rounded == 0.0 ? 0.0 : rounded);
  return text;
}

std::string FormatLength(double metres) {
  char text[64];
  if (std::abs(metres) < 0.1) {
    std::snprintf(text, sizeof(text), "%.2f mm", 1000.0 * metres);
  } else {
    std::snprintf(text, sizeof(text), "%.3f m", metres);
  }
  return text;
}

MetricTable::MetricTable(std::string title, std::string unit)
    : title_(std::move(title)), unit_(std::move(unit)) {}

void MetricTable::Add(const std::string& flight, const std::string& method,
                      const ErrorStatistics& statistics, const std::vector<double>* samples) {
  if (Find(flight, method) != nullptr) {
    throw InputError("table '" + title_ + "': method '" + method + "' appears twice for flight '" +
                     flight + "' (are two merged directories the same flight?)");
  }
  if (std::find(flights_.begin(), flights_.end(), flight) == flights_.end()) {
    flights_.push_back(flight);
  }
  if (std::find(methods_.begin(), methods_.end(), method) == methods_.end()) {
    methods_.push_back(method);
  }
  Cell cell;
  cell.flight = flight;
  cell.method = method;
  cell.statistics = statistics;
  if (samples != nullptr) {
    cell.has_samples = true;
    cell.samples = *samples;
  }
  cells_.push_back(std::move(cell));
}

const ErrorStatistics* MetricTable::Find(const std::string& flight,
                                         const std::string& method) const {
  for (const Cell& cell : cells_) {
    if (cell.flight == flight && cell.method == method) return &cell.statistics;
  }
  return nullptr;
}

ErrorStatistics MetricTable::Total(const std::string& method) const {
  ErrorStatistics total;
  int flights = 0;
  total.min = std::numeric_limits<double>::infinity();
  total.max = -std::numeric_limits<double>::infinity();
  for (const Cell& cell : cells_) {
    if (cell.method != method || cell.statistics.count == 0) continue;
    const ErrorStatistics& s = cell.statistics;
    ++flights;
    total.mean += s.mean;
    total.median += s.median;
    total.rmse += s.rmse;
    total.sd += s.sd;
    total.min = std::min(total.min, s.min);
    total.max = std::max(total.max, s.max);
    total.count += s.count;
  }
  if (flights == 0) return ComputeStatistics({});
  total.mean /= flights;
  total.median /= flights;
  total.rmse /= flights;
  total.sd /= flights;
  return total;
}

ErrorStatistics MetricTable::Pooled(const std::string& method) const {
  std::vector<double> all;
  bool all_samples = true;
  double sum = 0.0;
  double sum_squares = 0.0;
  ErrorStatistics pooled;
  pooled.min = std::numeric_limits<double>::infinity();
  pooled.max = -std::numeric_limits<double>::infinity();
  for (const Cell& cell : cells_) {
    if (cell.method != method || cell.statistics.count == 0) continue;
    const ErrorStatistics& s = cell.statistics;
    if (cell.has_samples) {
      all.insert(all.end(), cell.samples.begin(), cell.samples.end());
    } else {
      all_samples = false;
    }
    sum += s.mean * s.count;
    sum_squares += s.rmse * s.rmse * s.count;
    pooled.min = std::min(pooled.min, s.min);
    pooled.max = std::max(pooled.max, s.max);
    pooled.count += s.count;
  }
  if (pooled.count == 0) return ComputeStatistics({});
  if (all_samples && static_cast<int>(all.size()) == pooled.count) return ComputeStatistics(all);
  pooled.mean = sum / pooled.count;
  pooled.rmse = std::sqrt(sum_squares / pooled.count);
  pooled.sd = std::sqrt(std::max(0.0, pooled.rmse * pooled.rmse - pooled.mean * pooled.mean));
  pooled.median = kNaN;  // not recoverable from per-flight summaries
  return pooled;
}

std::pair<std::string, double> MetricTable::DisplayUnit() const {
  if (unit_ != "m") return {unit_, 1.0};
  double largest = 0.0;
  bool any = false;
  for (const Cell& cell : cells_) {
    const ErrorStatistics& s = cell.statistics;
    if (s.count == 0) continue;
    for (double value : {s.mean, s.median, s.rmse, s.sd}) {
      if (std::isfinite(value)) {
        largest = std::max(largest, std::abs(value));
        any = true;
      }
    }
  }
  if (any && largest < 0.1) return {"mm", 1000.0};
  return {unit_, 1.0};
}

std::string MetricTable::ToMarkdown(int decimals) const {
  const auto [unit, factor] = DisplayUnit();
  std::ostringstream out;
  out << "**" << MarkdownEscape(title_) << " (" << unit << ")**\n\n| Dataset |";
  for (const std::string& method : methods_) {
    for (const char* column : {"Mean", "Median", "RMSE", "SD"}) {
      out << ' ' << MarkdownEscape(method) << ' ' << column << " (" << unit << ") |";
    }
  }
  out << "\n|---|";
  for (size_t m = 0; m < methods_.size(); ++m) out << "---:|---:|---:|---:|";
  out << '\n';
  bool any_empty = false;
  auto row = [&](const std::string& label, auto statistics_of) {
    out << "| " << MarkdownEscape(label) << " |";
    for (const std::string& method : methods_) {
      const ErrorStatistics s = statistics_of(method);
      if (s.count == 0) any_empty = true;
      for (double value : {s.mean, s.median, s.rmse, s.sd}) {
        out << ' ' << FormatFixed(s.count > 0 ? value * factor : kNaN, decimals) << " |";
      }
    }
    out << '\n';
  };
  for (const std::string& flight : flights_) {
    row(flight, [&](const std::string& method) {
      const ErrorStatistics* s = Find(flight, method);
      return s != nullptr ? *s : ComputeStatistics({});
    });
  }
  row("Total", [&](const std::string& method) { return Total(method); });
  row("Pooled", [&](const std::string& method) { return Pooled(method); });
  out << "\nTotal: mean of the per-flight statistics (as in the paper). Pooled: all samples of "
         "all flights together.\n";
  if (any_empty) {
    out << "\n–: no samples." << (empty_note_.empty() ? "" : " " + empty_note_) << '\n';
  }
  return out.str();
}

std::string MetricTable::ToCsv() const {
  std::ostringstream out;
  out << "dataset";
  for (const std::string& method : methods_) {
    for (const char* column : {"mean", "median", "rmse", "sd", "min", "max"}) {
      out << ',' << CsvField(method + "_" + column + "_" + unit_);
    }
    out << ',' << CsvField(method + "_count");
  }
  out << '\n';
  auto row = [&](const std::string& label, auto statistics_of) {
    out << CsvField(label);
    for (const std::string& method : methods_) {
      const ErrorStatistics s = statistics_of(method);
      for (double value : {s.mean, s.median, s.rmse, s.sd, s.min, s.max}) {
        out << ',' << (s.count > 0 ? FormatFull(value) : "");
      }
      out << ',' << s.count;
    }
    out << '\n';
  };
  for (const std::string& flight : flights_) {
    row(flight, [&](const std::string& method) {
      const ErrorStatistics* s = Find(flight, method);
      return s != nullptr ? *s : ComputeStatistics({});
    });
  }
  row("Total", [&](const std::string& method) { return Total(method); });
  row("Pooled", [&](const std::string& method) { return Pooled(method); });
  return out.str();
}

std::string MetricTable::ToLatex(int decimals) const {
  const auto [unit, factor] = DisplayUnit();
  std::ostringstream out;
  const size_t groups = methods_.size();
  out << "\\begin{table*}[htbp]\n\t\\centering\n\t\\caption{" << LatexEscape(title_)
      << " of the estimated trajectory.}\n\t\\begin{tabular}{c";
  for (size_t m = 0; m < groups; ++m) out << (m + 1 < groups ? "cccc|" : "cccc");
  out << "}\n\t\t\\hline\n\t\t";
  for (size_t m = 0; m < groups; ++m) {
    out << " & \\multicolumn{4}{c" << (m + 1 < groups ? "|" : "") << "}{\\textbf{"
        << LatexEscape(methods_[m]) << "}}";
  }
  out << " \\\\\n\t\tDataset";
  for (size_t m = 0; m < groups; ++m) {
    for (const char* column : {"Mean", "Median", "RMSE", "SD"}) {
      out << " & \\textbf{" << column << " (" << unit << ")}";
    }
  }
  out << " \\\\ \\hline\n";
  auto row = [&](const std::string& label, auto statistics_of) {
    out << "\t\t" << LatexEscape(label);
    for (const std::string& method : methods_) {
      const ErrorStatistics s = statistics_of(method);
      for (double value : {s.mean, s.median, s.rmse, s.sd}) {
        const std::string text = FormatFixed(s.count > 0 ? value * factor : kNaN, decimals);
        out << " & " << (text == "–" ? "--" : text);
      }
    }
    out << " \\\\\n";
  };
  for (const std::string& flight : flights_) {
    row(flight, [&](const std::string& method) {
      const ErrorStatistics* s = Find(flight, method);
      return s != nullptr ? *s : ComputeStatistics({});
    });
  }
  out << "\t\t\\hline\n";
  row("Total", [&](const std::string& method) { return Total(method); });
  row("Pooled", [&](const std::string& method) { return Pooled(method); });
  out << "\t\t\\hline\n\t\\end{tabular}\n\\end{table*}\n";
  return out.str();
}

}  // namespace pavemap
