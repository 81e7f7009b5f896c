#include "eval/figures.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

#include "eval/evaluator.h"
#include "eval/flight_outputs.h"
#include "eval/metrics.h"
#include "sim/units.h"

namespace titanrl {

namespace sample_value {
double TimeS(const TrajectorySample& s) { return s.t_s; }
double AltitudeKm(const TrajectorySample& s) { return s.x[0]; }
double AltitudeM(const TrajectorySample& s) { return kMetersPerKm * s.x[0]; }
double DownSpeedMs(const TrajectorySample& s) { return -kMetersPerKm * s.x[1]; }
double AlongSpeedMs(const TrajectorySample& s) { return kMetersPerKm * s.x[2]; }
double SpeedMs(const TrajectorySample& s) { return s.point.speed_ms; }
double AlphaDeg(const TrajectorySample& s) { return s.u.alpha_rad * kRadToDeg; }
double ThrustN(const TrajectorySample& s) { return s.u.thrust_n; }
double MassKg(const TrajectorySample& s) { return s.mass_kg; }
double DownrangeKm(const TrajectorySample& s) { return s.downrange_km; }
double HeatingRate(const TrajectorySample& s) { return s.point.heating_rate; }
double DynamicPressurePa(const TrajectorySample& s) { return s.point.dynamic_pressure_pa; }
}  // namespace sample_value

namespace {

namespace sv = sample_value;

// speeds on a log axis (the last metres per second show), floored at 1 mm/s
void FloorForLogAxis(PlotSeries* s) {
  for (double& y : s->y) y = std::max(std::fabs(y), 1e-3);
}

bool Constant(const std::vector<double>& v) {
  return v.empty() || std::all_of(v.begin(), v.end(), [&](double x) { return x == v.front(); });
}

// A linear panel of time histories.
PlotPanel LinearPanel(const std::string& name, const char* x_label, const char* y_label,
                      const char* y2_label, std::vector<PlotSeries> lines) {
  PlotPanel panel;
  panel.title = name;
  panel.x_label = x_label;
  panel.y_label = y_label;
  panel.y2_label = y2_label;
  panel.series = std::move(lines);
  return panel;
}

// The range of y(sample) over the trajectories, padded, into the panel's left or right axis,
// so that a control held at its bound does not lie on the frame.
void PadAxis(PlotPanel* panel, const std::vector<const std::vector<TrajectorySample>*>& flights,
             SampleValue y, bool right) {
  std::vector<double> values;
  for (const auto* flight : flights) {
    for (const auto& p : *flight) values.push_back(y(p));
  }
  if (values.empty()) return;
  std::tie(right ? panel->y2_min : panel->y_min, right ? panel->y2_max : panel->y_max) =
      PaddedRange(values);
}

PlotSeries OnRightAxis(PlotSeries s) {
  s.right_axis = true;
  return s;
}

// speed against altitude (log-log) over the airborne samples (the ground point has no log)
PlotSeries SpeedVsAltitude(const std::string& title, const std::vector<TrajectorySample>& s,
                           const std::string& style) {
  std::vector<TrajectorySample> airborne;
  std::copy_if(s.begin(), s.end(), std::back_inserter(airborne),
               [](const TrajectorySample& p) { return p.x[0] > 1e-7; });
  return SampleSeries(title, airborne, sample_value::AltitudeKm, sample_value::SpeedMs, style);
}

// a success limit over a final-approach window
PlotSeries LimitLine(double window_s, double limit) {
  return {"limit", {-window_s, 0.0}, {limit, limit}, false, "lines dt 3 lw 2 lc rgb '#333333'"};
}

const FlightRecord* NominalFlight(const EvaluationResult& r, const std::string& contender) {
  for (const auto& f : r.flights) {
    if (ToString(f.contender) == contender && f.flight_case.scenario == Scenario::kNominal)
      return &f;
  }
  return nullptr;
}

}  // namespace

PlotSeries SampleSeries(const std::string& title, const std::vector<TrajectorySample>& samples,
                        SampleValue x, SampleValue y, const std::string& style) {
  PlotSeries s{title, {}, {}, false, style};
  for (const auto& p : samples) {
    s.x.push_back(x(p));
    s.y.push_back(y(p));
  }
  return s;
}

PlotSeries FinalApproachSeries(const std::string& title,
                               const std::vector<TrajectorySample>& samples, SampleValue y,
                               double window_s, const std::string& style) {
  PlotSeries s{title, {}, {}, false, style};
  if (samples.empty()) return s;
  const double t_end = samples.back().t_s;
  for (const auto& p : samples) {
    if (t_end - p.t_s > window_s) continue;
    s.x.push_back(p.t_s - t_end);
    s.y.push_back(y(p));
  }
  return s;
}

void WriteTrajectoryPlot(const std::string& path, const std::vector<TrajectorySample>& samples,
                         const std::string& title) {
  auto series = [&](const char* name, SampleValue y, const std::string& style = "lines") {
    return SampleSeries(name, samples, sv::TimeS, y, style);
  };
  auto speed = [](const TrajectorySample& s) { return kMetersPerKm * std::hypot(s.x[1], s.x[2]); };
  PlotSeries total = series("total", speed, "lines lw 2"),
             along = series("horizontal", sv::AlongSpeedMs);
  for (PlotSeries* s : {&total, &along}) FloorForLogAxis(s);
  const PlotSeries alpha = series("alpha", sv::AlphaDeg, "steps lw 2"),
                   thrust = OnRightAxis(series("thrust", sv::ThrustN, "steps lw 1 dt 2"));

  Figure fig;
  fig.title = title;
  fig.columns = 2;
  PlotPanel altitude = LinearPanel("Altitude", "time (s)", "altitude (km)", "",
                                   {series("altitude", sv::AltitudeKm)});
  altitude.y_min = 0.0;
  altitude.key = "off";
  PlotPanel speeds =
      LinearPanel("Speeds (log scale)", "time (s)", "speed (m/s)", "", {total, along});
  speeds.log_y = true;
  speeds.key = "bottom left box opaque";
  // linear: a climb (negative) shows, which a log axis would hide
  PlotPanel vertical =
      LinearPanel("Vertical speed (down; below zero a climb)", "time (s)", "vertical speed (m/s)",
                  "", {series("vertical (down)", sv::DownSpeedMs)});
  vertical.key = "off";
  // log axes: the heating of the last hours is orders of magnitude below the entry's
  PlotSeries heating_rate = series("heating rate", sv::HeatingRate),
             dynamic_pressure =
                 OnRightAxis(series("dynamic pressure", sv::DynamicPressurePa, "lines dt 2"));
  for (PlotSeries* s : {&heating_rate, &dynamic_pressure}) FloorForLogAxis(s);
  PlotPanel heating = LinearPanel("Heating and dynamic pressure (log scales)", "time (s)",
                                  "heating rate, sqrt(kg/m^3) (m/s)^3", "dynamic pressure (Pa)",
                                  {heating_rate, dynamic_pressure});
  heating.log_y = heating.log_y2 = true;
  heating.key = "top right box opaque";
  if (Constant(alpha.y) && Constant(thrust.y)) {
    // constant controls: said in the title instead of a panel of flat lines
    if (!alpha.y.empty()) {
      fig.title += " (alpha " + Fixed(alpha.y.front(), 1) + " deg, thrust " +
                   Fixed(thrust.y.front(), 0) + " N throughout)";
    }
    fig.panels = {altitude, speeds, vertical, heating};
  } else {
    PlotPanel controls =
        LinearPanel("Controls", "time (s)", "alpha (deg)", "thrust (N)", {alpha, thrust});
    std::tie(controls.y_min, controls.y_max) = PaddedRange(alpha.y);
    std::tie(controls.y2_min, controls.y2_max) = PaddedRange(thrust.y);
    fig.panels = {altitude, speeds, vertical, controls, heating};
    fig.height_px = 1350;
  }
  const PlotSeries mass = series("mass", sv::MassKg, "lines lw 2");
  if (!Constant(mass.y)) {
    PlotPanel panel =
        LinearPanel("Mass (the propellant burnt)", "time (s)", "mass (kg)", "", {mass});
    panel.key = "off";
    fig.panels.push_back(panel);
    fig.height_px = 1350;
  }
  WriteFigure(path, fig);
}

void WriteOptimumPlot(const std::string& path, const std::vector<TrajectorySample>& best,
                      const std::vector<TrajectorySample>& guess,
                      const std::vector<TrajectorySample>& best_dense,
                      const std::vector<TrajectorySample>& guess_dense, const std::string& title) {
  constexpr double kWindowS = 120.0;
  auto series = [](const std::vector<TrajectorySample>& v, const std::string& name, SampleValue y,
                   const std::string& style) { return SampleSeries(name, v, sv::TimeS, y, style); };
  auto approach = [&](const std::vector<TrajectorySample>& v, const std::string& name,
                      SampleValue y, const std::string& style) {
    return FinalApproachSeries(name, v, y, kWindowS, style);
  };
  auto both = [&](SampleValue y, const std::string& best_style, const std::string& guess_style) {
    return std::vector<PlotSeries>{series(best, "optimum", y, best_style),
                                   series(guess, "initial guess", y, guess_style)};
  };
  const std::vector<const std::vector<TrajectorySample>*> coarse{&best, &guess};
  const std::string opt = "lines lw 2", ini = "lines dt 2";
  PlotPanel alpha = LinearPanel("Angle of attack", "time (s)", "alpha (deg)", "",
                                both(sv::AlphaDeg, "steps lw 2", "steps dt 2"));
  PadAxis(&alpha, coarse, sv::AlphaDeg, false);
  PlotPanel thrust = LinearPanel("Thrust", "time (s)", "thrust (N)", "",
                                 both(sv::ThrustN, "steps lw 2", "steps dt 2"));
  PadAxis(&thrust, coarse, sv::ThrustN, false);
  const PlotSeries best_mass = series(best, "mass, optimum", sv::MassKg, "lines lw 2 lc 7");
  if (!Constant(best_mass.y)) {
    // the propellant left: the mass on the right axis (the guess may burn more than it has)
    thrust.title = "Thrust and mass (the propellant left)";
    thrust.y2_label = "mass (kg)";
    thrust.series.push_back(OnRightAxis(best_mass));
    thrust.series.push_back(
        OnRightAxis(series(guess, "mass, initial guess", sv::MassKg, "lines dt 2 lc 7")));
    thrust.key = "center left box opaque";
  }
  PlotPanel approach_controls = LinearPanel(
      "Final two minutes: controls", "time to touchdown (s)", "alpha (deg)", "thrust (N)",
      {approach(best_dense, "alpha, optimum", sv::AlphaDeg, "steps lw 2"),
       approach(guess_dense, "alpha, initial guess", sv::AlphaDeg, "steps dt 2"),
       OnRightAxis(approach(best_dense, "thrust, optimum", sv::ThrustN, "steps lw 2")),
       OnRightAxis(approach(guess_dense, "thrust, initial guess", sv::ThrustN, "steps dt 2"))});
  PadAxis(&approach_controls, coarse, sv::AlphaDeg, false);
  PadAxis(&approach_controls, coarse, sv::ThrustN, true);
  approach_controls.key = "center left box opaque";
  PlotPanel altitude =
      LinearPanel("Altitude", "time (s)", "altitude (km)", "", both(sv::AltitudeKm, opt, ini));
  altitude.y_min = 0.0;
  PlotPanel approach_altitude =
      LinearPanel("Final two minutes: altitude", "time to touchdown (s)", "altitude (m)", "",
                  {approach(best_dense, "optimum", sv::AltitudeM, opt),
                   approach(guess_dense, "initial guess", sv::AltitudeM, ini)});
  approach_altitude.y_min = 0.0;
  PlotPanel approach_speeds = LinearPanel(
      "Final two minutes: speeds", "time to touchdown (s)", "m/s", "",
      {approach(best_dense, "down, optimum", sv::DownSpeedMs, opt),
       approach(guess_dense, "down, initial guess", sv::DownSpeedMs, ini),
       approach(best_dense, "along, optimum", sv::AlongSpeedMs, "lines lw 2 lc 3"),
       approach(guess_dense, "along, initial guess", sv::AlongSpeedMs, "lines dt 2 lc 3")});
  approach_speeds.key = "center left box opaque";
  Figure fig;
  fig.title = title;
  fig.columns = 2;
  fig.height_px = 1875;
  PlotPanel ground_track =
      LinearPanel("Ground track: altitude against downrange", "downrange (km)", "altitude (km)", "",
                  {SampleSeries("optimum", best, sv::DownrangeKm, sv::AltitudeKm, opt),
                   SampleSeries("initial guess", guess, sv::DownrangeKm, sv::AltitudeKm, ini)});
  ground_track.y_min = 0.0;
  fig.panels = {
      ground_track,
      LinearPanel("Mass", "time (s)", "mass (kg)", "", both(sv::MassKg, opt, ini)),
      altitude,
      approach_altitude,
      LinearPanel("Vertical speed (down)", "time (s)", "m/s", "", both(sv::DownSpeedMs, opt, ini)),
      approach_speeds,
      LinearPanel("Horizontal speed", "time (s)", "m/s", "", both(sv::AlongSpeedMs, opt, ini)),
      approach_controls,
      alpha,
      thrust};
  WriteFigure(path, fig);
}

void WriteNominalPlot(const std::string& path, const EvaluationResult& r,
                      const TouchdownLimits& limits) {
  constexpr double kWindowS = 120.0;
  Figure fig;
  fig.title = "Nominal landing of every contender (Figures 15.8 and 15.13)";
  fig.columns = 2;
  fig.width_px = 1400;
  fig.height_px = 1800;
  PlotPanel altitude = LinearPanel("Altitude", "time (s)", "altitude (km)", "", {});
  altitude.y_min = 0.0;
  PlotPanel ground_track = LinearPanel("Ground track: altitude against downrange", "downrange (km)",
                                       "altitude (km)", "", {});
  ground_track.y_min = 0.0;
  PlotPanel speed =
      LinearPanel("Speed vs altitude", "altitude (km, log)", "speed (m/s, log)", "", {});
  speed.log_x = speed.log_y = true;
  PlotPanel controls = LinearPanel("Controls (alpha solid, thrust dashed)", "time (s)",
                                   "alpha (deg)", "thrust (N)", {});
  PlotPanel heating =
      LinearPanel("Heating rate", "time (s)", "sqrt(rho) v^3 (sqrt(kg/m^3) (m/s)^3, log)", "", {});
  heating.log_y = true;
  // the last two minutes against the time to touchdown: where success is decided
  PlotPanel approach_altitude =
      LinearPanel("Final two minutes: altitude", "time to touchdown (s)", "altitude (m)", "", {});
  approach_altitude.y_min = 0.0;
  PlotPanel approach_down = LinearPanel("Final two minutes: vertical speed (down)",
                                        "time to touchdown (s)", "m/s", "", {});
  PlotPanel approach_along =
      LinearPanel("Final two minutes: horizontal speed", "time to touchdown (s)", "m/s", "", {});
  PlotPanel approach_controls =
      LinearPanel("Final two minutes: controls (alpha solid, thrust dashed)",
                  "time to touchdown (s)", "alpha (deg)", "thrust (N)", {});
  // the last 15 s, where the flare happens (the two-minute panels squeeze it to their edge)
  constexpr double kFlareWindowS = 15.0;
  PlotPanel flare_altitude =
      LinearPanel("Final 15 s: altitude", "time to touchdown (s)", "altitude (m)", "", {});
  flare_altitude.y_min = 0.0;
  PlotPanel flare_down =
      LinearPanel("Final 15 s: vertical speed (down)", "time to touchdown (s)", "m/s", "", {});
  PlotPanel mass = LinearPanel("Mass (the propellant burnt)", "time (s)", "mass (kg)", "", {});
  bool mass_varies = false;
  std::vector<const std::vector<TrajectorySample>*> flown;
  for (const std::string& name : ContenderNames()) {
    const FlightRecord* rec = NominalFlight(r, name);
    if (rec == nullptr) continue;
    const auto& s = rec->trajectory;
    flown.push_back(&s);
    const std::string colour = " lc rgb '" + ContenderColour(name) + "'";
    const std::string solid = "lines lw 2" + colour, dashed = "lines lw 2 dt 2" + colour;
    const std::string steps = "steps lw 2" + colour, dashed_steps = "steps lw 2 dt 2" + colour;
    altitude.series.push_back(SampleSeries(name, s, sv::TimeS, sv::AltitudeKm, solid));
    ground_track.series.push_back(SampleSeries(name, s, sv::DownrangeKm, sv::AltitudeKm, solid));
    speed.series.push_back(SpeedVsAltitude(name, s, solid));
    controls.series.push_back(SampleSeries(name + " alpha", s, sv::TimeS, sv::AlphaDeg, steps));
    controls.series.push_back(
        OnRightAxis(SampleSeries(name + " thrust", s, sv::TimeS, sv::ThrustN, dashed_steps)));
    mass.series.push_back(SampleSeries(name, s, sv::TimeS, sv::MassKg, solid));
    mass_varies = mass_varies || !Constant(mass.series.back().y);
    PlotSeries hs = SampleSeries(name, s, sv::TimeS, sv::HeatingRate, solid);
    for (double& y : hs.y) y = std::max(y, 1e-3);  // log axis
    heating.series.push_back(hs);
    if (rec->outcome != FlightOutcome::kTouchdown) continue;  // no time to touchdown
    approach_altitude.series.push_back(
        FinalApproachSeries(name, s, sv::AltitudeM, kWindowS, solid));
    approach_down.series.push_back(FinalApproachSeries(name, s, sv::DownSpeedMs, kWindowS, solid));
    flare_altitude.series.push_back(
        FinalApproachSeries(name, s, sv::AltitudeM, kFlareWindowS, solid));
    flare_down.series.push_back(
        FinalApproachSeries(name, s, sv::DownSpeedMs, kFlareWindowS, solid));
    approach_along.series.push_back(
        FinalApproachSeries(name, s, sv::AlongSpeedMs, kWindowS, solid));
    approach_controls.series.push_back(
        FinalApproachSeries(name + " alpha", s, sv::AlphaDeg, kWindowS, steps));
    approach_controls.series.push_back(
        OnRightAxis(FinalApproachSeries(name + " thrust", s, sv::ThrustN, kWindowS, dashed_steps)));
  }
  // the success limits, over the window
  approach_down.series.push_back(LimitLine(kWindowS, limits.max_vertical_speed_ms));
  approach_along.series.push_back(LimitLine(kWindowS, limits.max_horizontal_speed_ms));
  flare_down.series.push_back(LimitLine(kFlareWindowS, limits.max_vertical_speed_ms));
  PadAxis(&controls, flown, sv::AlphaDeg, false);
  PadAxis(&controls, flown, sv::ThrustN, true);
  PadAxis(&approach_controls, flown, sv::AlphaDeg, false);
  PadAxis(&approach_controls, flown, sv::ThrustN, true);
  for (PlotPanel* p :
       {&approach_altitude, &approach_down, &approach_along, &flare_altitude, &flare_down}) {
    p->key = "top left box opaque";
  }
  // the controls' lines run along the 45 deg and 400 N bounds: their contenders are named in
  // the other panels' keys, in the same colours
  controls.key = approach_controls.key = "off";
  fig.panels = {altitude,          ground_track,      speed,         controls,
                heating,           approach_altitude, approach_down, approach_along,
                approach_controls, flare_altitude,    flare_down};
  fig.height_px = 2640;
  if (mass_varies) {
    mass.key = "top right box opaque";
    fig.panels.push_back(mass);
  }
  WriteFigure(path, fig);
}

bool WriteWorstFlightsPlot(const std::string& path, const EvaluationResult& r,
                           const TouchdownLimits& limits) {
  constexpr double kWindowS = 120.0;
  const char* kWorstStyles[] = {"lines lw 1.5 dt 2 lc rgb '#d62728'",
                                "lines lw 1.5 dt 4 lc rgb '#9467bd'",
                                "lines lw 1.5 dt 5 lc rgb '#8c564b'"};
  Figure fig;
  fig.title = "The worst failed flights of each contender over its nominal flight";
  fig.columns = 3;
  fig.width_px = 1500;
  const auto worst_by_contender = WorstFailedFlights(r.flights);
  for (const std::string& name : ContenderNames()) {
    const auto worst = worst_by_contender.find(name);
    if (worst == worst_by_contender.end()) continue;
    std::vector<const FlightRecord*> shown;
    for (const FlightRecord* f : worst->second) {
      if (!f->trajectory.empty()) shown.push_back(f);
    }
    if (shown.empty()) continue;
    const std::string who = ContenderTitle(name);
    PlotPanel altitude = LinearPanel(who + ": altitude", "time (s)", "altitude (km)", "", {});
    altitude.y_min = 0.0;
    PlotPanel speed =
        LinearPanel(who + ": speed vs altitude", "altitude (km, log)", "speed (m/s, log)", "", {});
    speed.log_x = speed.log_y = true;
    PlotPanel approach = LinearPanel(who + ": final two minutes, vertical speed",
                                     "time to touchdown (s)", "m/s (down)", "", {});
    auto add = [&](const std::string& title, const std::vector<TrajectorySample>& s,
                   const std::string& style, bool touched_down) {
      altitude.series.push_back(SampleSeries(title, s, sv::TimeS, sv::AltitudeKm, style));
      speed.series.push_back(SpeedVsAltitude(title, s, style));
      if (touched_down) {
        approach.series.push_back(FinalApproachSeries(title, s, sv::DownSpeedMs, kWindowS, style));
      }
    };
    if (const FlightRecord* nominal = NominalFlight(r, name)) {
      add("nominal", nominal->trajectory, "lines lw 2 lc rgb '" + ContenderColour(name) + "'",
          nominal->outcome == FlightOutcome::kTouchdown);
    }
    for (std::size_t k = 0; k < shown.size(); ++k) {
      const FlightRecord& f = *shown[k];
      add("case " + std::to_string(f.flight_case.index) + " (" + f.flight_case.atmosphere_table +
              ", " + ToString(f.outcome) + ")",
          f.trajectory, kWorstStyles[k % 3], f.outcome == FlightOutcome::kTouchdown);
    }
    approach.series.push_back(LimitLine(kWindowS, limits.max_vertical_speed_ms));
    approach.key = "top left box opaque";
    for (PlotPanel* p : {&altitude, &speed, &approach}) fig.panels.push_back(*p);
  }
  if (fig.panels.empty()) return false;
  fig.height_px = 80 + 450 * static_cast<int>(fig.panels.size() / 3);
  WriteFigure(path, fig);
  return true;
}

PlotSeries CovarianceEllipse(const std::vector<double>& x, const std::vector<double>& y,
                             double sigmas) {
  const double n = static_cast<double>(x.size());
  double mx = 0.0, my = 0.0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    mx += x[k];
    my += y[k];
  }
  mx /= n;
  my /= n;
  double sxx = 0.0, syy = 0.0, sxy = 0.0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    sxx += (x[k] - mx) * (x[k] - mx);
    syy += (y[k] - my) * (y[k] - my);
    sxy += (x[k] - mx) * (y[k] - my);
  }
  sxx /= n - 1.0;
  syy /= n - 1.0;
  sxy /= n - 1.0;
  // the covariance's eigen-decomposition: semi-axes sigmas sqrt(lambda) along the eigenvectors
  const double mean = 0.5 * (sxx + syy), spread = std::hypot(0.5 * (sxx - syy), sxy);
  const double l1 = std::max(mean + spread, 0.0), l2 = std::max(mean - spread, 0.0);
  const double angle = 0.5 * std::atan2(2.0 * sxy, sxx - syy);
  const double a = sigmas * std::sqrt(l1), b = sigmas * std::sqrt(l2);
  PlotSeries e;
  constexpr int kPoints = 120;
  for (int k = 0; k <= kPoints; ++k) {
    const double t = 2.0 * M_PI * k / kPoints;
    e.x.push_back(mx + a * std::cos(t) * std::cos(angle) - b * std::sin(t) * std::sin(angle));
    e.y.push_back(my + a * std::cos(t) * std::sin(angle) + b * std::sin(t) * std::cos(angle));
  }
  return e;
}

