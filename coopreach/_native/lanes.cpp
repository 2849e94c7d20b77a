// Runs batched across SIMD lanes (lanes.hpp): each run is an ask/tell state machine that asks
// for an evaluation, is told it, and advances to its next request; a lane group of L runs
// evaluates their L requests at once: the lane trig, kinematics (+ gravity) for the L states,
// then each run's controller torque (its FastLoop's own scalar code, reading the lane's
// kinematics),
// then the lane ABA. A run that finishes or fails leaves its lane to the next queued run.
//
// Stepper::resume is FastLoop::run_adaptive (adaptive.cpp) for an undelayed run (no
// breakpoints, no maximum step, no progress callback, no signal polling: run_many_adaptive's
// case), and FixedStepper::resume FastLoop::run_fixed (integrators.cpp) for run_many_fixed's
// case, statement for statement, their locals made members so that they can return at each
// evaluation and resume there (a switch on the point they stopped at, Duff's device style).
// The lane functions are the generated functions' arithmetic, operation for operation
// (coopreach/codegen/lanes.py), so a run's numbers are those of its single run:
// tests/test_lanes*.py check them bit for bit (and so catch a change to run_adaptive or
// run_fixed that is not made here too). One difference: a run's wall time (its budget, its
// stiffness watch) is its share of its lane group's time. Uses adaptive.cpp's constants
// (SAFETY, MIN_FACTOR, MAX_FACTOR, SAMPLE_SLACK, STIFF_*, rms): compiled after it in
// integration.cpp.
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <thread>

#include "dop853.hpp"
#include "lanes.hpp"
#include "rk45.hpp"

namespace coopreach_lanes {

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

// One undelayed adaptive run, stepped by requests (see the file's head).
class Stepper {
 public:
  Request req;  // f(t, y) = (v, a, rate) into a column: req.q, req.v copied from y
  bool done = true;
  AdaptiveRun out;

  void start(const VectorXd& q0, const VectorXd& v0, const VectorXd* t_out, bool dp5,
             double rtol, double atol, double blowup, long max_evaluations,
             double max_wall_s) {
    wall_ = 0.0;
    dp5_ = dp5;
    n_stages_ = dp5 ? rk45::N_STAGES : dop853::N_STAGES;
    error_order_ = dp5 ? 4 : 7;
    error_exponent_ = -1.0 / (error_order_ + 1);
    b_ = dp5 ? rk45::B : dop853::B;
    c_ = dp5 ? rk45::C : dop853::C;
    nv_ = static_cast<int>(q0.size());
    n_ = 2 * nv_ + 1;
    t_out_ = t_out;
    N_ = static_cast<int>(t_out->size());
    rtol_ = rtol;
    atol_ = atol;
    blowup_ = blowup;
    max_evaluations_ = max_evaluations;
    max_wall_s_ = max_wall_s;
    out = AdaptiveRun();
    out.Q = RowMatrixXd::Constant(N_, nv_, NAN);
    out.V = out.Q;
    out.D = VectorXd::Zero(N_);
    for (VectorXd* x : {&y_, &y_new_, &f_, &y_old_, &ys_, &scale_, &err5_, &err3_, &tmp_, &dy_})
      x->resize(n_);
    K_.resize(n_, dop853::N_STAGES_EXTENDED);
    F_.resize(n_, dop853::INTERPOLATOR_POWER);
    ck_evaluations_ = ck_steps_ = 0;
    ck_t_ = ck_wall_ = 0.0;
    strikes_ = 0;
    y_ << q0, v0, 0.0;
    pc_ = 0;
    done = false;
  }

  // Runs to the next request (req), or to the end (done).
  void resume();
  // The lane group's wall time [s] charged to this run (lane_pool: its share of the group's
  // time while it held a lane), which its wall-time budget and stiffness watch read.
  void charge(double seconds) { wall_ += seconds; }

