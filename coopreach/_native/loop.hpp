// coopreach's compiled closed loop: the declarations every translation unit shares.
//
// The loop's Pinocchio model and data live behind `PinModel` (pin_model.hpp), which only the
// translation units that call Pinocchio include: the integrators and the bindings compile
// against Eigen alone, so the template-heavy Pinocchio instantiations are split over
// model.cpp, dynamics.cpp and diagnostics.cpp, which build in parallel (setup.py).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <cmath>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "camera.hpp"
#include "generated.hpp"

using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// One revolute joint of the model (coopreach/sim/compiled.py joint_specs).
struct JointSpec {
  int parent = -1;  // the parent joint's index (0: the world), before this joint's
  char axis = '?';  // 'x', 'y' or 'z'
  Eigen::Matrix4d placement = Eigen::Matrix4d::Constant(NAN);  // in the parent joint's frame
  double mass = NAN;                                            // the body's mass [kg]
  Eigen::Vector3d lever = Eigen::Vector3d::Constant(NAN);       // its centre of mass [m]
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Constant(NAN);     // at the centre [kg m^2]
  std::string name;
};

// What a run ended with (every run's result: AdaptiveRun, FixedRun, SampledAdvance,
// CarryRun). The values are the engine's former integer codes.
enum class Status : int {
  ok = 0,                // done: every sample filled
  diverged = 1,          // a non-finite or blown-up state (at t_bad)
  over_evaluations = 2,  // over the evaluation budget
  over_wall_time = 3,    // over the wall-time budget
  interrupted = 4,       // a signal (SIGINT, SIGTERM): its Python exception is set
  stiff = 5,             // too stiff: the projected evaluations are over the budget
  invisible = 6,         // sampled run: a camera frame missed an end point
};

// The engine's description of a closed loop (FastLoop's constructor), filled by name
// (coopreach/sim/compiled.py engine_spec). A field left at its default is missing:
// check_spec (model.cpp) names it. n: the arms (2 for a pair), nv: the joints, k: the task
// dimension; the controller is tau = c - A q - B v - sum_s J_s^T Kp_s (x_s - x_d,s) + g_i(q).
struct EngineSpec {
  std::vector<JointSpec> joints;  // the model's joints (nv), each after its parent
  Eigen::Vector3d gravity = Eigen::Vector3d::Constant(NAN);  // [m/s^2], world frame
  VectorXd armature;                                        // (nv,) rotor inertias [kg m^2]
  std::vector<int> ee_parents;                  // (n,) each arm's end frame's parent joint
  std::vector<Eigen::Matrix4d> ee_placements;   // (n,) each end frame in its parent (4, 4)
  std::vector<int> v_starts, v_sizes;           // (n,) each arm's velocity slice
  int task_dim = 0;                             // k: 2 (planar) or 3
  std::vector<int> spring_arms;                 // (s,) each task spring's arm
  std::vector<MatrixXd> spring_Kp;              // (s,) its stiffness (k, k) [N/m]
  std::vector<VectorXd> spring_xd;              // (s,) its rest point (k,) [m]
  MatrixXd A, B;                                // (nv, nv) [N m/rad], [N m s/rad]
  VectorXd c;                                   // (nv,) [N m]
  MatrixXd D;                                   // (nv, nv) the dissipation matrix [N m s/rad]
  std::vector<int> gravity_arms;                // (n,) 1: the arm's gravity compensated
};

// model.cpp: throws std::invalid_argument naming the first field missing or of the wrong
// shape (what was received, what was expected).
void check_spec(const EngineSpec& spec);

// T(t) = T0 + sum_k a_k sin(w_k t + phi_k): coopreach/delays.py's DelayProfile.
struct Profile {
  double T0 = 0.0;
  VectorXd a, w, phi;
  double T(double t) const {
    double out = T0;
    for (int k = 0; k < a.size(); ++k) out += a(k) * std::sin(w(k) * t + phi(k));
    return out;
  }
  double Tdot(double t) const {
    double out = 0.0;
    for (int k = 0; k < a.size(); ++k) out += a(k) * w(k) * std::cos(w(k) * t + phi(k));
    return out;
  }
};

// tau_receiver += G zhat, zhat = mu z_source(t - T(t)) (coopreach/terms/primitives.py
// DelayedJointBlock); with H, the rate gains -v_r^T G zhat + 1/2 zhat^T H zhat.
struct DelayedBlock {
  int receiver, source, signal;  // signal 0: q, 1: v
  MatrixXd G, H;
  Profile profile;
  bool modulate, dissipates;
  VectorXd zhat;
};

