#include <algorithm>
#include <chrono>
#include <cmath>
#include <coin/IpIpoptApplication.hpp>
#include <coin/IpTNLP.hpp>
#include <limits>
#include <map>
#include <mutex>
#include <string>

#include "control/nlp_drivers.h"
#include "util/error.h"

namespace titanrl {

namespace {

// IPOPT's return codes, one table
const std::map<Ipopt::ApplicationReturnStatus, std::pair<SolveStatus, bool>>& IpoptStatusTable() {
  using namespace Ipopt;
  static const std::map<ApplicationReturnStatus, std::pair<SolveStatus, bool>> table = {
      {Solve_Succeeded, {SolveStatus::kSuccess, true}},
      {Solved_To_Acceptable_Level, {SolveStatus::kAcceptable, true}},
      {Infeasible_Problem_Detected, {SolveStatus::kInfeasible, false}},
      {Search_Direction_Becomes_Too_Small, {SolveStatus::kSearchDirectionTooSmall, false}},
      {Diverging_Iterates, {SolveStatus::kDiverging, false}},
      {User_Requested_Stop, {SolveStatus::kUserStop, false}},
      {Feasible_Point_Found, {SolveStatus::kFeasiblePointFound, false}},
      {Maximum_Iterations_Exceeded, {SolveStatus::kMaxIterations, false}},
      {Restoration_Failed, {SolveStatus::kRestorationFailed, false}},
      {Error_In_Step_Computation, {SolveStatus::kStepComputationError, false}},
      {Maximum_CpuTime_Exceeded, {SolveStatus::kMaxCpuTime, false}},
      {Not_Enough_Degrees_Of_Freedom, {SolveStatus::kNotEnoughDegreesOfFreedom, false}},
      {Invalid_Problem_Definition, {SolveStatus::kInvalidProblem, false}},
      {Invalid_Option, {SolveStatus::kInvalidOption, false}},
      {Invalid_Number_Detected, {SolveStatus::kInvalidNumber, false}},
      {Unrecoverable_Exception, {SolveStatus::kUnrecoverableException, false}},
      {NonIpopt_Exception_Thrown, {SolveStatus::kException, false}},
      {Insufficient_Memory, {SolveStatus::kInsufficientMemory, false}},
      {Internal_Error, {SolveStatus::kInternalError, false}},
  };
  return table;
}

const char* IpoptMessage(Ipopt::ApplicationReturnStatus s) {
  using namespace Ipopt;
  switch (s) {
    case Solve_Succeeded:
      return "optimal solution found";
    case Solved_To_Acceptable_Level:
      return "solved to acceptable level";
    case Infeasible_Problem_Detected:
      return "converged to a point of local infeasibility: the constraints cannot be met";
    case Maximum_Iterations_Exceeded:
      return "maximum number of iterations exceeded";
    case Restoration_Failed:
      return "restoration phase failed (likely infeasible)";
    case Search_Direction_Becomes_Too_Small:
      return "search direction became too small";
    default:
      return "IPOPT stopped";
  }
}

// Whether a point (violation, objective) is better than another: a feasible point (to the
// tolerance) beats an infeasible one, feasible points compare by objective, infeasible ones
// by violation.
bool BetterPoint(double violation, double objective, double other_violation, double other_objective,
                 double tolerance) {
  if (violation > tolerance) return violation < other_violation;
  return other_violation > tolerance || objective < other_objective;
}

class LandingTnlp : public Ipopt::TNLP {
 public:
  LandingTnlp(OptimalLandingProblem& problem, std::vector<double> x0,
              const std::function<void(const IterationRecord&)>& log,
              std::vector<IterationRecord>* records)
      : problem_(problem), x_(std::move(x0)), log_(log), records_(records) {}