 private:
  double wall_ = 0.0;  // this run's share of its lane group's wall time so far [s]
  bool dp5_ = false;
  int n_stages_ = 0, error_order_ = 0, nv_ = 0, n_ = 0, N_ = 0, pc_ = 0;
  double error_exponent_ = 0.0;
  const double *b_ = nullptr, *c_ = nullptr;
  const VectorXd* t_out_ = nullptr;
  double rtol_ = 0.0, atol_ = 0.0, blowup_ = 0.0, max_wall_s_ = 0.0;
  long max_evaluations_ = 0;
  const double max_step_ = std::numeric_limits<double>::infinity();
  long ck_evaluations_ = 0, ck_steps_ = 0;
  double ck_t_ = 0.0, ck_wall_ = 0.0;
  int strikes_ = 0;
  VectorXd y_, y_new_, f_, y_old_, ys_, scale_, err5_, err3_, tmp_, dy_;
  MatrixXd K_, F_;
  // run_adaptive's locals
  int i_ = 0, s_ = 0;
  double t_ = 0.0, t_bound_ = 0.0, t_final_ = 0.0, h_abs_ = 0.0, h0_ = 0.0, d1_ = 0.0;
  double min_step_ = 0.0, h_ = 0.0, t_new_ = 0.0, t_old_ = 0.0;
  bool rejected_ = false;