void WriteSuccessConvergencePlot(const std::string& path, const EvaluationResult& r) {
  PlotPanel panel = LinearPanel(
      "Soft landings over the first N dispersed cases (the band: the 95 % Wilson interval)",
      "cases", "soft landings (%)", "", {});
  panel.y_min = -2.0;
  panel.y_max = 102.0;
  panel.key = "bottom right box opaque";
  for (const std::string& contender : ContenderNames()) {
    std::vector<const FlightRecord*> flights;
    for (const FlightRecord& f : r.flights) {
      if (ToString(f.contender) == contender && f.flight_case.scenario == Scenario::kDispersed)
        flights.push_back(&f);
    }
    if (flights.empty()) continue;
    std::sort(flights.begin(), flights.end(), [](const FlightRecord* a, const FlightRecord* b) {
      return a->flight_case.index < b->flight_case.index;
    });
    const std::string colour = " lc rgb '" + ContenderColour(contender) + "'";
    PlotSeries rate{contender, {}, {}, false, "lines lw 2" + colour},
        low{"", {}, {}, false, "lines lw 1 dt 2" + colour},
        high{"", {}, {}, false, "lines lw 1 dt 2" + colour};
    long soft = 0;
    for (std::size_t k = 0; k < flights.size(); ++k) {
      soft += flights[k]->success ? 1 : 0;
      const long n = static_cast<long>(k + 1);
      const auto [lo, hi] = WilsonInterval(soft, n);
      rate.x.push_back(static_cast<double>(n));
      rate.y.push_back(100.0 * static_cast<double>(soft) / static_cast<double>(n));
      low.x.push_back(static_cast<double>(n));
      low.y.push_back(100.0 * lo);
      high.x.push_back(static_cast<double>(n));
      high.y.push_back(100.0 * hi);
    }
    panel.series.push_back(rate);
    panel.series.push_back(low);
    panel.series.push_back(high);
  }
  Figure fig;
  fig.columns = 1;
  fig.width_px = 1100;
  fig.height_px = 550;
  fig.panels = {panel};
  WriteFigure(path, fig);
}