  /// The best point evaluated (BetterPoint: the feasible one of least objective, else the
  /// one of least constraint violation), its violation and objective.
  const std::vector<double>& best_x() const { return best_x_; }
  /// Stops the solve at the first iteration after `deadline`.
  void SetDeadline(std::chrono::steady_clock::time_point deadline) {
    deadline_ = deadline;
    has_deadline_ = true;
    last_callback_ = std::chrono::steady_clock::now();
  }
  bool deadline_hit() const { return deadline_hit_; }
  double best_violation() const { return best_violation_; }
  double best_objective() const { return best_objective_; }

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac, Ipopt::Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = problem_.num_variables();
    m = problem_.num_constraints();
    nnz_jac = n * m;
    nnz_h = 0;
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Ipopt::Index n, Ipopt::Number* xl, Ipopt::Number* xu, Ipopt::Index m,
                       Ipopt::Number* gl, Ipopt::Number* gu) override {
    auto finite = [](double v) { return std::isfinite(v) ? v : (v > 0 ? 2e19 : -2e19); };
    for (int i = 0; i < n; ++i) {
      xl[i] = finite(problem_.lower()[i]);
      xu[i] = finite(problem_.upper()[i]);
    }
    for (int i = 0; i < m; ++i) {
      gl[i] = finite(problem_.solver_lower(i));
      gu[i] = finite(problem_.solver_upper(i));
    }
    return true;
  }
  bool get_starting_point(Ipopt::Index, bool, Ipopt::Number* x, bool init_z, Ipopt::Number* z_L,
                          Ipopt::Number* z_U, Ipopt::Index, bool init_lambda,
                          Ipopt::Number* lambda) override {
    std::copy(x_.begin(), x_.end(), x);
    const SolverPoint* warm = problem_.warm_point();
    // warm_start_init_point asks for multipliers: the earlier run's, else zeros (IPOPT pushes
    // them to warm_start_mult_bound_push)
    const SolverPoint* known = warm != nullptr && warm->has_multipliers() ? warm : nullptr;
    auto fill = [](const std::vector<double>* from, int count, Ipopt::Number* to) {
      if (from != nullptr)
        std::copy(from->begin(), from->end(), to);
      else
        std::fill(to, to + count, 0.0);
    };
    const int n = problem_.num_variables(), m = problem_.num_constraints();
    if (init_z) {
      fill(known ? &known->lower_bound_multipliers : nullptr, n, z_L);
      fill(known ? &known->upper_bound_multipliers : nullptr, n, z_U);
    }
    if (init_lambda) fill(known ? &known->constraint_multipliers : nullptr, m, lambda);
    return true;
  }
  /// Keeps x when it is better than the best point so far (BetterPoint). The solver offers
  /// its initial point too, so a warm start that wanders off never reports a worse point than
  /// where it started.
  void Consider(const std::vector<double>& x, double violation, double objective) {
    if (!BetterPoint(violation, objective, best_violation_, best_objective_,
                     problem_.options().constraint_tolerance)) {
      return;
    }
    best_x_ = x;
    best_violation_ = violation;
    best_objective_ = objective;
  }
  // IPOPT relaxes the variable bounds by bound_relax_factor (1e-8) while it iterates and
  // projects its final point back into them. The problem is evaluated in the bounds
  // themselves, so that the reported point is one that was evaluated: 1e-8 rad of a flare
  // control can decide whether the flight lands at all (measured: IPOPT's "optimal" point on
  // 40 segments, projected, cruised to the flare's time cap 1.8 m/s outside the limits).
  const std::vector<double>& InBounds(const Ipopt::Number* x) {
    in_bounds_.assign(x, x + problem_.num_variables());
    for (std::size_t i = 0; i < in_bounds_.size(); ++i) {
      in_bounds_[i] = std::clamp(in_bounds_[i], problem_.lower()[i], problem_.upper()[i]);
    }
    return in_bounds_;
  }
  const OptimalLandingProblem::Evaluation& Eval(const Ipopt::Number* x, bool derivatives) {
    return problem_.Evaluate(InBounds(x), derivatives);
  }
  bool eval_f(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number& f) override {
    const auto& e = Eval(x, false);
    f = e.objective;
    return e.ok && std::isfinite(f);
  }
  bool eval_grad_f(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Number* g) override {
    const auto& e = Eval(x, true);
    if (!e.ok) return false;
    std::copy(e.gradient.begin(), e.gradient.end(), g);
    return true;
  }
  bool eval_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Number* g) override {
    const auto& e = Eval(x, false);
    if (!e.ok) return false;
    std::copy(e.g.begin(), e.g.end(), g);
    Consider(in_bounds_, problem_.MaxViolation(e.g), e.objective);  // in_bounds_: set by Eval
    return true;
  }
  bool eval_jac_g(Ipopt::Index n, const Ipopt::Number* x, bool, Ipopt::Index m, Ipopt::Index,
                  Ipopt::Index* rows, Ipopt::Index* cols, Ipopt::Number* values) override {
    if (values == nullptr) {
      for (int i = 0; i < m; ++i) {
        for (int j = 0; j < n; ++j) {
          rows[i * n + j] = i;
          cols[i * n + j] = j;
        }
      }
      return true;
    }
    const auto& e = Eval(x, true);
    if (!e.ok) return false;
    std::copy(e.jacobian.begin(), e.jacobian.end(), values);
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number* z_L, const Ipopt::Number* z_U, Ipopt::Index m,
                         const Ipopt::Number*, const Ipopt::Number* lambda, Ipopt::Number,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    x_ = InBounds(x);  // projected by IPOPT already (honor_original_bounds); clamped for sure
    z_lower_.assign(z_L, z_L + n);
    z_upper_.assign(z_U, z_U + n);
    lambda_.assign(lambda, lambda + m);
  }
  const std::vector<double>& z_lower() const { return z_lower_; }
  const std::vector<double>& z_upper() const { return z_upper_; }
  const std::vector<double>& lambda() const { return lambda_; }
  bool intermediate_callback(Ipopt::AlgorithmMode, Ipopt::Index iter, Ipopt::Number obj,
                             Ipopt::Number inf_pr, Ipopt::Number, Ipopt::Number,
                             Ipopt::Number d_norm, Ipopt::Number, Ipopt::Number, Ipopt::Number,
                             Ipopt::Index, const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    IterationRecord rec{static_cast<int>(iter), obj, inf_pr, d_norm};
    records_->push_back(rec);
    if (log_) log_(rec);
    if (has_deadline_) {
      // stop where another iteration as long as the last would end past the deadline
      const auto now = std::chrono::steady_clock::now();
      const auto last = now - last_callback_;
      last_callback_ = now;
      if (now + last > deadline_) {
        deadline_hit_ = true;
        return false;
      }
    }
    return true;
  }
  const std::vector<double>& x() const { return x_; }

