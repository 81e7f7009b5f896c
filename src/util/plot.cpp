#include "util/plot.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "util/error.h"
#include "util/files.h"

namespace titanrl {

namespace {

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string Extension(const std::string& path) {
  const std::string ext = std::filesystem::path(path).extension().string();
  std::string lower;
  for (char c : ext) lower += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return lower;
}

}  // namespace

void ValidatePlotPath(const std::string& path, const std::string& field) {
  const std::string ext = Extension(path);
  Require(ext == ".png" || ext == ".svg", field, path, "extension must be .png or .svg");
}

bool GnuplotAvailable() { return std::system("command -v gnuplot >/dev/null 2>&1") == 0; }

void WriteFigure(const std::string& path, const Figure& fig) {
  const std::string ext = Extension(path);
  std::ostringstream gp;
  gp.precision(12);
  if (ext == ".png") {
    gp << "set terminal pngcairo noenhanced size " << fig.width_px << "," << fig.height_px
       << " font 'Sans,10'\n";
  } else if (ext == ".svg") {
    gp << "set terminal svg noenhanced size " << fig.width_px << "," << fig.height_px
       << " font 'Sans,10' background rgb 'white'\n";
  } else {
    ValidatePlotPath(path, "plot file");
  }
  const std::string tmp = TemporarySibling(path) + ext;
  gp << "set output " << Quote(tmp) << "\n";
  // data blocks
  int block = 0;
  for (const PlotPanel& panel : fig.panels) {
    for (const PlotSeries& s : panel.series) {
      gp << "$d" << block++ << " << EOD\n";
      for (std::size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) gp << s.x[i] << " " << s.y[i] << "\n";
      }
      gp << "EOD\n";
    }
  }
  const int rows = static_cast<int>((fig.panels.size() + fig.columns - 1) / fig.columns);
  gp << "set multiplot layout " << rows << "," << fig.columns;
  if (!fig.title.empty()) gp << " title " << Quote(fig.title);
  gp << "\nset grid\nset key top right box opaque\n";
  block = 0;
  for (const PlotPanel& panel : fig.panels) {
    gp << "unset logscale\nunset y2tics\nset ytics mirror\nset autoscale\n";
    gp << "set title " << Quote(panel.title) << "\nset xlabel " << Quote(panel.x_label)
       << "\nset ylabel " << Quote(panel.y_label) << "\n";
    bool any_right = false;
    for (const PlotSeries& s : panel.series) any_right |= s.right_axis;
    if (any_right) {
      gp << "set ytics nomirror\nset y2tics\nset y2label " << Quote(panel.y2_label) << "\n";
    } else {
      gp << "unset y2label\n";
    }
    if (panel.log_x) gp << "set logscale x\n";
    if (panel.log_y) gp << "set logscale y\n";
    if (panel.log_y2) gp << "set logscale y2\n";
    gp << "plot ";
    if (panel.series.empty()) gp << "NaN notitle";
    for (std::size_t i = 0; i < panel.series.size(); ++i) {
      const PlotSeries& s = panel.series[i];
      gp << (i ? ", " : "") << "$d" << block++ << " using 1:2" << (s.right_axis ? " axes x1y2" : "")
         << " with " << s.style << " title " << Quote(s.title);
    }
    gp << "\n";
  }
  gp << "unset multiplot\nset output\n";

  const std::string script = TemporarySibling(path) + ".gp";
  WriteTextAtomic(script, gp.str());
  const std::string command = "gnuplot " + Quote(script) + " 2>" + Quote(script + ".log");
  const int rc = std::system(command.c_str());
  std::error_code ec;
  std::string log;
  if (rc != 0) {
    try {
      log = ReadTextFile(script + ".log", "gnuplot log");
    } catch (...) {
    }
  }
  std::filesystem::remove(script, ec);
  std::filesystem::remove(script + ".log", ec);
  if (rc != 0 || !std::filesystem::exists(tmp)) {
    std::filesystem::remove(tmp, ec);
    if (!GnuplotAvailable()) throw std::runtime_error("gnuplot not found on PATH (run tools/setup)");
    throw std::runtime_error("gnuplot failed writing " + path + ": " + log.substr(0, 400));
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + ec.message());
}

}  // namespace titanrl