bool WriteMissPlot(const std::string& path, const EvaluationResult& r, double tolerance_m) {
  std::vector<Scenario> scenarios;
  for (const FlightRecord& f : r.flights) {
    const Scenario s = f.flight_case.scenario;
    if (s != Scenario::kNominal && std::isfinite(f.miss_m) &&
        std::find(scenarios.begin(), scenarios.end(), s) == scenarios.end())
      scenarios.push_back(s);
  }
  if (scenarios.empty()) return false;
  Figure fig;
  fig.columns = scenarios.size() > 1 ? 2 : 1;
  fig.width_px = 1100;
  fig.height_px = 500 * static_cast<int>((scenarios.size() + 1) / 2);
  for (const Scenario s : scenarios) {
    PlotPanel panel = LinearPanel(ToString(s) + ": the share of touchdowns within a miss",
                                  "miss distance from the site (m, log scale)",
                                  "touchdowns within it (%)", "", {});
    panel.log_x = true;
    panel.y_min = -2.0;
    panel.y_max = 102.0;
    panel.key = "bottom right box opaque";
    double low = INFINITY, high = 0.0;
    for (const std::string& contender : ContenderNames()) {
      std::vector<double> miss;
      for (const FlightRecord& f : r.flights) {
        if (ToString(f.contender) == contender && f.flight_case.scenario == s &&
            std::isfinite(f.miss_m))
          miss.push_back(std::max(std::fabs(f.miss_m), 0.01));  // a centimetre on the log axis
      }
      if (miss.empty()) continue;
      std::sort(miss.begin(), miss.end());
      PlotSeries cdf{
          contender, {}, {}, false, "steps lw 2 lc rgb '" + ContenderColour(contender) + "'"};
      for (std::size_t k = 0; k < miss.size(); ++k) {
        cdf.x.push_back(miss[k]);
        cdf.y.push_back(100.0 * static_cast<double>(k + 1) / static_cast<double>(miss.size()));
      }
      low = std::min(low, miss.front());
      high = std::max(high, miss.back());
      panel.series.push_back(cdf);
    }
    panel.x_min = std::min(low, tolerance_m) / 2.0;
    panel.x_max = std::max(high, tolerance_m) * 2.0;
    panel.series.push_back(PlotSeries{"site tolerance",
                                      {tolerance_m, tolerance_m},
                                      {0.0, 100.0},
                                      false,
                                      "lines dt 2 lw 2 lc rgb 'black'"});
    fig.panels.push_back(panel);
  }
  WriteFigure(path, fig);
  return true;
}