  const double* a_row(int s) const { return dp5_ ? rk45::A[s] : dop853::A[s]; }
  // out = sum_j w_j K_j over the first m stages (numpy's K[:m].T @ w)
  // (run_adaptive's Eigen statements o.setZero(); o += w_j K_j, element by element: the same
  // operations, o_e = o_e + w_j K_je in the order of j, without a dispatch per term)
  void combine(const double* w, int m, VectorXd& o) const {
    const int n = n_;
    double* out = o.data();
    const double* K = K_.data();
    int nz[dop853::N_STAGES_EXTENDED], nnz = 0;
    for (int j = 0; j < m; ++j)
      if (w[j] != 0.0) nz[nnz++] = j;
    for (int e = 0; e < n; ++e) {  // each element's sum in a register (independent chains)
      double acc = 0.0;
      for (int t = 0; t < nnz; ++t) acc += w[nz[t]] * K[e + static_cast<long>(nz[t]) * n];
      out[e] = acc;
    }
  }
  // o = y + (sum_j w_j K_j) h, the sum as combine's: run_adaptive's combine(w, m, dy);
  // tmp = y + dy * h, in one pass
  void stage_point(const double* w, int m, const VectorXd& y, double h, VectorXd& o) const {
    const int n = n_;
    const double* K = K_.data();
    const double* yy = y.data();
    double* out = o.data();
    int nz[dop853::N_STAGES_EXTENDED], nnz = 0;
    for (int j = 0; j < m; ++j)
      if (w[j] != 0.0) nz[nnz++] = j;
    for (int e = 0; e < n; ++e) {
      double acc = 0.0;
      for (int t = 0; t < nnz; ++t) acc += w[nz[t]] * K[e + static_cast<long>(nz[t]) * n];
      out[e] = yy[e] + acc * h;
    }
  }
  bool finite(const VectorXd& y) const {
    const auto qv = y.head(2 * nv_);
    return qv.allFinite() && qv.cwiseAbs().maxCoeff() < blowup_;
  }
  void sample(int i, const VectorXd& y) {
    out.Q.row(i) = y.head(nv_).transpose();
    out.V.row(i) = y.segment(nv_, nv_).transpose();
    out.D(i) = y(2 * nv_);
  }
  Status watch() const {
    if (out.evaluations > max_evaluations_) return Status::over_evaluations;
    if (wall_ > max_wall_s_) return Status::over_wall_time;
    return Status::ok;
  }
  bool too_stiff(double t_now) {
    const double wall = wall_;
    const long used = out.evaluations - ck_evaluations_;
    if (used < STIFF_MIN_EVALUATIONS ||
        (used < max_evaluations_ / STIFF_CHECKS && wall - ck_wall_ < STIFF_WINDOW_S))
      return false;
    const double per_evaluation = (t_now - ck_t_) / static_cast<double>(std::max(1L, used));
    const double projected =
        static_cast<double>(out.evaluations) + (t_final_ - t_now) / per_evaluation;
    const long steps = out.steps - ck_steps_;
    out.h_mean = steps > 0 ? (t_now - ck_t_) / static_cast<double>(steps) : 0.0;
    ck_evaluations_ = out.evaluations;
    ck_steps_ = out.steps;
    ck_t_ = t_now;
    ck_wall_ = wall;
    strikes_ =
        projected > STIFF_FACTOR * static_cast<double>(max_evaluations_) ? strikes_ + 1 : 0;
    out.projected = projected;
    return strikes_ >= STIFF_STRIKES;
  }
};

// ask for f(time, y) = (v, a, rate) into dst; resumed here once it is there (counted, as
// run_adaptive's fun, which copies q and v out of y, writes v, then a, then the rate)
#define LANE_ASK(point, time, y, dst)                     \
  do {                                                    \
    req.t = (time);                                       \
    req.q = (y).head(nv_);                                \
    req.v = (y).segment(nv_, nv_);                        \
    Eigen::Map<VectorXd>((dst), nv_) = req.v;             \
    req.a = (dst) + nv_;                                  \
    req.rate = (dst) + 2 * nv_;                           \
    pc_ = (point);                                        \
    return;                                               \
    case (point):                                         \
      ++out.evaluations;                                  \
  } while (0)
#define LANE_END() \
  do {             \
    done = true;   \
    pc_ = -1;      \
    return;        \
  } while (0)

void Stepper::resume() {
  switch (pc_) {
    case 0:
      sample(0, y_);
      i_ = 1;
      t_ = 0.0;
      t_final_ = (*t_out_)(N_ - 1);
      t_bound_ = t_final_;  // one interval: no breakpoints
      // the solver's start (scipy's RungeKutta.__init__ and select_initial_step)
      LANE_ASK(1, t_, y_, f_.data());
      if (!f_.allFinite()) {  // a non-finite right-hand side: no step size can help
        out.status = Status::diverged;
        out.t_bad = t_;
        out.filled = i_;
        out.t_reached = t_;
        LANE_END();
      }
      {
        const double interval = std::abs(t_bound_ - t_);
        scale_ = (atol_ + y_.array().abs() * rtol_).matrix();
        const double d0 = rms(y_.cwiseQuotient(scale_));
        d1_ = rms(f_.cwiseQuotient(scale_));
        h0_ = (d0 < 1e-5 || d1_ < 1e-5) ? 1e-6 : 0.01 * d0 / d1_;
        h0_ = std::min(h0_, interval);
        tmp_ = y_ + h0_ * f_;
      }
      LANE_ASK(2, t_ + h0_, tmp_, K_.col(1).data());
      {
        const double interval = std::abs(t_bound_ - t_);
        const double d2 = rms((K_.col(1) - f_).cwiseQuotient(scale_)) / h0_;
        const double h1 = (d1_ <= 1e-15 && d2 <= 1e-15)
                              ? std::max(1e-6, h0_ * 1e-3)
                              : std::pow(0.01 / std::max(d1_, d2), 1.0 / (error_order_ + 1));
        h_abs_ = std::min({100 * h0_, h1, interval, max_step_});
      }
      while (t_ != t_bound_) {
        // one step (scipy's RungeKutta._step_impl)
        min_step_ =
            10 * std::abs(std::nextafter(t_, std::numeric_limits<double>::infinity()) - t_);
        if (h_abs_ > max_step_) h_abs_ = max_step_;
        else if (h_abs_ < min_step_) h_abs_ = min_step_;
        rejected_ = false;
        while (true) {
          if (!(h_abs_ >= min_step_)) {  // the step collapsed (or is nan): the state diverges
            out.status = Status::diverged;
            out.t_bad = t_;
            out.filled = i_;
            out.t_reached = t_;
            LANE_END();
          }
          t_new_ = t_ + h_abs_;
          if (t_new_ - t_bound_ > 0) t_new_ = t_bound_;
          h_ = t_new_ - t_;
          h_abs_ = std::abs(h_);
          K_.col(0) = f_;
          for (s_ = 1; s_ < n_stages_; ++s_) {
            stage_point(a_row(s_), s_, y_, h_, tmp_);  // combine, then tmp = y + dy * h
            LANE_ASK(3, t_ + c_[s_] * h_, tmp_, K_.col(s_).data());
          }
          combine(b_, n_stages_, dy_);
          y_new_ = y_ + h_ * dy_;
          LANE_ASK(4, t_ + h_, y_new_, K_.col(n_stages_).data());
          {
            const int n = n_;
            scale_ = (atol_ + y_.array().abs().max(y_new_.array().abs()) * rtol_).matrix();
            double error_norm = 0.0;
            if (dp5_) {  // RK45._estimate_error_norm: rms(h K^T E / scale)
              combine(rk45::E, n_stages_ + 1, err5_);
              error_norm = rms((err5_ * h_).cwiseQuotient(scale_));
            } else {  // DOP853._estimate_error_norm: the 5th- and 3rd-order estimates blended
              combine(dop853::E5, n_stages_ + 1, err5_);
              combine(dop853::E3, n_stages_ + 1, err3_);
              const double e5 = err5_.cwiseQuotient(scale_).squaredNorm(),
                           e3 = err3_.cwiseQuotient(scale_).squaredNorm();
              if (!(e5 == 0.0 && e3 == 0.0))
                error_norm = h_abs_ * e5 / std::sqrt((e5 + 0.01 * e3) * n);
            }
            if (error_norm < 1) {
              double factor =
                  error_norm == 0 ? MAX_FACTOR
                                  : std::min(MAX_FACTOR,
                                             SAFETY * std::pow(error_norm, error_exponent_));
              if (rejected_) factor = std::min(1.0, factor);
              h_abs_ *= factor;
              break;
            }
            // max(MIN_FACTOR, nan) is MIN_FACTOR, as in Python
            h_abs_ *= std::max(MIN_FACTOR, SAFETY * std::pow(error_norm, error_exponent_));
          }
          rejected_ = true;
          ++out.rejected;
          out.status = watch();
          if (out.status != Status::ok) {
            out.filled = i_;
            out.t_reached = t_;
            LANE_END();
          }
        }
        t_old_ = t_;
        y_old_ = y_;
        t_ = t_new_;
        y_ = y_new_;
        f_ = K_.col(n_stages_);
        ++out.steps;
        out.t_reached = t_;
        if (!finite(y_) || !f_.allFinite()) {
          out.status = Status::diverged;
          out.t_bad = t_;
          out.filled = i_;
          LANE_END();
        }
        if (i_ < N_ && (*t_out_)(i_) <= t_ + SAMPLE_SLACK) {  // dense output for the samples
          if (dp5_) {  // RK45's dense output: F.col(k) = K P[:, k] (RkDenseOutput's Q)
            double w[rk45::N_STAGES + 1];
            for (int k = 0; k < 4; ++k) {
              for (int j = 0; j <= n_stages_; ++j) w[j] = rk45::P[j][k];
              combine(w, n_stages_ + 1, dy_);
              F_.col(k) = dy_;
            }
          } else {  // DOP853._dense_output_impl: three more stages
            for (s_ = dop853::N_STAGES + 1; s_ < dop853::N_STAGES_EXTENDED; ++s_) {
              stage_point(dop853::A[s_], s_, y_old_, h_, tmp_);
              LANE_ASK(5, t_old_ + dop853::C[s_] * h_, tmp_, K_.col(s_).data());
            }
            F_.col(0) = y_ - y_old_;
            F_.col(1) = h_ * K_.col(0) - F_.col(0);
            F_.col(2) = 2 * F_.col(0) - h_ * (f_ + K_.col(0));
            for (int r = 0; r < dop853::INTERPOLATOR_POWER - 3; ++r) {
              combine(dop853::D[r], dop853::N_STAGES_EXTENDED, dy_);
              F_.col(3 + r) = h_ * dy_;
            }
          }
          const double span = t_ - t_old_;
          while (i_ < N_ && (*t_out_)(i_) <= t_ + SAMPLE_SLACK) {
            const double ti = (*t_out_)(i_);
            if (ti < t_) {
              const double x = (ti - t_old_) / span;
              if (dp5_) {  // y_old + span Q (x, x^2, x^3, x^4)
                ys_ = x * F_.col(0);
                double p = x;
                for (int k = 1; k < 4; ++k) {
                  p *= x;
                  ys_ += p * F_.col(k);
                }
                ys_ = span * ys_ + y_old_;
              } else {  // Dop853DenseOutput: Horner in x and 1 - x
                ys_.setZero();
                for (int r = dop853::INTERPOLATOR_POWER - 1, k = 0; r >= 0; --r, ++k) {
                  ys_ += F_.col(r);
                  ys_ *= (k % 2 == 0) ? x : 1 - x;
                }
                ys_ += y_old_;
              }
            } else {
              ys_ = y_;
            }
            if (!finite(ys_)) {
              out.status = Status::diverged;
              out.t_bad = ti;
              out.filled = i_;
              LANE_END();
            }
            sample(i_, ys_);
            ++i_;
          }
        }
        if (i_ < N_) {  // the budget, as coopreach.budget.RunBudget.check
          out.status = watch();
          if (out.status == Status::ok && too_stiff(t_)) out.status = Status::stiff;
          if (out.status != Status::ok) {
            out.filled = i_;
            LANE_END();
          }
        }
      }
      for (; i_ < N_; ++i_) sample(i_, y_);  // samples at the very end (round-off in t_out)
      out.filled = N_;
      LANE_END();
    default:
      throw std::logic_error("lanes: a finished run was resumed");
  }
}

// One undelayed fixed-step run: FastLoop::run_fixed (integrators.cpp) with t0 = 0 and no
// torque or wave samples (run_many_fixed's case), statement for statement, stepped by
// requests as Stepper is. Euler's second request is its torques_at(t, q, v), for the rate.
class FixedStepper {
 public:
  Request req;
  bool done = true;
  FixedRun out;

