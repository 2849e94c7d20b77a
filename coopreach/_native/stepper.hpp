// The engine's integrators as ask/tell state machines (stepper.cpp): Stepper, DOP853 or
// RK45 stepped as scipy.integrate's classes step them, and FixedStepper, RK4 or semi-implicit
// Euler. Each asks for one evaluation at a time (req), is told it, and resumes to its next
// request, so that one code steps a lone run (FastLoop::run_adaptive answers each request
// with its own FastLoop::acceleration_at and rate) and the runs of a lane group (lanes.cpp:
// L requests evaluated at once). Eigen only (compiled in integration.cpp).
#pragma once

#include <chrono>
#include <functional>
#include <limits>
#include <vector>

#include "dop853.hpp"
#include "loop.hpp"
#include "rk45.hpp"

namespace coopreach_step {

using Clock = std::chrono::steady_clock;

// What a run asks for: a = ABA(q, v, tau(t, q, v)) into a (nv doubles) and the dissipation
// rate at v into rate (FastLoop::acceleration_at, then FastLoop::rate); a == nullptr: the
// torque and the rate only (FastLoop::torques_at, then rate).
struct Request {
  double t = 0.0;
  VectorXd q, v;
  double* a = nullptr;
  double* rate = nullptr;
};

// The request answered by loop's own engine: acceleration_at(t, q, v) (or torques_at), then
// rate(v).
inline void answer(const Request& r, FastLoop& loop) {
  if (r.a)
    Eigen::Map<VectorXd>(r.a, r.v.size()) = loop.acceleration_at(r.t, r.q, r.v);
  else
    loop.torques_at(r.t, r.q, r.v);
  *r.rate = loop.rate(r.v);
}

// What an adaptive run takes beyond its state, method and budget (FastLoop::run_adaptive's
// arguments; the defaults are a lane's run: run_many_adaptive's case).
struct StepperOptions {
  double max_step = std::numeric_limits<double>::infinity();  // [s]
  const VectorXd* breaks = nullptr;  // the solver restarts at each in (0, t_final)
  const std::function<void(double)>* progress = nullptr;  // called with t after each step
  const std::function<bool()>* interrupted = nullptr;     // polled every POLL_S of wall time
  // a delayed run's loop: its past recorded at every accepted step (DOP853: with its dense
  // output), Tau sampled; nullptr: an undelayed run
  FastLoop* past = nullptr;
  // true: the run's wall time is its own since start (a lone run); false: what charge()
  // gave it (its share of a lane group's time)
  bool own_clock = false;
};

// One adaptive run (DOP853 or RK45), stepped by requests: FastLoop::run_adaptive's algorithm
// (scipy's initial step, error norm, step-size control and dense output; the budget, the
// stiffness watch and the signal polls after every step), its locals members so that it can
// return at each evaluation and resume there (a switch on the point it stopped at).
class Stepper {
 public:
  Request req;  // f(t, y) = (v, a, rate) into a column: req.q, req.v copied from y
  bool done = true;
  AdaptiveRun out;

  void start(const VectorXd& q0, const VectorXd& v0, const VectorXd* t_out, bool dp5,
             double rtol, double atol, double blowup, long max_evaluations,
             double max_wall_s, const StepperOptions& options = StepperOptions());
  // Runs to the next request (req), or to the end (done).
  void resume();
  // The lane group's wall time [s] charged to this run (lanes.cpp's lane_pool: its share of
  // the group's time while it held a lane), which its wall-time budget and stiffness watch
  // read unless it keeps its own clock.
  void charge(double seconds) { wall_ += seconds; }

 private:
  double wall_ = 0.0;  // this run's share of its lane group's wall time so far [s]
  bool dp5_ = false, own_clock_ = false;
  int n_stages_ = 0, error_order_ = 0, nv_ = 0, n_ = 0, N_ = 0, pc_ = 0;
  double error_exponent_ = 0.0;
  const double *b_ = nullptr, *c_ = nullptr;
  const VectorXd* t_out_ = nullptr;
  double rtol_ = 0.0, atol_ = 0.0, blowup_ = 0.0, max_wall_s_ = 0.0;
  long max_evaluations_ = 0;
  double max_step_ = std::numeric_limits<double>::infinity();
  const std::function<void(double)>* progress_ = nullptr;
  const std::function<bool()>* interrupted_ = nullptr;
  FastLoop* past_ = nullptr;
  Clock::time_point started_, last_poll_;
  std::vector<double> ends_;  // the intervals' ends: the breakpoints, then t_final
  long ck_evaluations_ = 0, ck_steps_ = 0;
  double ck_t_ = 0.0, ck_wall_ = 0.0;
  int strikes_ = 0;
  VectorXd y_, y_new_, f_, y_old_, ys_, scale_, err5_, err3_, tmp_, dy_;
  mutable VectorXd acc_;  // stage_point's sum
  MatrixXd K_, F_;
  // run_adaptive's locals
  int i_ = 0, s_ = 0, e_ = 0;
  double t_ = 0.0, t_bound_ = 0.0, t_final_ = 0.0, h_abs_ = 0.0, h0_ = 0.0, d1_ = 0.0;
  double min_step_ = 0.0, h_ = 0.0, t_new_ = 0.0, t_old_ = 0.0;
  bool rejected_ = false;

