#include "util/plot.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "util/error.h"
#include "util/files.h"

namespace titanrl {

namespace {

// A gnuplot single-quoted string: gnuplot performs neither backslash escapes nor backquote
// command substitution inside one, and '' is its only escape. Control characters (a newline
// would end the command) become '?': user-derived titles and labels stay data.
std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (c == '\'') {
      out += "''";
    } else if (u < 0x20 || u == 0x7f) {
      out += '?';
    } else {
      out += c;
    }
  }
  return out + "'";
}

// The gnuplot executable on PATH, or "".
std::string FindGnuplot() {
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path != nullptr ? path : "/usr/bin:/bin");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    if (dir.empty()) continue;
    const std::string candidate = dir + "/gnuplot";
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return "";
}

extern "C" char** environ;

// Runs gnuplot in `dir` on the script file `script` (a name inside dir) as its standard input,
// its standard error into `log` (a name inside dir), without a shell. Returns its exit status
// (-1 when it could not be started).
int RunGnuplot(const std::string& gnuplot, const std::string& dir, const std::string& script,
               const std::string& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addchdir_np(&actions, dir.c_str());
  posix_spawn_file_actions_addopen(&actions, 0, script.c_str(), O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  std::string arg0 = "gnuplot";
  char* argv[] = {arg0.data(), nullptr};
  pid_t pid = 0;
  const int spawned = posix_spawn(&pid, gnuplot.c_str(), &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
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

bool GnuplotAvailable() { return !FindGnuplot().empty(); }

bool IsFigureFile(const std::string& path) {
  return FileStartsWith(path, std::string("\x89PNG\r\n\x1a\n", 8)) ||
         FileStartsWith(path, "<?xml") || FileStartsWith(path, "<svg");
}

namespace {

// gnuplot reports a failed write (a full disk) only on its standard error and may exit 0: an
// image is complete when it ends as its format ends (PNG's IEND chunk, SVG's closing tag).
bool CompleteImage(const std::string& path, const std::string& ext) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec || size < 12) return false;
  std::ifstream in(path, std::ios::binary);
  const std::streamoff tail = std::min<std::streamoff>(static_cast<std::streamoff>(size), 64);
  in.seekg(-tail, std::ios::end);
  std::string end(static_cast<std::size_t>(tail), '\0');
  in.read(end.data(), tail);
  if (!in) return false;
  if (ext == ".png") return end.compare(end.size() - 12, 8, std::string("\0\0\0\0IEND", 8)) == 0;
  return end.find("</svg>") != std::string::npos;
}

}  // namespace

std::pair<double, double> PaddedRange(const std::vector<double>& values) {
  if (values.empty()) return {PlotPanel::kAuto, PlotPanel::kAuto};
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  const double margin = std::max(0.06 * (*hi - *lo), 0.05 * std::max(std::fabs(*hi), 1.0));
  return {*lo - margin, *hi + margin};
}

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
  // gnuplot runs in the figure's directory and writes a file whose name we chose: no
  // user-derived path reaches its script
  const std::filesystem::path target(path);
  const std::string dir = target.has_parent_path() ? target.parent_path().string() : ".";
  static std::atomic<unsigned> counter{0};
  const std::string stem =
      ".titanrl-plot-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
  const std::string tmp_name = stem + ext;
  const std::string tmp = dir + "/" + tmp_name;
  gp << "set output " << Quote(tmp_name) << "\n";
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
    gp << "unset logscale\nunset y2tics\nset ytics mirror\nset autoscale\nset xrange [*:*]\n"
          "set yrange [*:*]\nset y2range [*:*]\nset format x\nset format y\nset format y2\n";
    gp << "set title " << Quote(panel.title) << "\nset xlabel " << Quote(panel.x_label)
       << "\nset ylabel " << Quote(panel.y_label) << "\n";
    bool any_right = false;
    for (const PlotSeries& s : panel.series) any_right |= s.right_axis;
    if (any_right) {
      gp << "set ytics nomirror\nset y2tics\nset y2label " << Quote(panel.y2_label) << "\n";
    } else {
      gp << "unset y2label\n";
    }
    auto range = [&](const char* axis, double low, double high) {
      if (!std::isfinite(low) && !std::isfinite(high)) return;
      gp << "set " << axis << "range [";
      if (std::isfinite(low)) gp << low;
      gp << ":";
      if (std::isfinite(high)) gp << high;
      gp << "]\n";
    };
    range("x", panel.x_min, panel.x_max);
    range("y", panel.y_min, panel.y_max);
    range("y2", panel.y2_min, panel.y2_max);
    gp << "set key default\nset key " << (panel.key.empty() ? "top right box opaque" : panel.key)
       << "\n";
    // log axes label their decades as 1e-05 ... 0.01 ... 1000 (gnuplot's default pads them to
    // one width, 0.000010 ... 1000.0000, and they overlap)
    if (panel.log_x) gp << "set logscale x\nset format x '%g'\n";
    if (panel.log_y) gp << "set logscale y\nset format y '%g'\n";
    if (panel.log_y2) gp << "set logscale y2\nset format y2 '%g'\n";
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

  const std::string gnuplot = FindGnuplot();
  if (gnuplot.empty()) throw std::runtime_error("gnuplot not found on PATH (run tools/setup)");
  const std::string script = dir + "/" + stem + ".gp", log_path = dir + "/" + stem + ".log";
  std::error_code ec;
  std::string log;
  int rc = -1;
  try {
    WriteTextAtomic(script, gp.str());
    rc = RunGnuplot(gnuplot, dir, stem + ".gp", stem + ".log");
    if (rc != 0) log = ReadTextFile(log_path, "gnuplot log");
    for (char& c : log) c = c == '\n' ? ' ' : c;
  } catch (...) {
  }
  std::filesystem::remove(script, ec);
  std::filesystem::remove(log_path, ec);
  // gnuplot reports a failed write (a full disk) only on its standard error: a figure is
  // accepted when gnuplot succeeded silently and the file is not empty
  const bool written = CompleteImage(tmp, ext);
  if (rc != 0 || !written) {
    std::filesystem::remove(tmp, ec);
    const std::string why = rc == 0 ? "the image it wrote is incomplete (a full disk?)"
                                    : "exit status " + std::to_string(rc) +
                                          (log.empty() ? "" : ": " + log.substr(0, 400));
    throw std::runtime_error("gnuplot failed writing " + path + ": " + why);
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw std::runtime_error("cannot rename " + tmp + " to " + path + ": " + ec.message());
}

}  // namespace titanrl