  void start(FastLoop* loop, const VectorXd& q0, const VectorXd& v0, double dt, int every,
             int n_out, double last_dt, int last_steps, bool rk4, double blowup) {
    loop_ = loop;
    dt_ = dt;
    last_dt_ = last_dt;
    every_ = every;
    n_out_ = n_out;
    last_steps_ = last_steps;
    rk4_ = rk4;
    blowup_ = blowup;
    const int nv = static_cast<int>(q0.size());
    out = FixedRun();
    out.Q = RowMatrixXd::Constant(n_out, nv, NAN);
    out.V = RowMatrixXd::Constant(n_out, nv, NAN);
    out.D = VectorXd::Zero(n_out);
    q_ = q0;
    v_ = v0;
    for (VectorXd* x : {&q2_, &q3_, &q4_, &v2_, &v3_, &v4_, &a1_, &a2_, &a3_, &a4_, &tmp_, &dq_})
      x->resize(nv);
    pc_ = 0;
    done = false;
  }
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

// ask for a = acceleration_at(time, q, v) into a and rate(v) into r; resumed here
#define FIXED_ASK(point, time, qq, vv, aa, rr) \
  do {                                         \
    req.t = (time);                            \
    req.q = (qq);                              \
    req.v = (vv);                              \
    req.a = (aa);                              \
    req.rate = &(rr);                          \
    pc_ = (point);                             \
    return;                                    \
    case (point):;                             \
  } while (0)

void FixedStepper::resume() {
  switch (pc_) {
    case 0:
      d_ = 0.0;
      t_ = 0.0;
      out.Q.row(0) = q_;
      out.V.row(0) = v_;
      out.D(0) = 0.0;
      for (i_ = 1; i_ < n_out_; ++i_) {
        steps_ = (i_ < n_out_ - 1) ? every_ : last_steps_;
        h_ = (i_ < n_out_ - 1) ? dt_ : last_dt_;
        for (s_ = 0; s_ < steps_; ++s_) {
          if (rk4_) {
            h2_ = 0.5 * h_;
            FIXED_ASK(1, t_, q_, v_, a1_.data(), r1_);
            dq_ = h2_ * v_;
            loop_->integrate(q_, dq_, q2_);
            v2_ = v_ + h2_ * a1_;
            FIXED_ASK(2, t_ + h2_, q2_, v2_, a2_.data(), r2_);
            dq_ = h2_ * v2_;
            loop_->integrate(q_, dq_, q3_);
            v3_ = v_ + h2_ * a2_;
            FIXED_ASK(3, t_ + h2_, q3_, v3_, a3_.data(), r3_);
            dq_ = h_ * v3_;
            loop_->integrate(q_, dq_, q4_);
            v4_ = v_ + h_ * a3_;
            FIXED_ASK(4, t_ + h_, q4_, v4_, a4_.data(), r4_);
            {
              const double w = h_ / 6.0;
              dq_ = w * (v_ + 2.0 * v2_ + 2.0 * v3_ + v4_);
              loop_->integrate(q_, dq_, tmp_);
              v_ = v_ + w * (a1_ + 2.0 * a2_ + 2.0 * a3_ + a4_);
              q_ = tmp_;
              d_ = d_ + w * (r1_ + 2.0 * r2_ + 2.0 * r3_ + r4_);
            }
          } else {
            FIXED_ASK(5, t_, q_, v_, a1_.data(), r_unused_);
            v_ += h_ * a1_;
            dq_ = h_ * v_;
            loop_->integrate(q_, dq_, tmp_);
            q_ = tmp_;
            FIXED_ASK(6, t_, q_, v_, nullptr, r1_);  // the rate reads the torque at (t, q, v+)
            d_ = d_ + h_ * r1_;
          }
          t_ += h_;
        }
        if (!q_.allFinite() || !v_.allFinite() || q_.cwiseAbs().maxCoeff() >= blowup_ ||
            v_.cwiseAbs().maxCoeff() >= blowup_) {
          out.filled = i_;
          out.status = Status::diverged;
          LANE_END();
        }
        out.Q.row(i_) = q_;
        out.V.row(i_) = v_;
        out.D(i_) = d_;
      }
      out.filled = n_out_;
      out.status = Status::ok;
      LANE_END();
    default:
      throw std::logic_error("lanes: a finished run was resumed");
  }
}

#undef FIXED_ASK
#undef LANE_ASK
#undef LANE_END

}  // namespace coopreach_lanes

using coopreach_lanes::FixedStepper;
using coopreach_lanes::Request;
using coopreach_lanes::Stepper;

// A thread's lane group: L runs, their requests evaluated together (FastLoop's friend).
class LaneRunner {
 public:
  LaneRunner(const LaneFns& fns, int nv, int n_frames, bool gravity)
      : fns_(fns), L_(fns.kinematics ? fns.width : 1), nv_(nv), frames_(n_frames),
        gravity_(gravity) {
    const size_t L = static_cast<size_t>(L_);
    q_.assign(nv * L, 0.0);
    cs_.assign(2 * nv * L, 0.0);
    for (size_t e = 0; e < static_cast<size_t>(nv) * L; ++e) cs_[e] = 1.0;  // cos 0: idle lanes
    v_.assign(nv * L, 0.0);
    tau_.assign(nv * L, 0.0);
    x_.assign(3 * n_frames * L, 0.0);
    J_.assign(3 * static_cast<size_t>(nv) * n_frames * L, 0.0);
    g_.assign(nv * L, 0.0);
    a_.assign(nv * L, 0.0);
  }
  int width() const { return L_; }