 private:
  std::chrono::steady_clock::time_point deadline_{}, last_callback_{};
  bool has_deadline_ = false, deadline_hit_ = false;
  OptimalLandingProblem& problem_;
  std::vector<double> x_, z_lower_, z_upper_, lambda_, in_bounds_;
  std::vector<double> best_x_;
  double best_violation_ = std::numeric_limits<double>::infinity();
  double best_objective_ = std::numeric_limits<double>::infinity();
  const std::function<void(const IterationRecord&)>& log_;
  std::vector<IterationRecord>* records_;
};

}  // namespace

double RunIpopt(OptimalLandingProblem& problem,
                const std::function<void(const IterationRecord&)>& log,
                const std::vector<double>& x0, double initial_violation, double initial_objective,
                std::vector<double>* x, OptimalControlResult* result) {
  const OptimalControlOptions& o = problem.options();
  // one IPOPT solve at a time in a process: MUMPS, its linear solver, keeps state in
  // Fortran module variables and is not thread-safe (the gradients' segment integrations
  // still run on options.threads threads). The lock outlives the application and the NLP.
  static std::mutex ipopt_mutex;
  const auto wait_start = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> ipopt_lock(ipopt_mutex);
  const double waited_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wait_start).count();
  // no console journal: IPOPT would print option documentation on stdout for a rejected option
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app =
      new Ipopt::IpoptApplication(/*create_console_out=*/false);
  app->Options()->SetIntegerValue("print_level", 0);
  app->Options()->SetStringValue("sb", "yes");
  app->Options()->SetStringValue("hessian_approximation", "limited-memory");
  app->Options()->SetNumericValue("tol", o.tolerance);
  app->Options()->SetNumericValue("constr_viol_tol", o.constraint_tolerance);
  app->Options()->SetNumericValue("acceptable_constr_viol_tol", o.constraint_tolerance);
  app->Options()->SetIntegerValue("max_iter", o.max_iterations);
  app->Options()->SetStringValue("mu_strategy", "adaptive");
  // the first quasi-Newton steps are 1 / init_val of the gradient: small, since the touchdown
  // speeds are sharply nonlinear in the flare controls (1 gives steps of a radian)
  app->Options()->SetNumericValue("limited_memory_init_val", o.lbfgs_initial_hessian);
  if (problem.warm_started()) {
    // resume where the earlier run ended: its multipliers (zeros when the solution has
    // none), the point left where it is instead of pushed 1 % into the bounds (IPOPT's
    // warm-start settings; the config's [optimal_control.ipopt] table may override them)
    app->Options()->SetStringValue("warm_start_init_point", "yes");
    for (const char* name :
         {"warm_start_bound_push", "warm_start_bound_frac", "warm_start_slack_bound_push",
          "warm_start_slack_bound_frac", "warm_start_mult_bound_push"}) {
      app->Options()->SetNumericValue(name, 1e-9);
    }
    app->Options()->SetNumericValue("mu_init", 1e-6);
  }
  for (const auto& opt : o.ipopt_options) {
    bool ok = false;
    switch (opt.type) {
      case OptimalControlOptions::SolverOption::Type::kInteger:
        ok = app->Options()->SetIntegerValue(opt.name, static_cast<int>(opt.number));
        break;
      case OptimalControlOptions::SolverOption::Type::kNumber:
        ok = app->Options()->SetNumericValue(opt.name, opt.number);
        break;
      case OptimalControlOptions::SolverOption::Type::kString:
        ok = app->Options()->SetStringValue(opt.name, opt.text);
        break;
    }
    Require(ok, "optimal_control.ipopt." + opt.name, opt.text,
            "IPOPT rejected this option or value");
  }
  if (app->Initialize() != Ipopt::Solve_Succeeded) {
    throw std::runtime_error("IPOPT failed to initialise");
  }
  Ipopt::SmartPtr<LandingTnlp> nlp = new LandingTnlp(problem, x0, log, &result->iterations_log);
  if (o.max_wall_s > 0.0) {
    nlp->SetDeadline(std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                         std::chrono::duration<double>(o.max_wall_s)));
  }
  nlp->Consider(x0, initial_violation, initial_objective);
  const Ipopt::ApplicationReturnStatus status = app->OptimizeTNLP(nlp);
  *x = nlp->x();
  bool last_iterate = true;  // whether x is IPOPT's own last iterate (its multipliers' point)
  result->iterations = static_cast<int>(result->iterations_log.size()) - 1;
  const auto it = IpoptStatusTable().find(status);
  result->status =
      it != IpoptStatusTable().end() ? it->second.first : SolveStatus::kUnknownIpoptStatus;
  result->success = it != IpoptStatusTable().end() && it->second.second;
  result->message = std::string("IPOPT: ") + IpoptMessage(status);
  if (nlp->deadline_hit()) {
    result->status = SolveStatus::kMaxWallTime;
    result->message =
        "IPOPT: stopped at optimal_control.max_wall_s (" + std::to_string(o.max_wall_s) + " s)";
  }
  // a run without success reports the best point it evaluated (the feasible one of least
  // cost, else the least violation it reached) when that is better than its last iterate
  if (!result->success && !nlp->best_x().empty()) {
    const auto& last = problem.Evaluate(*x, false);
    if (BetterPoint(nlp->best_violation(), nlp->best_objective(), problem.MaxViolation(last.g),
                    last.objective, o.constraint_tolerance)) {
      *x = nlp->best_x();
      last_iterate = false;
      result->best_evaluated_point = true;
      result->message +=
          nlp->best_violation() <= o.constraint_tolerance
              ? "; the solution reported is the feasible point of least cost evaluated"
              : "; the solution reported is the point of least constraint violation";
    }
  }
  if (last_iterate && nlp->lambda().size() == static_cast<std::size_t>(problem.num_constraints())) {
    result->final_point.constraint_multipliers = nlp->lambda();
    result->final_point.lower_bound_multipliers = nlp->z_lower();
    result->final_point.upper_bound_multipliers = nlp->z_upper();
  }
  return waited_s;
}

}  // namespace titanrl