// The wave-variable channel (coopreach/terms/primitives.py WaveBlock; wave.cpp): impedance b,
// c = sqrt(2b), sign map S, T_RL (left receives) and T_LR (right receives); its outgoing waves
// o_L, o_R are history columns offset.. offset + 2n; r_l, r_r arrive at the last torques.
struct WaveBlock {
  VectorXd b, c, S;
  Profile left, right;
  int offset = 0;
  VectorXd nodes, weights;  // Gauss-Legendre nodes on [-1, 1] of the window storage
  VectorXd r_l, r_r;
};

// A generated CasADi function, called by its C convention (casadi_int = long long: checked
// in coopreach/sym/codegen.py), with the work sizes of its `f_work`.
using CasadiFn = int (*)(const double** arg, double** res, long long* iw, double* w, int mem);

// An energy term's compiled form (coopreach/terms/primitives.py EnergyBlock; dynamics.cpp):
// fn(q, v, x, J_left, J_right) -> (tau (nv), rate (1)), x the end points (2k) and J the
// end frames' translational Jacobians (k, n_i; column-major), zero when uses_x is false.
// The rate of the last torque evaluation joins FastLoop::rate.
struct EnergyBlock {
  CasadiFn fn = nullptr;
  bool uses_x = false;
  std::vector<const double*> arg;
  std::vector<double*> res;
  std::vector<long long> iw;
  std::vector<double> w;
  VectorXd x, out;
  MatrixXd J[2];
  double rate = 0.0;
};

// Step points (t, y = [q, v], dy = [v, a]) with linear or cubic Hermite interpolation
// (coopreach/history.py).
struct History {
  std::vector<double> t;
  std::vector<VectorXd> y, dy;
  // dense[j]: DOP853's 7th-order interpolant of the step ending at point j (rows y's), or
  // empty for Hermite (coopreach/history.py: the past at the integrator's own order)
  std::vector<MatrixXd> dense;
  VectorXd y0;
  size_t start = 0;
  int order = 3;
  double keep = 0.0;
  void reset(const VectorXd& y_init, int ord, double keep_s) {
    t.clear(); y.clear(); dy.clear(); dense.clear(); start = 0; y0 = y_init; order = ord;
    keep = keep_s;
  }
  void record(double tk, const VectorXd& yk, const VectorXd& dyk,
              const MatrixXd& F = MatrixXd()) {
    if (!t.empty() && tk <= t.back()) {
      size_t n = std::lower_bound(t.begin() + start, t.end(), tk) - t.begin();
      t.resize(n); y.resize(n); dy.resize(n); dense.resize(n);
    }
    t.push_back(tk); y.push_back(yk); dy.push_back(dyk); dense.push_back(F);
    const double cutoff = tk - keep;
    if (t.size() - start > 4 && t[start + 1] < cutoff) {
      size_t j = std::lower_bound(t.begin() + start, t.end(), cutoff) - t.begin();
      start = j > 0 ? j - 1 : 0;
      if (start > 4096 && start > t.size() / 2) {  // compact
        t.erase(t.begin(), t.begin() + start);
        y.erase(y.begin(), y.begin() + start);
        dy.erase(dy.begin(), dy.begin() + start);
        dense.erase(dense.begin(), dense.begin() + start);
        start = 0;
      }
    }
  }
  void at(double tq, VectorXd& out) const {
    if (tq <= 0.0 || t.empty()) { out = y0; return; }
    if (tq >= t.back()) { out = y.back(); return; }
    size_t j = std::upper_bound(t.begin() + start, t.end(), tq) - t.begin();
    if (j <= start) { out = y[start]; return; }
    j -= 1;
    const double h = t[j + 1] - t[j], s = (tq - t[j]) / h;
    if (order == 1) { out = y[j] + s * (y[j + 1] - y[j]); return; }
    const MatrixXd& F = dense[j + 1];
    if (F.size()) {  // Dop853DenseOutput: Horner in s and 1 - s, from y[j]
      out.setZero(y[j].size());
      for (int r = static_cast<int>(F.cols()) - 1, k = 0; r >= 0; --r, ++k) {
        out += F.col(r);
        out *= (k % 2 == 0) ? s : 1 - s;
      }
      out += y[j];
      return;
    }
    const double s2 = s * s, s3 = s2 * s;
    out = (2 * s3 - 3 * s2 + 1) * y[j] + (s3 - 2 * s2 + s) * h * dy[j] +
          (3 * s2 - 2 * s3) * y[j + 1] + (s3 - s2) * h * dy[j + 1];
  }
};