void WriteRobustnessPlot(const std::string& path, const nlohmann::json& robustness) {
  Figure fig;
  for (const auto& [family, curve] : robustness.items()) {
    PlotPanel panel =
        LinearPanel(family + ": soft landings against the stress level",
                    "level (x the family's stated levels)", "soft landings (%)", "", {});
    panel.y_min = -2.0;
    panel.y_max = 102.0;
    panel.key = "bottom left box opaque";
    for (const std::string& contender : ContenderNames()) {
      if (!curve["contenders"].contains(contender)) continue;
      const std::string colour = " lc rgb '" + ContenderColour(contender) + "'";
      PlotSeries rate{contender, {}, {}, false, "linespoints lw 2 pt 7" + colour},
          low{"", {}, {}, false, "lines lw 1 dt 2" + colour},
          high{"", {}, {}, false, "lines lw 1 dt 2" + colour};
      for (const auto& point : curve["contenders"][contender]) {
        const double level = point["level"].get<double>();
        rate.x.push_back(level);
        rate.y.push_back(100.0 * point["success_rate"].get<double>());
        low.x.push_back(level);
        low.y.push_back(100.0 * point["wilson_low"].get<double>());
        high.x.push_back(level);
        high.y.push_back(100.0 * point["wilson_high"].get<double>());
      }
      panel.series.push_back(rate);
      panel.series.push_back(low);
      panel.series.push_back(high);
    }
    fig.panels.push_back(panel);
  }
  fig.columns = std::min<int>(2, static_cast<int>(fig.panels.size()));
  const int rows = (static_cast<int>(fig.panels.size()) + fig.columns - 1) / fig.columns;
  fig.width_px = 1100;
  fig.height_px = 450 * rows;
  WriteFigure(path, fig);
}

