// Adaptive integration of the loop in one call: DOP853 (Hairer's explicit Runge-Kutta 8(5,3)
// with its 7th-order dense output) or RK45 (Dormand-Prince 5(4) with its 4th-order dense
// output), stepped as scipy.integrate's classes step them (the same initial step, error norm,
// step-size control and dense output), so that a run matches scipy's closely (not bitwise:
// sums are taken in another order). Eigen only.
//
// The state is y = (q, v, D), D the dissipation integral, integrated in coordinates (joints
// that add). Samples come from the dense output at t_out. A delayed loop records every
// accepted step point (t, q, v, a), takes steps of at most max_step and restarts the method
// (a new initial step) at each breakpoint, as coopreach/sim/reference.py's run_adaptive does.
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <thread>

#include "dop853.hpp"
#include "loop.hpp"
#include "rk45.hpp"

namespace {

constexpr double SAFETY = 0.9;      // scipy.integrate._ivp.rk
constexpr double MIN_FACTOR = 0.2;
constexpr double MAX_FACTOR = 10.0;
constexpr double SAMPLE_SLACK = 1e-12;  // a sample this close past the step end is the end [s]
// The run's watch (coopreach/budget.py's STIFF_* and POLL_S, which give the reasons): signals
// are polled every POLL_S of wall time; the rate of progress is measured at checkpoints every
// 1/STIFF_CHECKS of the evaluation budget or STIFF_WINDOW_S of wall time, whichever ends
// first, and at least STIFF_MIN_EVALUATIONS apart, and a run whose
// projected evaluations exceed STIFF_FACTOR times its budget at STIFF_STRIKES checkpoints in a
// row stops (Status::stiff: too stiff for an explicit method, or far too long).
constexpr double POLL_S = 0.05;
constexpr long STIFF_CHECKS = 100;
constexpr double STIFF_WINDOW_S = 1.0;
constexpr long STIFF_MIN_EVALUATIONS = 20000;
constexpr double STIFF_FACTOR = 10.0;
constexpr int STIFF_STRIKES = 2;

double rms(const VectorXd& x) { return x.norm() / std::sqrt(static_cast<double>(x.size())); }

}  // namespace