// Per sample: end points (N, 2k), torques (N, nv), each arm's kinetic energy (N, 2),
// gravity potential (N, 2) and end-point velocity J(q) v (N, 2k; translational,
// LOCAL_WORLD_ALIGNED, as DualArm.jacobians).
struct Diagnostics {
  RowMatrixXd X, T, K, P, Xdot;
};

// What an adaptive run returns (FastLoop::run_adaptive).
struct AdaptiveRun {
  int filled = 0;          // samples filled
  Status status = Status::ok;  // ok, diverged (at t_bad), over_evaluations, over_wall_time,
                               // interrupted (its Python exception set), stiff
  double t_bad = NAN;      // time of the divergence [s]
  double t_reached = 0.0;  // last accepted step [s]
  long evaluations = 0;    // right-hand-side evaluations
  long steps = 0, rejected = 0;
  double projected = 0.0;  // stiff: evaluations the run would need at its last rate
  double h_mean = 0.0;     // stiff: the mean accepted step of the last window [s]
  RowMatrixXd Q, V, Tau;   // samples (N, nv); Tau only for delayed loops
  VectorXd D;              // the dissipation integral at the samples [J]
};

struct PinModel;  // Pinocchio's model, data and work arrays (pin_model.hpp)

// A matrix's nonzeros row by row, in column order (dynamics.cpp: the torque's A q and B v):
// row i's are val[start[i] .. start[i + 1]) at the columns col[..]. width: the most in a
// row; when it is 4 or less every row is padded to width entries (zeros at column 0), so
// that row i starts at i * width.
struct SparseRows {
  int width = 0;
  std::vector<int> start, col;
  std::vector<double> val;
};

class FastLoop {
 public:
  explicit FastLoop(const EngineSpec& spec);  // model.cpp (check_spec first)
  ~FastLoop();
  FastLoop(const FastLoop&) = delete;
  FastLoop& operator=(const FastLoop&) = delete;

  int nv() const { return nv_; }
  bool delayed() const { return !blocks_.empty() || !waves_.empty(); }
  int n_waves() const { return static_cast<int>(waves_.size()); }
  // columns of a history row: q, v, then each wave channel's o_L, o_R
  int history_width() const {
    int w = 2 * nv_;
    for (const auto& b : waves_) w += 2 * static_cast<int>(b.b.size());
    return w;
  }

  // dynamics.cpp: the nonlinear joint and spring primitives (coopreach/terms/primitives.py)
  // tau_j -= f_j tanh(v_j / eps_j) (JointTanhBlock; dissipates f v tanh(v / eps))
  void set_coulomb(const VectorXd& f, const VectorXd& eps);
  // the joint-limit barrier's -dP/dq per joint (JointBarrierBlock; conservative)
  void set_barrier(const VectorXd& lower, const VectorXd& upper, const VectorXd& k,
                   const VectorXd& margin);
  // task spring s saturated: f = Kp dx min(1, r0 / r), r = sqrt(dx^T Kp dx)
  void set_spring_saturation(int s, double r0);
  // an energy term's generated function (EnergyBlock), at address fn, with its f_work sizes
  void add_energy(std::uintptr_t fn, long sz_arg, long sz_res, long sz_iw, long sz_w,
                  bool uses_x);
  // an image-space spring (camera.hpp); the sampled run sets its held frame
  void add_image(const ImageBlock& b);
  std::vector<ImageBlock>& images() { return images_; }
  // both end points (left, right) at q, world frame, k each
  std::vector<VectorXd> end_points(const VectorXd& q);
  // the C++ floor of one right-hand side, timed over n repetitions [us each]: Pinocchio's
  // joint Jacobians, both end frames' placements and LOCAL_WORLD_ALIGNED Jacobians, and ABA
  // (what any controller of this kind must compute), with no controller arithmetic
  double floor_us(const VectorXd& q, const VectorXd& v, const VectorXd& tau, long n);

