#pragma once
// Headless plots through gnuplot (gnuplot-nox): panels of line series laid out in a grid,
// written to PNG (pngcairo) or SVG by the output file's extension. Data travel inline as
// gnuplot datablocks; the image is written to a temporary file and renamed into place.

#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace titanrl {

/// One curve.
struct PlotSeries {
  std::string title;
  std::vector<double> x, y;
  bool right_axis = false;      ///< plot against the y2 axis
  std::string style = "lines";  ///< gnuplot "with" clause, e.g. "lines lw 2", "points pt 7"
};

/// One panel (subplot).
struct PlotPanel {
  std::string title, x_label, y_label, y2_label;
  bool log_x = false, log_y = false, log_y2 = false;
  std::vector<PlotSeries> series;
  /// Axis limits; NaN: from the data
  double x_min = kAuto, x_max = kAuto, y_min = kAuto, y_max = kAuto, y2_min = kAuto, y2_max = kAuto;
  /// gnuplot "set key" arguments of this panel ("" = top right, boxed)
  std::string key;
  static constexpr double kAuto = std::numeric_limits<double>::quiet_NaN();
};

/// A figure: panels in `columns` columns.
struct Figure {
  std::string title;
  int columns = 1;
  int width_px = 1200, height_px = 900;
  std::vector<PlotPanel> panels;
};

/// An axis range around `values` with a margin (6 % of their span, at least 5 % of the largest
/// magnitude or 0.05), so that a curve held at a bound does not lie on the frame; NaNs when empty.
std::pair<double, double> PaddedRange(const std::vector<double>& values);

/// Renders the figure to `path` (.png or .svg). Throws InputError for another extension and
/// std::runtime_error when gnuplot fails or is missing.
void WriteFigure(const std::string& path, const Figure& figure);

/// Throws InputError naming `field` unless path ends in .png or .svg.
void ValidatePlotPath(const std::string& path, const std::string& field);

/// True when `path` holds a PNG or an SVG image (its signature: what an image output such as
/// `atmosphere --plot` may replace).
bool IsFigureFile(const std::string& path);

/// True when a gnuplot executable is on PATH.
bool GnuplotAvailable();

}  // namespace titanrl