  const double* a_row(int s) const { return dp5_ ? rk45::A[s] : dop853::A[s]; }
  // o = sum_j w_j K_j over the first m stages (numpy's K[:m].T @ w) as Eigen's o.setZero();
  // o += w_j K_j sums it: o_e = 0 + w_j K_je in the order of j, a column at a time (loops
  // over e the compiler vectorises; a register per element took 2.5 % more time per
  // evaluation of the Panda pair's lone run), the zero weights skipped
  void combine(const double* w, int m, VectorXd& o) const {
    const int n = n_;
    double* res = o.data();
    const double* K = K_.data();
    int nz[dop853::N_STAGES_EXTENDED], nnz = 0;
    for (int j = 0; j < m; ++j)
      if (w[j] != 0.0) nz[nnz++] = j;
    for (int e = 0; e < n; ++e) res[e] = 0.0;
    for (int t = 0; t < nnz; ++t) {
      const double wj = w[nz[t]];
      const double* Kj = K + static_cast<long>(nz[t]) * n;
      for (int e = 0; e < n; ++e) res[e] += wj * Kj[e];
    }
  }
  // o = y + (sum_j w_j K_j) h, the sum as combine's (combine, then y + dy * h)
  void stage_point(const double* w, int m, const VectorXd& y, double h, VectorXd& o) const {
    const int n = n_;
    const double* K = K_.data();
    const double* yy = y.data();
    double* res = o.data();
    int nz[dop853::N_STAGES_EXTENDED], nnz = 0;
    for (int j = 0; j < m; ++j)
      if (w[j] != 0.0) nz[nnz++] = j;
    double* acc = acc_.data();
    for (int e = 0; e < n; ++e) acc[e] = 0.0;
    for (int t = 0; t < nnz; ++t) {
      const double wj = w[nz[t]];
      const double* Kj = K + static_cast<long>(nz[t]) * n;
      for (int e = 0; e < n; ++e) acc[e] += wj * Kj[e];
    }
    for (int e = 0; e < n; ++e) res[e] = yy[e] + acc[e] * h;
  }
  bool finite(const VectorXd& y) const {
    const auto qv = y.head(2 * nv_);
    return qv.allFinite() && qv.cwiseAbs().maxCoeff() < blowup_;
  }
  // sample i at time ti (a delayed run: with its torque, a torques_at of its loop)
  void sample(int i, double ti, const VectorXd& y) {
    out.Q.row(i) = y.head(nv_).transpose();
    out.V.row(i) = y.segment(nv_, nv_).transpose();
    out.D(i) = y(2 * nv_);
    if (past_)
      out.Tau.row(i) = past_->torques_at(ti, out.Q.row(i).transpose(),
                                         out.V.row(i).transpose()).transpose();
  }
  // the point (t, y) with its derivative f joins a delayed run's past
  void record_point(double t, const VectorXd& y, const VectorXd& f) {
    past_->record(t, y.head(nv_), y.segment(nv_, nv_), f.segment(nv_, nv_));
  }
  // the run's wall time so far [s]
  double wall() const {
    return own_clock_ ? std::chrono::duration<double>(Clock::now() - started_).count() : wall_;
  }
  Status watch();
  bool too_stiff(double t_now);
};

// One fixed-step run, RK4 or semi-implicit Euler: FastLoop::run_fixed (integrators.cpp) with
// t0 = 0 and no torque or wave samples (run_many_fixed's case), statement for statement,
// stepped by requests as Stepper is. Euler's second request is its torques_at(t, q, v), for
// the rate.
class FixedStepper {
 public:
  Request req;
  bool done = true;
  FixedRun out;

  void start(FastLoop* loop, const VectorXd& q0, const VectorXd& v0, double dt, int every,
             int n_out, double last_dt, int last_steps, bool rk4, double blowup);
  void resume();
  void charge(double) {}  // no wall-time budget

 private:
  FastLoop* loop_ = nullptr;
  double dt_ = 0.0, last_dt_ = 0.0, blowup_ = 0.0;
  int every_ = 0, n_out_ = 0, last_steps_ = 0, pc_ = 0;
  bool rk4_ = true;
  VectorXd q_, v_, q2_, q3_, q4_, v2_, v3_, v4_, a1_, a2_, a3_, a4_, tmp_, dq_;
  double d_ = 0.0, t_ = 0.0, h_ = 0.0, h2_ = 0.0, r1_ = 0.0, r2_ = 0.0, r3_ = 0.0, r4_ = 0.0;
  double r_unused_ = 0.0;
  int i_ = 0, s_ = 0, steps_ = 0;
};

}  // namespace coopreach_step