  // integrators.cpp
  void add_delayed(int receiver, int source, int signal, const MatrixXd& G, double T0,
                   const VectorXd& a, const VectorXd& w, const VectorXd& phi, bool modulate,
                   const MatrixXd& H);
  void start_history(const VectorXd& q0, const VectorXd& v0, int order);
  void record(double t, const VectorXd& q, const VectorXd& v, const VectorXd& a,
              const MatrixXd& F = MatrixXd());
  double rate(const VectorXd& v);
  // with Tau, also each wave's storage [J] and supply [W] per sample in Live (N, 2 waves);
  // with times (n_out), t restarts at times(i) at sample i, as coopreach/sim/reference.py does
  int run_fixed(const VectorXd& q0, const VectorXd& v0, double dt, int every, int n_out,
                double last_dt, int last_steps, bool rk4, double blowup, RowMatrixXd& Q,
                RowMatrixXd& V, VectorXd& Dint, double t0 = 0.0, RowMatrixXd* Tau = nullptr,
                RowMatrixXd* Live = nullptr, const VectorXd* times = nullptr);

  // wave.cpp: the wave-variable channel (fixed-step runs only)
  void add_wave(const VectorXd& b, const VectorXd& S, const Profile& left,
                const Profile& right, const VectorXd& nodes, const VectorXd& weights);
  // each wave's (storage, supply) at t with the waves of the last torques_at(t, q, v)
  void wave_audit(double t, const VectorXd& v, double* out);
  VectorXd rhs(double t, const VectorXd& y);

  // adaptive.cpp: "DOP853" or "RK45" with its dense output over the sample times t_out.
  AdaptiveRun run_adaptive(const VectorXd& q0, const VectorXd& v0, const VectorXd& t_out,
                           const std::string& method, double rtol, double atol, double max_step, const VectorXd& breaks,
                           double blowup, long max_evaluations, double max_wall_s,
                           const std::function<void(double)>& progress,
                           const std::function<bool()>& interrupted = nullptr);

  // dynamics.cpp: a = ABA(q, v, tau(t, q, v)); also leaves tau_ set (evaluate).
  const VectorXd& acceleration(const VectorXd& q, const VectorXd& v);
  // dynamics.cpp: the rigid-body dynamics alone, a = ABA(q, v, tau) (aba_world.hpp), and
  // end frame i's 6 x nv LOCAL_WORLD_ALIGNED Jacobian from ABA's first pass (for the tests)
  VectorXd aba(const VectorXd& q, const VectorXd& v, const VectorXd& tau);
  MatrixXd end_jacobian(int i, const VectorXd& q, const VectorXd& v);
  const VectorXd& torques(const VectorXd& q, const VectorXd& v);
  // tau(t, q, v) from the kinematics already in the data (data.oMi and data.J at q: after
  // computeJointJacobians or ABA's first pass), when the terms need them
  const VectorXd& torques_from_kinematics(const VectorXd& q, const VectorXd& v);
  bool needs_kinematics() const;
  // ABA's first forward pass at (q, v) into the data: data.oMi, data.J (as
  // computeJointJacobians), data.ov, data.oinertias
  void aba_forward_kinematics(const VectorXd& q, const VectorXd& v);
  const VectorXd& acceleration_at(double t, const VectorXd& q, const VectorXd& v) {
    t_ = t;
    return acceleration(q, v);
  }
  const VectorXd& torques_at(double t, const VectorXd& q, const VectorXd& v) {
    t_ = t;
    return torques(q, v);
  }
  // a = ABA(q, v, tau(t, q, v) + extra): the plant under a held torque (sampled.cpp).
  const VectorXd& acceleration_with(double t, const VectorXd& q, const VectorXd& v,
                                    const VectorXd& extra);

  // generated.cpp: the arm's kinematics, gravity and ABA from generated C (generated.hpp;
  // coopreach/codegen), by address with their f_work sizes, in place of Pinocchio's
  void set_generated(std::uintptr_t kinematics, const std::vector<long>& kin_work,
                     std::uintptr_t gravity, const std::vector<long>& grav_work,
                     std::uintptr_t aba, const std::vector<long>& aba_work,
                     std::uintptr_t energies, const std::vector<long>& energies_work,
                     int n_frames);
  void clear_generated();
  bool generated() const { return gen_.on; }
  int generated_frames() const { return static_cast<int>(gen_.x.size() / 3); }
  bool compensates_gravity() const {
    return std::any_of(gravity_arms_.begin(), gravity_arms_.end(), [](int g) { return g != 0; });
  }
  // the generated kinematics' address (0: none): loops of one model share it (lanes.cpp)
  std::uintptr_t generated_address() const {
    return gen_.on ? reinterpret_cast<std::uintptr_t>(gen_.kinematics.fn) : 0;
  }

