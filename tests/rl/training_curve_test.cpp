// The training curve: drawn from a run's metrics.csv and evaluations.csv, whatever their length.
#include "rl/training_curve.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "test_util.h"
#include "util/plot.h"

namespace titanrl {
namespace {

void WriteText(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// A run of one episode has no span of episodes: the figure takes gnuplot's own range (a fixed
// [1:1] range is an error to gnuplot); a longer run shares its episode axis between panels.
TEST(TrainingCurveTest, DrawsRunsOfOneEpisodeAndMore) {
  if (!GnuplotAvailable()) GTEST_SKIP() << "gnuplot is not installed";
  testing::TempDir dir;
  const std::string metrics = dir.path() + "/metrics.csv",
                    evaluations = dir.path() + "/evaluations.csv";
  WriteText(metrics, "episode,episode_reward,average_reward,episode_q0\n1,-20,-20,-1\n");
  WriteText(evaluations,
            "episode,episode_return,selection_cases,selection_successes,score\n1,-20,4,1,1.5\n");
  ASSERT_TRUE(WriteTrainingCurve(dir.path() + "/one.png", metrics, evaluations, "one"));
  EXPECT_TRUE(IsFigureFile(dir.path() + "/one.png"));
  WriteText(metrics,
            "episode,episode_reward,average_reward,episode_q0\n1,-20,-20,-1\n2,-10,-15,-0.5\n"
            "3,-5,-11,-0.2\n");
  WriteText(evaluations,
            "episode,episode_return,selection_cases,selection_successes,score\n2,-10,4,2,2.5\n");
  ASSERT_TRUE(WriteTrainingCurve(dir.path() + "/three.png", metrics, evaluations, "three"));
  EXPECT_TRUE(IsFigureFile(dir.path() + "/three.png"));
  // no metrics: nothing drawn
  WriteText(metrics, "episode,episode_reward,average_reward,episode_q0\n");
  EXPECT_FALSE(WriteTrainingCurve(dir.path() + "/none.png", metrics, evaluations, "none"));
}

}  // namespace
}  // namespace titanrl