void WriteTouchdownScatterPlot(const std::string& path, const EvaluationResult& r,
                               const TouchdownLimits& limits) {
  const double vz_max = limits.max_vertical_speed_ms, vx_max = limits.max_horizontal_speed_ms;
  PlotPanel panel = LinearPanel("Touchdown speeds (every touchdown; the box is the success region)",
                                "horizontal speed (m/s)", "vertical speed, down (m/s)", "", {});
  panel.key = "outside right top vertical box";
  // each contender keeps its colour whichever of them touched down; the nominal flights ringed
  for (const std::string& contender : ContenderNames()) {
    const std::string colour = ContenderColour(contender);
    PlotSeries dispersed{contender + ", dispersed",
                         {},
                         {},
                         false,
                         std::string("points pt 7 ps 0.8 lc rgb '") + colour + "'"};
    PlotSeries nominal{contender + ", nominal",
                       {},
                       {},
                       false,
                       std::string("points pt 6 ps 3 lw 2 lc rgb '") + colour + "'"};
    for (const auto& f : r.flights) {
      if (ToString(f.contender) != contender || f.outcome != FlightOutcome::kTouchdown) continue;
      PlotSeries& s = f.flight_case.scenario == Scenario::kNominal ? nominal : dispersed;
      s.x.push_back(f.touchdown_horizontal_ms);
      s.y.push_back(f.touchdown_vertical_ms);
    }
    for (PlotSeries* s : {&dispersed, &nominal}) {
      if (!s->x.empty()) panel.series.push_back(*s);
    }
    if (dispersed.x.size() >= 3) {
      PlotSeries ellipse = CovarianceEllipse(dispersed.x, dispersed.y, 3.0);
      ellipse.title = contender + ", 3-sigma ellipse";
      ellipse.style = std::string("lines lw 1.5 dt 3 lc rgb '") + colour + "'";
      panel.series.push_back(ellipse);
    }
  }
  panel.series.push_back({"success limits",
                          {0.0, vx_max, vx_max},
                          {vz_max, vz_max, 0.0},
                          false,
                          "lines dt 2 lw 2 lc rgb '#333333'"});
  panel.y_min = 0.0;
  Figure fig;
  fig.title = "Monte-Carlo touchdowns";
  fig.columns = 1;
  fig.width_px = 1100;
  fig.height_px = 750;
  fig.panels = {panel};
  WriteFigure(path, fig);
}