  // dynamics.cpp: q_out = q (+) dq on the configuration manifold (pinocchio::integrate).
  void integrate(const VectorXd& q, const VectorXd& dq, VectorXd& q_out) const;

  // diagnostics.cpp
  Diagnostics diagnostics(const RowMatrixXd& Q, const RowMatrixXd& V);

 private:
  std::unique_ptr<PinModel> pin_;
  GeneratedDynamics gen_;                                  // generated.cpp
  friend class LaneRunner;  // lanes.cpp: fills gen_'s outputs for L runs at a time
  // lanes.cpp: gen_.x, gen_.J and gen_.g were filled by the lane functions at this state:
  // torques_from_kinematics reads them instead of calling the generated kinematics/gravity
  bool lane_fed_ = false;
  void gen_trig(const VectorXd& q);  // gen_.cs = [cos q; sin q]
  void gen_kinematics(const VectorXd& q);
  FrameView end_frame(int i);  // end frame i at the last kinematics (generated or Pinocchio's)
  const VectorXd& gen_gravity(const VectorXd& q);
  const VectorXd& gen_aba(const VectorXd& q, const VectorXd& v, const VectorXd& tau);
  void gen_energies(const VectorXd& q, const VectorXd& v, double* K, double* P);
  int k_, nv_ = 0;
  std::vector<int> spring_arms_;
  std::vector<MatrixXd> spring_Kp_;
  std::vector<VectorXd> spring_xd_;
  std::vector<double> spring_r0_;  // saturation radius per spring (inf: none)
  std::vector<int> gravity_arms_;
  VectorXd coulomb_f_, coulomb_eps_;                               // empty: none
  VectorXd bar_lo_, bar_hi_, bar_k_, bar_margin_;                  // empty: none
  std::vector<ImageBlock> images_;
  std::vector<EnergyBlock> energies_;
  void energy_torques(const VectorXd& q, const VectorXd& v);  // dynamics.cpp
  // dynamics.cpp: THE dynamics evaluation, which every acceleration goes through:
  // a = ABA(q, v, tau(t_, q, v) + extra) with extra (nv) or nullptr
  const VectorXd& evaluate(const VectorXd& q, const VectorXd& v, const VectorXd* extra);
  std::vector<int> v_starts_, v_sizes_;
  MatrixXd A_, B_;
  VectorXd c_;
  MatrixXd D_;
  VectorXd tau_, Dv_;
  // dynamics.cpp, set once at construction (prepare_torques): A's, B's and D's nonzeros, whether
  // any arm's gravity is compensated, and the image springs' end point (k)
  SparseRows A_nz_, B_nz_, D_nz_;
  void damping_product(const VectorXd& v);  // Dv_ = D v (D_nz_)
  bool gravity_any_ = false;
  VectorXd image_x_;
  void prepare_torques();
  double t_ = 0.0;
  std::vector<DelayedBlock> blocks_;
  std::vector<WaveBlock> waves_;
  void wave_torques(const VectorXd& v);  // wave.cpp
  void wave_signals(double t, const VectorXd& v, const VectorXd& a, VectorXd& y,
                    VectorXd& dy);       // wave.cpp: the tail of a history row
  History history_;
  VectorXd past_;
};

// What a fixed-step run returns (FastLoop::run_fixed; run_many_fixed, in parallel threads,
// each loop its own model).
struct FixedRun {
  int filled = 0;              // samples filled (stops at a non-finite or blown-up state)
  Status status = Status::ok;  // ok or diverged
  RowMatrixXd Q, V;            // (N, nv) [rad], [rad/s]
  VectorXd D;                  // (N,) the dissipation integral [J]
  RowMatrixXd Tau;             // (N, nv) the torque at the samples [N m]; delayed runs only
  RowMatrixXd Live;            // (N, 2 waves) each wave's storage [J], supply [W]; idem
};
std::vector<FixedRun> run_many_fixed(const std::vector<FastLoop*>& loops,
                                     const std::vector<VectorXd>& q0s,
                                     const std::vector<VectorXd>& v0s, double dt, int every,
                                     int n_out, double last_dt, int last_steps, bool rk4,
                                     double blowup, int threads);