AdaptiveRun FastLoop::run_adaptive(const VectorXd& q0, const VectorXd& v0, const VectorXd& t_out,
                                   const std::string& method, double rtol, double atol,
                                   double max_step,
                                   const VectorXd& breaks, double blowup, long max_evaluations,
                                   double max_wall_s,
                                   const std::function<void(double)>& progress,
                                   const std::function<bool()>& interrupted) {
  const auto started = std::chrono::steady_clock::now();
  auto last_poll = started;
  if (method != "DOP853" && method != "RK45")
    throw std::invalid_argument("adaptive method '" + method + "': the engine runs DOP853, RK45");
  const bool dp5 = method == "RK45";
  // the method's tableau: stages, error estimator order, a_s (row s), b, c
  const int n_stages = dp5 ? rk45::N_STAGES : dop853::N_STAGES;
  const int error_order = dp5 ? 4 : 7;
  const double error_exponent = -1.0 / (error_order + 1);
  auto a_row = [dp5](int s) { return dp5 ? rk45::A[s] : dop853::A[s]; };
  const double* b = dp5 ? rk45::B : dop853::B;
  const double* c = dp5 ? rk45::C : dop853::C;
  const int nv = nv_, n = 2 * nv + 1, N = static_cast<int>(t_out.size());
  const bool rec = delayed();
  AdaptiveRun out;
  out.Q = RowMatrixXd::Constant(N, nv, NAN);
  out.V = out.Q;
  out.D = VectorXd::Zero(N);
  if (rec) out.Tau = out.Q;
  VectorXd qb(nv), vb(nv);
  // f(t, y) into `dy`, counted.
  auto fun = [&](double t, const VectorXd& y, auto&& dy) {
    qb = y.head(nv);
    vb = y.segment(nv, nv);
    dy.head(nv) = vb;
    dy.segment(nv, nv) = acceleration_at(t, qb, vb);
    dy(2 * nv) = rate(vb);
    ++out.evaluations;
  };
  auto record_point = [&](double t, const VectorXd& y, const VectorXd& f) {
    record(t, y.head(nv), y.segment(nv, nv), f.segment(nv, nv));
  };
  auto finite = [&](const VectorXd& y) {
    const auto qv = y.head(2 * nv);
    return qv.allFinite() && qv.cwiseAbs().maxCoeff() < blowup;
  };
  auto sample = [&](int i, double ti, const VectorXd& y) {
    out.Q.row(i) = y.head(nv).transpose();
    out.V.row(i) = y.segment(nv, nv).transpose();
    out.D(i) = y(2 * nv);
    if (rec) out.Tau.row(i) = torques_at(ti, out.Q.row(i).transpose(),
                                         out.V.row(i).transpose()).transpose();
  };

  const double t_final = t_out(N - 1);
  // Why the run must stop now: 2 over the evaluation budget, 3 over the wall-time budget,
  // 4 a signal arrived (its Python exception is set), 0 none. Called after every step,
  // accepted or rejected (a run whose steps are all rejected must stop too).
  auto watch = [&]() -> Status {
    if (out.evaluations > max_evaluations) return Status::over_evaluations;
    const auto now = std::chrono::steady_clock::now();
    if (std::chrono::duration<double>(now - started).count() > max_wall_s)
      return Status::over_wall_time;
    if (interrupted && std::chrono::duration<double>(now - last_poll).count() >= POLL_S) {
      last_poll = now;
      if (interrupted()) return Status::interrupted;
    }
    return Status::ok;
  };
  // The stiffness watch after accepted steps: true when the run is to stop as stiff
  // (out.projected: the evaluations it would need at the rate of the last window).
  long ck_evaluations = 0, ck_steps = 0;
  double ck_t = 0.0, ck_wall = 0.0;
  int strikes = 0;
  auto too_stiff = [&](double t_now) -> bool {
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const long used = out.evaluations - ck_evaluations;
    if (used < STIFF_MIN_EVALUATIONS ||
        (used < max_evaluations / STIFF_CHECKS && wall - ck_wall < STIFF_WINDOW_S))
      return false;
    const double per_evaluation = (t_now - ck_t) / static_cast<double>(std::max(1L, used));
    const double projected =
        static_cast<double>(out.evaluations) + (t_final - t_now) / per_evaluation;  // inf if 0
    const long steps = out.steps - ck_steps;
    out.h_mean = steps > 0 ? (t_now - ck_t) / static_cast<double>(steps) : 0.0;
    ck_evaluations = out.evaluations;
    ck_steps = out.steps;
    ck_t = t_now;
    ck_wall = wall;
    strikes = projected > STIFF_FACTOR * static_cast<double>(max_evaluations) ? strikes + 1 : 0;
    out.projected = projected;
    return strikes >= STIFF_STRIKES;
  };
  std::vector<double> ends;
  for (int b = 0; b < breaks.size(); ++b)
    if (breaks(b) > 0.0 && breaks(b) < t_final) ends.push_back(breaks(b));
  ends.push_back(t_final);

  VectorXd y(n), y_new(n), f(n), y_old(n), ys(n), scale(n), err5(n), err3(n), tmp(n), dy(n);
  MatrixXd K(n, dop853::N_STAGES_EXTENDED), F(n, dop853::INTERPOLATOR_POWER);
  // out = sum_j w_j K_j over the first m stages (numpy's K[:m].T @ w)
  auto combine = [&K](const double* w, int m, VectorXd& out) {
    out.setZero();
    for (int j = 0; j < m; ++j)
      if (w[j] != 0.0) out.noalias() += w[j] * K.col(j);
  };
  y << q0, v0, 0.0;
  sample(0, 0.0, y);
  int i = 1;
  double t = 0.0;
  for (const double t_bound : ends) {
    // the solver's start (scipy's RungeKutta.__init__ and select_initial_step)
    fun(t, y, f);
    if (!f.allFinite()) {  // a non-finite right-hand side: no step size can help
      out.status = Status::diverged;
      out.t_bad = t;
      out.filled = i;
      out.t_reached = t;
      return out;
    }
    double h_abs;
    {
      const double interval = std::abs(t_bound - t);
      scale = (atol + y.array().abs() * rtol).matrix();
      const double d0 = rms(y.cwiseQuotient(scale)), d1 = rms(f.cwiseQuotient(scale));
      double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
      h0 = std::min(h0, interval);
      tmp = y + h0 * f;
      fun(t + h0, tmp, K.col(1));
      const double d2 = rms((K.col(1) - f).cwiseQuotient(scale)) / h0;
      const double h1 = (d1 <= 1e-15 && d2 <= 1e-15)
                            ? std::max(1e-6, h0 * 1e-3)
                            : std::pow(0.01 / std::max(d1, d2), 1.0 / (error_order + 1));
      h_abs = std::min({100 * h0, h1, interval, max_step});
    }
    if (rec) record_point(t, y, f);
    while (t != t_bound) {
      // one step (scipy's RungeKutta._step_impl)
      const double min_step =
          10 * std::abs(std::nextafter(t, std::numeric_limits<double>::infinity()) - t);
      if (h_abs > max_step) h_abs = max_step;
      else if (h_abs < min_step) h_abs = min_step;
      bool rejected = false;
      double h, t_new;
      while (true) {
        if (!(h_abs >= min_step)) {  // the step collapsed (or is nan): the state diverges
          out.status = Status::diverged;
          out.t_bad = t;
          out.filled = i;
          out.t_reached = t;
          return out;
        }
        t_new = t + h_abs;
        if (t_new - t_bound > 0) t_new = t_bound;
        h = t_new - t;
        h_abs = std::abs(h);
        K.col(0) = f;
        // as scipy's rk_step: the increment summed first, then added to y (adding each
        // stage's share to y would round at |y| every time, noise the error estimate sees)
        for (int s = 1; s < n_stages; ++s) {
          combine(a_row(s), s, dy);
          tmp = y + dy * h;
          fun(t + c[s] * h, tmp, K.col(s));
        }
        combine(b, n_stages, dy);
        y_new = y + h * dy;
        fun(t + h, y_new, K.col(n_stages));
        scale = (atol + y.array().abs().max(y_new.array().abs()) * rtol).matrix();
        double error_norm = 0.0;
        if (dp5) {  // RK45._estimate_error_norm: rms(h K^T E / scale)
          combine(rk45::E, n_stages + 1, err5);
          error_norm = rms((err5 * h).cwiseQuotient(scale));
        } else {  // DOP853._estimate_error_norm: the 5th- and 3rd-order estimates blended
          combine(dop853::E5, n_stages + 1, err5);
          combine(dop853::E3, n_stages + 1, err3);
          const double e5 = err5.cwiseQuotient(scale).squaredNorm(),
                       e3 = err3.cwiseQuotient(scale).squaredNorm();
          if (!(e5 == 0.0 && e3 == 0.0))
            error_norm = h_abs * e5 / std::sqrt((e5 + 0.01 * e3) * n);
        }
        if (error_norm < 1) {
          double factor = error_norm == 0 ? MAX_FACTOR
                                          : std::min(MAX_FACTOR,
                                                     SAFETY * std::pow(error_norm, error_exponent));
          if (rejected) factor = std::min(1.0, factor);
          h_abs *= factor;
          break;
        }
        // max(MIN_FACTOR, nan) is MIN_FACTOR, as in Python
        h_abs *= std::max(MIN_FACTOR, SAFETY * std::pow(error_norm, error_exponent));
        rejected = true;
        ++out.rejected;
        out.status = watch();
        if (out.status != Status::ok) {
          out.filled = i;
          out.t_reached = t;
          return out;
        }
      }
      const double t_old = t;
      y_old = y;
      t = t_new;
      y = y_new;
      f = K.col(n_stages);
      ++out.steps;
      out.t_reached = t;
      if (!finite(y) || !f.allFinite()) {
        out.status = Status::diverged;
        out.t_bad = t;
        out.filled = i;
        return out;
      }
      // a delayed DOP853 run keeps every step's 7th-order interpolant as its past (the
      // method's own order); the three extra stages read only the past before t_old
      const bool dense_past = rec && !dp5;
      const bool dense_now = dense_past || (i < N && t_out(i) <= t + SAMPLE_SLACK);
      if (dense_now) {
        if (dp5) {  // RK45's dense output: F.col(k) = K P[:, k] (RkDenseOutput's Q)
          double w[rk45::N_STAGES + 1];
          for (int k = 0; k < 4; ++k) {
            for (int j = 0; j <= n_stages; ++j) w[j] = rk45::P[j][k];
            combine(w, n_stages + 1, dy);
            F.col(k) = dy;
          }
        } else {  // DOP853._dense_output_impl: three more stages, only for steps with samples
          using namespace dop853;
          for (int s = N_STAGES + 1; s < N_STAGES_EXTENDED; ++s) {
            combine(A[s], s, dy);
            tmp = y_old + dy * h;
            fun(t_old + C[s] * h, tmp, K.col(s));
          }
          F.col(0) = y - y_old;
          F.col(1) = h * K.col(0) - F.col(0);
          F.col(2) = 2 * F.col(0) - h * (f + K.col(0));
          for (int r = 0; r < INTERPOLATOR_POWER - 3; ++r) {
            combine(D[r], N_STAGES_EXTENDED, dy);
            F.col(3 + r) = h * dy;
          }
        }
      }
      if (rec) {
        if (dense_past) {
          record(t, y.head(nv), y.segment(nv, nv), f.segment(nv, nv),
                 F.topRows(2 * nv));
        } else {
          record_point(t, y, f);
        }
      }
      if (i < N && t_out(i) <= t + SAMPLE_SLACK) {
        const double span = t - t_old;
        while (i < N && t_out(i) <= t + SAMPLE_SLACK) {
          if (t_out(i) < t) {
            const double x = (t_out(i) - t_old) / span;
            if (dp5) {  // y_old + span Q (x, x^2, x^3, x^4)
              ys = x * F.col(0);
              double p = x;
              for (int k = 1; k < 4; ++k) {
                p *= x;
                ys += p * F.col(k);
              }
              ys = span * ys + y_old;
            } else {  // Dop853DenseOutput: Horner in x and 1 - x
              ys.setZero();
              for (int r = dop853::INTERPOLATOR_POWER - 1, k = 0; r >= 0; --r, ++k) {
                ys += F.col(r);
                ys *= (k % 2 == 0) ? x : 1 - x;
              }
              ys += y_old;
            }
          } else {
            ys = y;
          }
          if (!finite(ys)) {
            out.status = Status::diverged;
            out.t_bad = t_out(i);
            out.filled = i;
            return out;
          }
          sample(i, t_out(i), ys);
          ++i;
        }
      }
      if (progress) progress(t);
      if (i < N) {  // the budget, as coopreach.budget.RunBudget.check
        out.status = watch();
        if (out.status == Status::ok && too_stiff(t)) out.status = Status::stiff;
        if (out.status != Status::ok) {
          out.filled = i;
          return out;
        }
      }
    }
  }
  for (; i < N; ++i) sample(i, t, y);  // samples at the very end (round-off in t_out)
  out.filled = N;
  return out;
}