  // Evaluates the requests of the lanes l with loops[l] != nullptr.
  template <class S>
  void evaluate(std::vector<S>& st, const std::vector<FastLoop*>& loops) {
    const int nv = nv_, L = L_;
    if (!fns_.kinematics) {  // each lane's own (scalar) dynamics
      for (int l = 0; l < L; ++l)
        if (loops[l]) scalar(st[l].req, *loops[l]);
      return;
    }
    for (int l = 0; l < L; ++l) {
      if (!loops[l]) continue;
      const Request& s = st[l].req;
      for (int e = 0; e < nv; ++e) q_[e * L + l] = s.q(e);
      if (!fns_.trig) {
        FastLoop& lp = *loops[l];
        lp.gen_trig(s.q);
        for (int e = 0; e < 2 * nv; ++e) cs_[e * L + l] = lp.gen_.cs(e);
      }
    }
    {
      if (fns_.trig) {
        const double* targ[1] = {q_.data()};
        double* tres[1] = {cs_.data()};
        fns_.trig(targ, tres);
      }
      const double* arg[2] = {q_.data(), cs_.data()};
      double* res[2] = {x_.data(), J_.data()};
      fns_.kinematics(arg, res);
      if (gravity_) {
        double* gres[1] = {g_.data()};
        fns_.gravity(arg, gres);
      }
    }
    for (int l = 0; l < L; ++l) {
      if (!loops[l]) continue;
      const Request& s = st[l].req;
      FastLoop& lp = *loops[l];
      GeneratedDynamics& gd = lp.gen_;
      for (long e = 0; e < gd.x.size(); ++e) gd.x(e) = x_[e * L + l];
      double* J = gd.J.data();
      for (long e = 0; e < gd.J.size(); ++e) J[e] = J_[e * L + l];
      if (gravity_)
        for (int e = 0; e < nv; ++e) gd.g(e) = g_[e * L + l];
      lp.t_ = s.t;
      const VectorXd& tau = torques(lp, s.q, s.v);
      for (int e = 0; e < nv; ++e) {
        tau_[e * L + l] = tau(e);
        v_[e * L + l] = s.v(e);
      }
      *s.rate = rate(lp, s.v);  // reads the torque's rates: before the next lane's torque
    }
    bool aba = false;
    for (int l = 0; l < L; ++l) aba = aba || (loops[l] && st[l].req.a);
    if (!aba) return;  // torques and rates only
    {
      const double* arg[4] = {q_.data(), v_.data(), tau_.data(), cs_.data()};
      double* res[1] = {a_.data()};
      fns_.aba(arg, res);
    }
    for (int l = 0; l < L; ++l) {
      double* a = loops[l] ? st[l].req.a : nullptr;
      if (a)
        for (int e = 0; e < nv; ++e) a[e] = a_[e * L + l];
    }
  }

