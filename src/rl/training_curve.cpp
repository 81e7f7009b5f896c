#include "rl/training_curve.h"

#include <algorithm>
#include <vector>

#include "util/csv.h"
#include "util/plot.h"

namespace titanrl {

bool WriteTrainingCurve(const std::string& path, const std::string& metrics_csv,
                        const std::string& evaluations_csv, const std::string& title) {
  const auto m =
      ReadCsvNumbers(metrics_csv, {"episode", "episode_reward", "average_reward", "episode_q0"});
  if (m[0].empty()) return false;
  PlotPanel returns;
  returns.title =
      title + " - returns (Figure 15.12); the critic's Q0 is a discounted value, on the right axis";
  returns.x_label = "episode";
  returns.y_label = "return";
  returns.y2_label = "Q0 (discounted)";
  returns.series = {{"episode return", m[0], m[1], false, "lines lc rgb '#9ecae1' lw 1"},
                    {"average return", m[0], m[2], false, "lines lc rgb '#08519c' lw 2"},
                    {"Q0 of the start", m[0], m[3], true, "lines lc rgb '#e6550d' lw 1 dt 2"}};
  returns.key = "above horizontal box";
  std::vector<PlotPanel> panels{returns};
  const auto e = ReadCsvNumbers(evaluations_csv, {"episode", "episode_return", "selection_cases",
                                                  "selection_successes", "score"});
  if (!e[0].empty()) {
    // the checkpoint best_policy.pt holds: the highest score (the trainer's rule, first wins)
    std::size_t best = 0;
    for (std::size_t k = 1; k < e[4].size(); ++k) {
      if (e[4][k] > e[4][best]) best = k;
    }
    returns.series.push_back(
        {"checkpoint, nominal flight", e[0], e[1], false, "points pt 7 ps 0.8 lc rgb '#31a354'"});
    returns.series.push_back({"selected (best_policy.pt)",
                              {e[0][best]},
                              {e[1][best]},
                              false,
                              "points pt 6 ps 3 lw 2 lc rgb '#a50f15'"});
    PlotPanel selection;
    selection.title = "Checkpoint selection: soft landings of the selection cases";
    selection.x_label = "episode";
    selection.y_label = "soft landings, %";
    selection.y_min = -2.0;
    selection.y_max = 102.0;
    selection.key = "center left box opaque";
    std::vector<double> soft;
    for (std::size_t k = 0; k < e[0].size(); ++k)
      soft.push_back(e[2][k] > 0 ? 100.0 * e[3][k] / e[2][k] : 0.0);
    selection.series = {
        {"selection cases soft", e[0], soft, false, "linespoints pt 7 ps 0.6 lc rgb '#31a354'"},
        {"selected (best_policy.pt)",
         {e[0][best]},
         {soft[best]},
         false,
         "points pt 6 ps 3 lw 2 lc rgb '#a50f15'"}};
    panels = {returns, selection};
  }
  // the panels share the episode axis: the first episode to the last trained (gnuplot's own
  // range for a run of one episode, which has no span)
  const double first = m[0].front(),
               last = std::max(m[0].back(), e[0].empty() ? m[0].back() : e[0].back());
  if (last > first) {
    for (PlotPanel& panel : panels) {
      panel.x_min = first;
      panel.x_max = last;
    }
  }
  Figure figure;
  figure.columns = 1;
  figure.width_px = 1100;
  figure.height_px = panels.size() > 1 ? 900 : 600;
  figure.panels = panels;
  WriteFigure(path, figure);
  return true;
}

}  // namespace titanrl