// Many loops' adaptive runs in threads: each run is FastLoop::run_adaptive on its own loop
// (its own Pinocchio model and data), so its arithmetic is the single run's, in the same
// order. Runs are handed out one at a time (an atomic counter: a stiff run does not hold up
// the runs queued behind it on its thread). A loop given twice runs on one thread.
std::vector<AdaptiveRun> run_many_adaptive(const std::vector<FastLoop*>& loops,
                                           const std::vector<VectorXd>& q0s,
                                           const std::vector<VectorXd>& v0s,
                                           const VectorXd& t_out, const std::string& method,
                                           double rtol, double atol, double blowup,
                                           const std::vector<long>& max_evaluations,
                                           const std::vector<double>& max_wall_s, int threads) {
  const size_t n = loops.size();
  if (q0s.size() != n || v0s.size() != n || max_evaluations.size() != n ||
      max_wall_s.size() != n)
    throw std::invalid_argument("run_many_adaptive: one q0, v0 and budget per loop");
  if (method != "DOP853" && method != "RK45")
    throw std::invalid_argument("adaptive method '" + method + "': the engine runs DOP853, RK45");
  for (size_t i = 0; i < n; ++i) {
    if (!loops[i]) throw std::invalid_argument("run_many_adaptive: a loop is None");
    if (loops[i]->delayed())
      throw std::invalid_argument("run_many_adaptive: delayed loops run one at a time");
    if (q0s[i].size() != loops[i]->nv() || v0s[i].size() != loops[i]->nv())
      throw std::invalid_argument("run_many_adaptive: q0 and v0 need nv entries");
  }
  std::vector<FastLoop*> sorted(loops);
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) threads = 1;
  std::vector<AdaptiveRun> out(n);
  std::vector<std::exception_ptr> errors(n);
  const VectorXd no_breaks(0);
  const std::function<void(double)> no_progress;
  const std::function<bool()> no_interrupt;  // threads other than Python's main see no signal
  std::atomic<size_t> next{0};
  auto work = [&]() {
    for (size_t i = next++; i < n; i = next++) {
      try {
        out[i] = loops[i]->run_adaptive(q0s[i], v0s[i], t_out, method, rtol, atol,
                                        std::numeric_limits<double>::infinity(), no_breaks,
                                        blowup, max_evaluations[i], max_wall_s[i], no_progress,
                                        no_interrupt);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  const size_t T = std::min(n, static_cast<size_t>(std::max(1, threads)));
  std::vector<std::thread> pool;
  for (size_t t = 1; t < T; ++t) pool.emplace_back(work);
  work();
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
  return out;
}