void WriteLevelFlightPlot(const std::string& path, const std::vector<LevelFlight>& flights,
                          const std::string& title) {
  Figure fig;
  fig.title = title;
  fig.columns = 2;
  for (const LevelFlight& flight : flights) {
    std::vector<double> t, dh, v;
    for (const auto& s : flight.samples) {
      t.push_back(s.t_s);
      dh.push_back((s.x[0] - flight.altitude_km) * kMetersPerKm);
      v.push_back(kMetersPerKm * std::hypot(s.x[1], s.x[2]) - flight.speed_ms);
    }
    fig.panels.push_back(LinearPanel("Altitude change at " + Fixed(flight.altitude_km, 1) + " km",
                                     "time (s)", "altitude - trim altitude (m)", "",
                                     {{"altitude change", t, dh}}));
    fig.panels.push_back(LinearPanel("Speed change at " + Fixed(flight.altitude_km, 1) +
                                         " km (trim " + Fixed(flight.speed_ms, 3) + " m/s)",
                                     "time (s)", "speed - trim speed (m/s)", "",
                                     {{"speed change", t, v}}));
  }
  WriteFigure(path, fig);
}

void WriteAtmospherePlot(const std::string& path, const std::vector<Atmosphere>& atmospheres,
                         const std::vector<double>& grid_km, const std::string& title) {
  Figure fig;
  fig.title = title;
  fig.columns = 1;
  fig.width_px = 1000;
  fig.height_px = 900;
  PlotPanel top = LinearPanel("Density and temperature", "altitude (km)", "density (kg/m^3)",
                              "temperature (K)", {});
  top.log_y = true;
  PlotPanel bottom = LinearPanel("Speed of sound", "altitude (km)", "speed of sound (m/s)", "", {});
  // one colour per table in both panels, one line style per quantity; legends beside the data
  const char* colours[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"};
  top.key = "outside right top vertical box";
  bottom.key = "outside right top vertical box";
  int k = 0;
  for (const Atmosphere& atm : atmospheres) {
    const std::string colour = std::string(" lc rgb '") + colours[k++ % 6] + "'";
    PlotSeries rho{"density, " + atm.table().name(), grid_km, {}, false, "lines lw 2" + colour};
    PlotSeries temp{
        "temperature, " + atm.table().name(), grid_km, {}, true, "lines lw 1 dt 2" + colour};
    PlotSeries sound{atm.table().name(), grid_km, {}, false, "lines lw 2" + colour};
    for (double h : grid_km) {
      const AtmosphereSample s = atm.At(h);
      rho.y.push_back(s.density_kgm3);
      temp.y.push_back(s.temperature_k);
      sound.y.push_back(s.speed_of_sound_ms);
    }
    top.series.push_back(rho);
    top.series.push_back(temp);
    bottom.series.push_back(sound);
  }
  fig.panels = {top, bottom};
  WriteFigure(path, fig);
}

std::string ContenderColour(const std::string& contender) {
  static const char* kColours[] = {"#1f77b4", "#2ca02c", "#ff7f0e", "#7f7f7f"};
  const auto& names = ContenderNames();
  const std::size_t k =
      static_cast<std::size_t>(std::find(names.begin(), names.end(), contender) - names.begin());
  return k < names.size() && k < std::size(kColours) ? kColours[k] : "#000000";
}

}  // namespace titanrl
