// The engine's integrators, stepped by requests (stepper.hpp): Stepper is the adaptive run
// (DOP853, Hairer's explicit Runge-Kutta 8(5,3) with its 7th-order dense output, or RK45,
// Dormand-Prince 5(4) with its 4th-order dense output), stepped as scipy.integrate's classes
// step them (the same initial step, error norm, step-size control and dense output), so that
// a run matches scipy's closely (not bitwise: sums are taken in another order);
// FixedStepper the fixed-step run of a lane. A request is one evaluation of the right-hand
// side: the stepper returns at each (req) and is resumed there once it is answered (a switch
// on the point it stopped at, Duff's device style), so that one code serves a lone run
// (FastLoop::run_adaptive, adaptive.cpp) and the runs of a lane group (lanes.cpp), whose
// numbers are therefore the same bit for bit (tests/test_lanes*.py). Eigen only (compiled
// in integration.cpp).
//
// The state is y = (q, v, D), D the dissipation integral, integrated in coordinates (joints
// that add). Samples come from the dense output at t_out. A delayed loop records every
// accepted step point (t, q, v, a), takes steps of at most max_step and restarts the method
// (a new initial step) at each breakpoint, as coopreach/sim/reference.py's run_adaptive does.
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "stepper.hpp"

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

namespace coopreach_step {

void Stepper::start(const VectorXd& q0, const VectorXd& v0, const VectorXd* t_out, bool dp5,
                    double rtol, double atol, double blowup, long max_evaluations,
                    double max_wall_s, const StepperOptions& options) {
  started_ = last_poll_ = Clock::now();
  wall_ = 0.0;
  own_clock_ = options.own_clock;
  max_step_ = options.max_step;
  progress_ = options.progress && *options.progress ? options.progress : nullptr;
  interrupted_ = options.interrupted && *options.interrupted ? options.interrupted : nullptr;
  past_ = options.past;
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
  if (past_) out.Tau = out.Q;
  t_final_ = (*t_out)(N_ - 1);
  ends_.clear();
  if (options.breaks)
    for (int b = 0; b < options.breaks->size(); ++b) {
      const double tb = (*options.breaks)(b);
      if (tb > 0.0 && tb < t_final_) ends_.push_back(tb);
    }
  ends_.push_back(t_final_);
  for (VectorXd* x : {&y_, &y_new_, &f_, &y_old_, &ys_, &scale_, &err5_, &err3_, &tmp_, &dy_,
                      &acc_})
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

// Why the run must stop now: over the evaluation budget, over the wall-time budget, a signal
// arrived (its Python exception is set), or ok. Called after every step, accepted or rejected
// (a run whose steps are all rejected must stop too).
Status Stepper::watch() {
  if (out.evaluations > max_evaluations_) return Status::over_evaluations;
  if (!own_clock_) return wall_ > max_wall_s_ ? Status::over_wall_time : Status::ok;
  const auto now = Clock::now();
  if (std::chrono::duration<double>(now - started_).count() > max_wall_s_)
    return Status::over_wall_time;
  if (interrupted_ && std::chrono::duration<double>(now - last_poll_).count() >= POLL_S) {
    last_poll_ = now;
    if ((*interrupted_)()) return Status::interrupted;
  }
  return Status::ok;
}

// The stiffness watch after accepted steps: true when the run is to stop as stiff
// (out.projected: the evaluations it would need at the rate of the last window).
bool Stepper::too_stiff(double t_now) {
  const double wall_now = wall();
  const long used = out.evaluations - ck_evaluations_;
  if (used < STIFF_MIN_EVALUATIONS ||
      (used < max_evaluations_ / STIFF_CHECKS && wall_now - ck_wall_ < STIFF_WINDOW_S))
    return false;
  const double per_evaluation = (t_now - ck_t_) / static_cast<double>(std::max(1L, used));
  const double projected =
      static_cast<double>(out.evaluations) + (t_final_ - t_now) / per_evaluation;  // inf if 0
  const long steps = out.steps - ck_steps_;
  out.h_mean = steps > 0 ? (t_now - ck_t_) / static_cast<double>(steps) : 0.0;
  ck_evaluations_ = out.evaluations;
  ck_steps_ = out.steps;
  ck_t_ = t_now;
  ck_wall_ = wall_now;
  strikes_ =
      projected > STIFF_FACTOR * static_cast<double>(max_evaluations_) ? strikes_ + 1 : 0;
  out.projected = projected;
  return strikes_ >= STIFF_STRIKES;
}

// ask for f(time, y) = (v, a, rate) into dst; resumed here once it is there (counted; the
// request copies q and v out of y and writes v, then the answer writes a, then the rate)
#define STEP_ASK(point, time, y, dst)                     \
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
#define STEP_END() \
  do {             \
    done = true;   \
    pc_ = -1;      \
    return;        \
  } while (0)

void Stepper::resume() {
  switch (pc_) {
    case 0:
      sample(0, 0.0, y_);
      i_ = 1;
      t_ = 0.0;
      for (e_ = 0; e_ < static_cast<int>(ends_.size()); ++e_) {
        t_bound_ = ends_[e_];
        // the solver's start (scipy's RungeKutta.__init__ and select_initial_step)
        STEP_ASK(1, t_, y_, f_.data());
        if (!f_.allFinite()) {  // a non-finite right-hand side: no step size can help
          out.status = Status::diverged;
          out.t_bad = t_;
          out.filled = i_;
          out.t_reached = t_;
          STEP_END();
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
        STEP_ASK(2, t_ + h0_, tmp_, K_.col(1).data());
        {
          const double interval = std::abs(t_bound_ - t_);
          const double d2 = rms((K_.col(1) - f_).cwiseQuotient(scale_)) / h0_;
          const double h1 = (d1_ <= 1e-15 && d2 <= 1e-15)
                                ? std::max(1e-6, h0_ * 1e-3)
                                : std::pow(0.01 / std::max(d1_, d2), 1.0 / (error_order_ + 1));
          h_abs_ = std::min({100 * h0_, h1, interval, max_step_});
        }
        if (past_) record_point(t_, y_, f_);
        while (t_ != t_bound_) {
          // one step (scipy's RungeKutta._step_impl)
          min_step_ =
              10 * std::abs(std::nextafter(t_, std::numeric_limits<double>::infinity()) - t_);
          if (h_abs_ > max_step_) h_abs_ = max_step_;
          else if (h_abs_ < min_step_) h_abs_ = min_step_;
          rejected_ = false;
          while (true) {
            if (!(h_abs_ >= min_step_)) {  // the step collapsed (or is nan): it diverges
              out.status = Status::diverged;
              out.t_bad = t_;
              out.filled = i_;
              out.t_reached = t_;
              STEP_END();
            }
            t_new_ = t_ + h_abs_;
            if (t_new_ - t_bound_ > 0) t_new_ = t_bound_;
            h_ = t_new_ - t_;
            h_abs_ = std::abs(h_);
            K_.col(0) = f_;
            // as scipy's rk_step: the increment summed first, then added to y (adding each
            // stage's share to y would round at |y| every time, noise the error estimate sees)
            for (s_ = 1; s_ < n_stages_; ++s_) {
              stage_point(a_row(s_), s_, y_, h_, tmp_);  // combine, then tmp = y + dy * h
              STEP_ASK(3, t_ + c_[s_] * h_, tmp_, K_.col(s_).data());
            }
            combine(b_, n_stages_, dy_);
            y_new_ = y_ + h_ * dy_;
            STEP_ASK(4, t_ + h_, y_new_, K_.col(n_stages_).data());
            {
              const int n = n_;
              scale_ = (atol_ + y_.array().abs().max(y_new_.array().abs()) * rtol_).matrix();
              double error_norm = 0.0;
              if (dp5_) {  // RK45._estimate_error_norm: rms(h K^T E / scale)
                combine(rk45::E, n_stages_ + 1, err5_);
                error_norm = rms((err5_ * h_).cwiseQuotient(scale_));
              } else {  // DOP853._estimate_error_norm: the 5th- and 3rd-order estimates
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
              STEP_END();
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
            STEP_END();
          }
          // a delayed DOP853 run keeps every step's 7th-order interpolant as its past (the
          // method's own order); the three extra stages read only the past before t_old
          if ((past_ && !dp5_) || (i_ < N_ && (*t_out_)(i_) <= t_ + SAMPLE_SLACK)) {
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
                STEP_ASK(5, t_old_ + dop853::C[s_] * h_, tmp_, K_.col(s_).data());
              }
              F_.col(0) = y_ - y_old_;
              F_.col(1) = h_ * K_.col(0) - F_.col(0);
              F_.col(2) = 2 * F_.col(0) - h_ * (f_ + K_.col(0));
              for (int r = 0; r < dop853::INTERPOLATOR_POWER - 3; ++r) {
                combine(dop853::D[r], dop853::N_STAGES_EXTENDED, dy_);
                F_.col(3 + r) = h_ * dy_;
              }
            }
          }
          if (past_) {
            if (!dp5_)
              past_->record(t_, y_.head(nv_), y_.segment(nv_, nv_), f_.segment(nv_, nv_),
                            F_.topRows(2 * nv_));
            else
              record_point(t_, y_, f_);
          }
          if (i_ < N_ && (*t_out_)(i_) <= t_ + SAMPLE_SLACK) {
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
                STEP_END();
              }
              sample(i_, ti, ys_);
              ++i_;
            }
          }
          if (progress_) (*progress_)(t_);
          if (i_ < N_) {  // the budget, as coopreach.budget.RunBudget.check
            out.status = watch();
            if (out.status == Status::ok && too_stiff(t_)) out.status = Status::stiff;
            if (out.status != Status::ok) {
              out.filled = i_;
              STEP_END();
            }
          }
        }
      }
      for (; i_ < N_; ++i_) sample(i_, t_, y_);  // samples at the very end (round-off in t_out)
      out.filled = N_;
      STEP_END();
    default:
      throw std::logic_error("stepper: a finished run was resumed");
  }
}

void FixedStepper::start(FastLoop* loop, const VectorXd& q0, const VectorXd& v0, double dt,
                         int every, int n_out, double last_dt, int last_steps, bool rk4,
                         double blowup) {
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
          STEP_END();
        }
        out.Q.row(i_) = q_;
        out.V.row(i_) = v_;
        out.D(i_) = d_;
      }
      out.filled = n_out_;
      out.status = Status::ok;
      STEP_END();
    default:
      throw std::logic_error("stepper: a finished run was resumed");
  }
}

#undef FIXED_ASK
#undef STEP_ASK
#undef STEP_END

}  // namespace coopreach_step