  // FastLoop::rate(v) (integrators.cpp), after the lane's torque
  static double rate(FastLoop& lp, const VectorXd& v) { return lp.rate(v); }

  // tau(t, q, v) of lp from the lane's kinematics (in lp.gen_): FastLoop's own
  // torques_from_kinematics (dynamics.cpp), told not to compute the kinematics again
  static const VectorXd& torques(FastLoop& lp, const VectorXd& q, const VectorXd& v) {
    lp.lane_fed_ = true;
    const VectorXd& tau = lp.torques_from_kinematics(q, v);
    lp.lane_fed_ = false;
    return tau;
  }

 private:
  // the request by the lane's own engine: acceleration_at(t, q, v), then rate(v)
  void scalar(const Request& s, FastLoop& lp) {
    if (s.a)
      Eigen::Map<VectorXd>(s.a, nv_) = lp.acceleration_at(s.t, s.q, s.v);
    else
      lp.torques_at(s.t, s.q, s.v);
    *s.rate = lp.rate(s.v);
  }
  LaneFns fns_;
  int L_, nv_, frames_;
  bool gravity_;
  std::vector<double> q_, cs_, v_, tau_, x_, J_, g_, a_;
};

namespace {

// The checks shared by the lane runs; sets `gravity` (any loop compensates it) and lowers
// `threads` to 1 when a loop is given twice.
void check_lanes(const char* what, const std::vector<FastLoop*>& loops,
                 const std::vector<VectorXd>& q0s, const std::vector<VectorXd>& v0s,
                 const LaneFns& fns, bool& gravity, int& threads) {
  const std::string w(what);
  const size_t n = loops.size();
  if (q0s.size() != n || v0s.size() != n)
    throw std::invalid_argument(w + ": one q0 and v0 per loop");
  if (fns.width < 1 || fns.width > 16)
    throw std::invalid_argument(w + ": a lane width of 1 to 16");
  if (fns.kinematics && (!fns.gravity || !fns.aba))
    throw std::invalid_argument(w + ": kinematics, gravity and aba, or none");
  std::uintptr_t model = 0;
  gravity = false;
  for (size_t i = 0; i < n; ++i) {
    if (!loops[i]) throw std::invalid_argument(w + ": a loop is None");
    if (loops[i]->delayed())
      throw std::invalid_argument(w + ": delayed loops run one at a time");
    if (q0s[i].size() != loops[i]->nv() || v0s[i].size() != loops[i]->nv())
      throw std::invalid_argument(w + ": q0 and v0 need nv entries");
    if (fns.kinematics) {
      const std::uintptr_t m = loops[i]->generated_address();
      if (m == 0 || (model != 0 && m != model) || loops[i]->nv() != loops[0]->nv())
        throw std::invalid_argument(w + ": the loops of a lane batch need one model's "
                                    "generated dynamics (FastLoop.generated_address)");
      model = m;
    }
    gravity = gravity || loops[i]->compensates_gravity();
  }
  std::vector<FastLoop*> sorted(loops);
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) threads = 1;
}

constexpr int CHARGE_ROUNDS = 8;  // lane rounds between the wall-time charges (~5 us)

// `threads` lane groups run the n runs (S: a stepper with start(k), resume(), done, out, req);
// runs are handed out one at a time, and a run that ends leaves its lane to the next.
template <class S, class Result, class Start>
void lane_pool(const std::vector<FastLoop*>& loops, const LaneFns& fns, bool gravity,
               int threads, std::vector<Result>& out, const Start& start) {
  const size_t n = loops.size();
  if (n == 0) return;
  const int nv = loops[0]->nv();
  const int frames = loops[0]->generated() ? loops[0]->generated_frames() : 0;
  std::atomic<size_t> next{0};
  std::vector<std::exception_ptr> errors(static_cast<size_t>(std::max(1, threads)));
  auto work = [&](size_t worker) {
    try {
      LaneRunner runner(fns, nv, frames, gravity);
      const int L = runner.width();
      std::vector<S> st(L);
      std::vector<FastLoop*> lane(L, nullptr);
      std::vector<size_t> job(L, 0);
      // give lane l the next queued run (or leave it idle), storing the runs that end
      auto refill = [&](int l) {
        lane[l] = nullptr;
        for (size_t k = next++; k < n; k = next++) {
          start(st[l], k);
          st[l].resume();
          if (!st[l].done) {
            job[l] = k;
            lane[l] = loops[k];
            return;
          }
          out[k] = std::move(st[l].out);
        }
      };
      for (int l = 0; l < L; ++l) refill(l);
      // each run's wall time is its share of the group's: every CHARGE_ROUNDS rounds, the
      // time since the last charge split among the lanes then busy (one clock read per
      // CHARGE_ROUNDS rounds instead of one per step and run)
      auto last = coopreach_lanes::Clock::now();
      int rounds = 0;
      while (std::any_of(lane.begin(), lane.end(), [](FastLoop* p) { return p != nullptr; })) {
        if (++rounds == CHARGE_ROUNDS) {
          rounds = 0;
          const auto now = coopreach_lanes::Clock::now();
          const int busy = static_cast<int>(
              std::count_if(lane.begin(), lane.end(), [](FastLoop* p) { return p != nullptr; }));
          const double share = std::chrono::duration<double>(now - last).count() / busy;
          last = now;
          for (int l = 0; l < L; ++l)
            if (lane[l]) st[l].charge(share);
        }
        runner.evaluate(st, lane);
        for (int l = 0; l < L; ++l) {
          if (!lane[l]) continue;
          st[l].resume();
          if (st[l].done) {
            out[job[l]] = std::move(st[l].out);
            refill(l);
          }
        }
      }
    } catch (...) {
      errors[worker] = std::current_exception();
      next = n;  // the other threads stop taking runs
    }
  };
  const size_t T = std::min(n, static_cast<size_t>(std::max(1, threads)));
  std::vector<std::thread> pool;
  for (size_t t = 1; t < T; ++t) pool.emplace_back(work, t);
  work(0);
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

}  // namespace

std::vector<AdaptiveRun> run_lanes_adaptive(const std::vector<FastLoop*>& loops,
                                            const std::vector<VectorXd>& q0s,
                                            const std::vector<VectorXd>& v0s,
                                            const VectorXd& t_out, const std::string& method,
                                            double rtol, double atol, double blowup,
                                            const std::vector<long>& max_evaluations,
                                            const std::vector<double>& max_wall_s,
                                            const LaneFns& fns, int threads) {
  const size_t n = loops.size();
  if (max_evaluations.size() != n || max_wall_s.size() != n)
    throw std::invalid_argument("run_lanes_adaptive: one budget per loop");
  if (method != "DOP853" && method != "RK45")
    throw std::invalid_argument("adaptive method '" + method + "': the engine runs DOP853, RK45");
  if (t_out.size() < 1) throw std::invalid_argument("run_lanes_adaptive: no sample times");
  bool gravity = false;
  check_lanes("run_lanes_adaptive", loops, q0s, v0s, fns, gravity, threads);
  const bool dp5 = method == "RK45";
  std::vector<AdaptiveRun> out(n);
  lane_pool<Stepper>(loops, fns, gravity, threads, out, [&](Stepper& st, size_t k) {
    st.start(q0s[k], v0s[k], &t_out, dp5, rtol, atol, blowup, max_evaluations[k],
             max_wall_s[k]);
  });
  return out;
}

std::vector<FixedRun> run_lanes_fixed(const std::vector<FastLoop*>& loops,
                                      const std::vector<VectorXd>& q0s,
                                      const std::vector<VectorXd>& v0s, double dt, int every,
                                      int n_out, double last_dt, int last_steps, bool rk4,
                                      double blowup, const LaneFns& fns, int threads) {
  if (n_out < 1) throw std::invalid_argument("run_lanes_fixed: no samples");
  bool gravity = false;
  check_lanes("run_lanes_fixed", loops, q0s, v0s, fns, gravity, threads);
  std::vector<FixedRun> out(loops.size());
  lane_pool<FixedStepper>(loops, fns, gravity, threads, out, [&](FixedStepper& st, size_t k) {
    st.start(loops[k], q0s[k], v0s[k], dt, every, n_out, last_dt, last_steps, rk4, blowup);
  });
  return out;
}