// adaptive.cpp: many loops' adaptive runs (DOP853 or RK45, undelayed) in parallel threads,
// each FastLoop::run_adaptive on its own loop; per-run evaluation and wall-time budgets.
std::vector<AdaptiveRun> run_many_adaptive(const std::vector<FastLoop*>& loops,
                                           const std::vector<VectorXd>& q0s,
                                           const std::vector<VectorXd>& v0s,
                                           const VectorXd& t_out, const std::string& method,
                                           double rtol, double atol, double blowup,
                                           const std::vector<long>& max_evaluations,
                                           const std::vector<double>& max_wall_s, int threads);

// sampled.cpp: a digital controller (the terms of `ctrl`) at period T_s with zero-order hold,
// driving the plant (the terms of `plant` plus the held torque) integrated by RK4 at
// T_s / inner, as coopreach/sampled/driver.py's simulate_sampled does it in Python.
struct SampledSettings {
  double period = 0.0;  // T_s [s]
  int inner = 1;        // RK4 steps per period
  int per_out = 1;      // periods per output sample
  bool computation_delay = false;
  bool filter = false;  // v from the filtered backward difference of q_m
  double alpha = 0.0;   // its pole exp(-2 pi f_c T_s)
  double resolution = 0.0;  // encoder step [rad]; 0: none
  VectorXd effort;      // |tau| limits [N m] (nv), or empty: no clipping
  double blowup = 1e4;
  // the camera (coopreach/camera/feedback.py) of the controller's image springs
  int frames_every = 0;  // controller periods per frame; 0: no camera pipeline
  double latency = 0.0;  // exposure to arrival [s]
  bool predict = false;  // between frames: predict from the encoders (else hold)
};

// A camera frame: both end points' features, exposed at t, arriving at t + latency, with
// the encoders' reading at t (for the prediction).
struct Frame {
  double arrival = 0.0, t = 0.0;
  VectorXd s[2];
  VectorXd qm;
};

// The run's state between calls (the controller's memory, the plant's state, the audit).
struct SampledState {
  VectorXd q, v, held, pending, q_prev, v_est;
  bool has_prev = false;
  double dissipated = 0.0, injected = 0.0;  // integrals [J]
  long steps = 0;                           // controller calls
  long clipped_samples = 0;                 // calls with any joint clipped
  Eigen::VectorXi clipped;                  // calls clipped, per joint
  std::deque<Frame> frames;                 // exposed, not yet arrived
  Frame latest;                             // the newest arrived frame
  bool has_frame = false;
  long n_frames = 0;
  long invisible_at = -1;                   // the sample whose frame missed a point
};

// What SampledRun::advance returns: ok, diverged (the period of `sample` diverged) or
// invisible (the frame of `sample` missed an end point); a signal raises in Python.
struct SampledAdvance {
  Status status = Status::ok;
  long sample = -1;  // the sample k that stopped the call, or -1
};

class SampledRun {
 public:
  SampledRun(FastLoop* ctrl, FastLoop* plant, const SampledSettings& s, const VectorXd& q0,
             const VectorXd& v0);
  // Samples k in [k0, k1): read, compute, hold, write output row k / per_out when due, then
  // (k < n_samples) integrate over [k T_s, (k + 1) T_s). noise: (rows, nv) sigma * N(0, 1)
  // for sample k at row k - k0 (or empty); frame_noise: one row per frame exposed in
  // [k0, k1) (the left point's pixel noise, then the right's), or empty. Returns ok, or
  // diverged at the k whose period diverged, or invisible at the k whose frame missed a
  // point (state().invisible_at), or interrupted when `interrupted` (polled every 50 ms)
  // returned true (a signal: its Python exception is set).
  SampledAdvance advance(long k0, long k1, long n_samples, const RowMatrixXd& noise,
               Eigen::Ref<RowMatrixXd> Q, Eigen::Ref<RowMatrixXd> V,
               Eigen::Ref<RowMatrixXd> DE, Eigen::Ref<RowMatrixXd> Tau,
               const RowMatrixXd& frame_noise = RowMatrixXd(),
               const std::function<bool()>& interrupted = nullptr);
  const SampledState& state() const { return st_; }

 private:
  void step(double t, const VectorXd* noise);
  bool expose(double t, const VectorXd& q, const VectorXd* pixel_noise);
  void set_image(double t);
  void clear_image();
  void stage(double t, const VectorXd& q, const VectorXd& v, VectorXd& a, double& rd,
             double& re);
  FastLoop *ctrl_, *plant_;
  SampledSettings s_;
  SampledState st_;
  VectorXd qm_, vm_, tau_, tc_;
  VectorXd predicted_[2];
};
