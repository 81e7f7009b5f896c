#include "eval/record_exchange.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <tuple>
#include <type_traits>

namespace titanrl {

namespace {

// A byte image of flight records for the gather: every rank runs the same binary on one kind
// of machine, so doubles travel as their bytes (NaN included) and samples as their structs.
class Packer {
 public:
  template <class T>
  void Put(const T& value) {
    static_assert(std::is_trivially_copyable<T>::value, "raw bytes only");
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  void PutString(const std::string& text) {
    Put<std::uint64_t>(text.size());
    bytes_ += text;
  }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

class Unpacker {
 public:
  explicit Unpacker(const std::string& bytes) : bytes_(bytes) {}
  template <class T>
  T Get() {
    T value;
    if (at_ + sizeof(T) > bytes_.size())
      throw std::runtime_error("truncated flight records from a rank");
    std::memcpy(&value, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return value;
  }
  std::string GetString() {
    const auto n = Get<std::uint64_t>();
    if (at_ + n > bytes_.size()) throw std::runtime_error("truncated flight records from a rank");
    std::string text = bytes_.substr(at_, n);
    at_ += n;
    return text;
  }
  bool done() const { return at_ == bytes_.size(); }

 private:
  const std::string& bytes_;
  std::size_t at_ = 0;
};

void Pack(const FlightRecord& f, Packer& p) {
  p.Put(f.contender);
  const EvaluationCase& c = f.flight_case;
  p.Put(c.scenario);
  p.Put(c.index);
  p.PutString(c.atmosphere_table);
  for (double v : {c.density_scale, c.mass_kg, c.cd0, c.initial_altitude_km, c.along_track_scale})
    p.Put(v);
  p.Put(c.stress);
  p.Put(f.outcome);
  p.Put(f.success);
  for (const MetricInfo& m : FlightMetrics()) p.Put(f.*m.field);
  p.Put(f.episode_return);
  p.Put(f.control_steps);
  p.Put(f.replans);
  p.Put(f.failed_replans);
  p.Put(f.unconverged_replans);
  p.Put<std::uint64_t>(f.replan_wall_s.size());
  for (double v : f.replan_wall_s) p.Put(v);
  p.Put<std::uint64_t>(f.replan_log.size());
  for (const ReplanRecord& r : f.replan_log) p.Put(r);
  p.Put(f.density_estimate);
  p.Put(f.cd0_estimate);
  p.Put(f.mass_estimate);
  p.PutString(f.solver_status);
  p.Put<std::uint64_t>(f.trajectory.size());
  for (const TrajectorySample& s : f.trajectory) p.Put(s);
}

FlightRecord Unpack(Unpacker& u) {
  FlightRecord f;
  f.contender = u.Get<Contender>();
  EvaluationCase& c = f.flight_case;
  c.scenario = u.Get<Scenario>();
  c.index = u.Get<long>();
  c.atmosphere_table = u.GetString();
  for (double* v :
       {&c.density_scale, &c.mass_kg, &c.cd0, &c.initial_altitude_km, &c.along_track_scale}) {
    *v = u.Get<double>();
  }
  c.stress = u.Get<StressCase>();
  f.outcome = u.Get<FlightOutcome>();
  f.success = u.Get<bool>();
  for (const MetricInfo& m : FlightMetrics()) f.*m.field = u.Get<double>();
  f.episode_return = u.Get<double>();
  f.control_steps = u.Get<long>();
  f.replans = u.Get<long>();
  f.failed_replans = u.Get<long>();
  f.unconverged_replans = u.Get<long>();
  f.replan_wall_s.resize(u.Get<std::uint64_t>());
  for (double& v : f.replan_wall_s) v = u.Get<double>();
  f.replan_log.resize(u.Get<std::uint64_t>());
  for (ReplanRecord& r : f.replan_log) r = u.Get<ReplanRecord>();
  f.density_estimate = u.Get<double>();
  f.cd0_estimate = u.Get<double>();
  f.mass_estimate = u.Get<double>();
  f.solver_status = u.GetString();
  f.trajectory.resize(u.Get<std::uint64_t>());
  for (TrajectorySample& s : f.trajectory) s = u.Get<TrajectorySample>();
  return f;
}

}  // namespace

void GatherOnRoot(const MpiWorld& world, EvaluationResult* result) {
  Packer p;
  p.Put(result->policy_wall_s);
  p.Put(result->baseline_wall_s);
  p.Put(result->replanning_wall_s);
  p.Put(result->oracle_wall_s);
  p.Put(result->policy_actions);
  p.Put<std::uint64_t>(result->flights.size());
  for (const FlightRecord& f : result->flights) Pack(f, p);
  const std::vector<std::string> parts = world.Gather(p.bytes());
  if (!world.root()) return;
  result->flights.clear();
  result->policy_actions = 0;
  for (const std::string& part : parts) {
    Unpacker u(part);
    result->policy_wall_s = std::max(result->policy_wall_s, u.Get<double>());
    result->baseline_wall_s = std::max(result->baseline_wall_s, u.Get<double>());
    result->replanning_wall_s = std::max(result->replanning_wall_s, u.Get<double>());
    result->oracle_wall_s = std::max(result->oracle_wall_s, u.Get<double>());
    result->policy_actions += u.Get<long>();
    const auto n = u.Get<std::uint64_t>();
    for (std::uint64_t k = 0; k < n; ++k) result->flights.push_back(Unpack(u));
    if (!u.done()) throw std::runtime_error("flight records from a rank have trailing bytes");
  }
  std::stable_sort(result->flights.begin(), result->flights.end(),
                   [](const FlightRecord& a, const FlightRecord& b) {
                     auto key = [](const FlightRecord& f) {
                       return std::make_tuple(static_cast<int>(f.contender),
                                              f.flight_case.scenario != Scenario::kNominal,
                                              f.flight_case.index);
                     };
                     return key(a) < key(b);
                   });
}

}  // namespace titanrl
