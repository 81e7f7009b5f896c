#pragma once
// The flight figures, every one built here on util/plot: a flight's time histories (simulate,
// land, train's final flight), the level flights from a trim (trim), the optimum against its
// initial guess (optimize), the evaluation's nominal flights and touchdown scatter, and the
// atmosphere profiles (atmosphere). The training curve is drawn by rl/training_curve, because the
// trainer writes it while it runs (rl sits below this layer), and a sweep's figures by
// app/sweep_report, from the sweep's own records.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "sim/atmosphere.h"
#include "sim/simulator.h"
#include "util/plot.h"

namespace titanrl {

struct EvaluationResult;
struct TouchdownLimits;

/// One quantity of a trajectory sample, in the unit a figure shows it in.
using SampleValue = double (*)(const TrajectorySample&);

namespace sample_value {
double TimeS(const TrajectorySample& s);
double AltitudeKm(const TrajectorySample& s);
double AltitudeM(const TrajectorySample& s);
double DownSpeedMs(const TrajectorySample& s);   ///< vertical speed, positive downwards
double AlongSpeedMs(const TrajectorySample& s);  ///< horizontal speed
double SpeedMs(const TrajectorySample& s);       ///< airspeed
double AlphaDeg(const TrajectorySample& s);
double ThrustN(const TrajectorySample& s);
double MassKg(const TrajectorySample& s);
double DownrangeKm(const TrajectorySample& s);  ///< ground distance flown
double HeatingRate(const TrajectorySample& s);  ///< sqrt(rho) v^3, sqrt(kg/m^3) (m/s)^3
double DynamicPressurePa(const TrajectorySample& s);
}  // namespace sample_value

/// y(sample) against x(sample), every sample.
PlotSeries SampleSeries(const std::string& title, const std::vector<TrajectorySample>& samples,
                        SampleValue x, SampleValue y, const std::string& style = "lines");

/// y(sample) against the time to touchdown (seconds, negative) over the flight's last
/// window_s seconds.
PlotSeries FinalApproachSeries(const std::string& title,
                               const std::vector<TrajectorySample>& samples, SampleValue y,
                               double window_s, const std::string& style = "lines");

/// A flight's time histories: altitude, speeds (log), the controls, heating rate and dynamic
/// pressure; a flight at constant controls says them in the title instead of a controls panel.
void WriteTrajectoryPlot(const std::string& path, const std::vector<TrajectorySample>& samples,
                         const std::string& title);

/// The optimum against its initial guess: the whole flight (from replays sampled coarsely)
/// and its last two minutes against the time to touchdown (from replays sampled densely: the
/// flare lasts seconds).
void WriteOptimumPlot(const std::string& path, const std::vector<TrajectorySample>& best,
                      const std::vector<TrajectorySample>& guess,
                      const std::vector<TrajectorySample>& best_dense,
                      const std::vector<TrajectorySample>& guess_dense, const std::string& title);

/// The nominal flight of every contender that flew (Figures 15.8 and 15.13), and the last two
/// minutes of those that touched down against the time to touchdown, with the success limits.
void WriteNominalPlot(const std::string& path, const EvaluationResult& result,
                      const TouchdownLimits& limits);

/// The worst failed flights of each contender (WorstFailedFlights) whose trajectories were kept,
/// over its nominal flight: altitude, speed vs altitude, and the last two minutes' vertical
/// speed of those that touched down. False (and no file) when there is none to show.
bool WriteWorstFlightsPlot(const std::string& path, const EvaluationResult& result,
                           const TouchdownLimits& limits);

/// The `sigmas`-sigma ellipse of the points' sample covariance, as a closed curve.
PlotSeries CovarianceEllipse(const std::vector<double>& x, const std::vector<double>& y,
                             double sigmas);
/// The soft-landing rate over the first N dispersed cases (in case order) with its Wilson
/// interval, per contender: whether the campaign's estimate has settled.
void WriteSuccessConvergencePlot(const std::string& path, const EvaluationResult& r);
/// The robustness curves of summary.json "robustness" (RobustnessCurves): per family a panel of
/// the soft-landing rate against the stress level, a line per contender with its Wilson
/// interval dashed.
void WriteRobustnessPlot(const std::string& path, const nlohmann::json& robustness);
/// With a site: per Monte-Carlo scenario a panel of the distribution of the touchdowns' misses
/// (the share of touchdowns within a distance, against the distance on a log axis), a line per
/// contender, the site's tolerance marked. False (nothing written) when no flight has a miss.
bool WriteMissPlot(const std::string& path, const EvaluationResult& r, double tolerance_m);
/// Every touchdown's speeds, vertical against horizontal, with the success box of `limits` and
/// each contender's 3-sigma covariance ellipse of its dispersed touchdowns.
void WriteTouchdownScatterPlot(const std::string& path, const EvaluationResult& result,
                               const TouchdownLimits& limits);

/// A level flight from a trim (trim): the trim's altitude and speed and the flight's samples.
struct LevelFlight {
  double altitude_km = 0.0;
  double speed_ms = 0.0;
  std::vector<TrajectorySample> samples;
};

/// Figure 15.5: the altitude and speed change of each level flight from its trim.
void WriteLevelFlightPlot(const std::string& path, const std::vector<LevelFlight>& flights,
                          const std::string& title);

/// Figure 15.3: density (log) and temperature, and the speed of sound, of each atmosphere on
/// the altitude grid.
void WriteAtmospherePlot(const std::string& path, const std::vector<Atmosphere>& atmospheres,
                         const std::vector<double>& grid_km, const std::string& title);

/// The colour a contender (a ContenderNames() entry) has in every figure.
std::string ContenderColour(const std::string& contender);

}  // namespace titanrl
