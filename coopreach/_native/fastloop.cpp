// coopreach's compiled closed loop: the primitives of coopreach.terms on Pinocchio.
//
// The model is rebuilt from the Python-side pin.Model (joint types RX/RY/RZ, placements,
// inertias, armature, gravity, end-point frames), header-only, so the extension links to
// nothing but Python. It runs three primitives (coopreach/terms/primitives.py):
//     tau = c - A q - B v                 linear joint block (every linear term, summed)
//         - sum_s J_{i(s)}^T Kp_s (x_{i(s)} - x_d,s)   task springs on end frames
//         + g_i(q) for the arms flagged     gravity compensation
//     a   = ABA(q, v, tau)
// and the dissipation rate is v^T D v. It integrates with RK4 or
// semi-implicit Euler on the manifold (pinocchio::integrate), exactly like
// coopreach/integrators.py, and evaluates the adaptive right-hand side for scipy.
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/multibody.hpp>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace py = pybind11;
namespace pin = pinocchio;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct JointSpec {
  int parent;
  char axis;  // 'x', 'y' or 'z'
  Eigen::Matrix4d placement;
  double mass;
  Eigen::Vector3d lever;
  Eigen::Matrix3d inertia;
  std::string name;
};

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

// Step points (t, y = [q, v], dy = [v, a]) with linear or cubic Hermite interpolation
// (coopreach/history.py).
struct History {
  std::vector<double> t;
  std::vector<VectorXd> y, dy;
  VectorXd y0;
  size_t start = 0;
  int order = 3;
  double keep = 0.0;
  void reset(const VectorXd& y_init, int ord, double keep_s) {
    t.clear(); y.clear(); dy.clear(); start = 0; y0 = y_init; order = ord; keep = keep_s;
  }
  void record(double tk, const VectorXd& yk, const VectorXd& dyk) {
    if (!t.empty() && tk <= t.back()) {
      size_t n = std::lower_bound(t.begin() + start, t.end(), tk) - t.begin();
      t.resize(n); y.resize(n); dy.resize(n);
    }
    t.push_back(tk); y.push_back(yk); dy.push_back(dyk);
    const double cutoff = tk - keep;
    if (t.size() - start > 4 && t[start + 1] < cutoff) {
      size_t j = std::lower_bound(t.begin() + start, t.end(), cutoff) - t.begin();
      start = j > 0 ? j - 1 : 0;
      if (start > 4096 && start > t.size() / 2) {  // compact
        t.erase(t.begin(), t.begin() + start);
        y.erase(y.begin(), y.begin() + start);
        dy.erase(dy.begin(), dy.begin() + start);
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
    const double s2 = s * s, s3 = s2 * s;
    out = (2 * s3 - 3 * s2 + 1) * y[j] + (s3 - 2 * s2 + s) * h * dy[j] +
          (3 * s2 - 2 * s3) * y[j + 1] + (s3 - s2) * h * dy[j + 1];
  }
};

class FastLoop {
 public:
  FastLoop(const std::vector<JointSpec>& joints, const Eigen::Vector3d& gravity,
           const VectorXd& armature, const std::vector<int>& ee_parents,
           const std::vector<Eigen::Matrix4d>& ee_placements, const std::vector<int>& v_starts,
           const std::vector<int>& v_sizes, int k, const std::vector<int>& spring_arms,
           const std::vector<MatrixXd>& spring_Kp, const std::vector<VectorXd>& spring_xd,
           const MatrixXd& A, const MatrixXd& B, const VectorXd& c, const MatrixXd& D,
           const std::vector<int>& gravity_arms)
      : k_(k), spring_arms_(spring_arms), spring_Kp_(spring_Kp), spring_xd_(spring_xd),
        gravity_arms_(gravity_arms), A_(A), B_(B), c_(c), D_(D) {
    if (spring_Kp_.size() != spring_arms_.size() || spring_xd_.size() != spring_arms_.size())
      throw std::invalid_argument("one Kp and one x_d per task spring");
    for (const auto& j : joints) {
      pin::SE3 M(j.placement.topLeftCorner<3, 3>(), j.placement.topRightCorner<3, 1>());
      pin::JointIndex id;
      if (j.axis == 'x')
        id = model_.addJoint(j.parent, pin::JointModelRX(), M, j.name);
      else if (j.axis == 'y')
        id = model_.addJoint(j.parent, pin::JointModelRY(), M, j.name);
      else
        id = model_.addJoint(j.parent, pin::JointModelRZ(), M, j.name);
      model_.appendBodyToJoint(id, pin::Inertia(j.mass, j.lever, j.inertia), pin::SE3::Identity());
    }
    if (armature.size() != model_.nv) throw std::invalid_argument("armature size");
    model_.armature = armature;
    model_.gravity.linear(gravity);
    for (size_t i = 0; i < ee_parents.size(); ++i) {
      pin::SE3 M(ee_placements[i].topLeftCorner<3, 3>(), ee_placements[i].topRightCorner<3, 1>());
      frames_.push_back(model_.addFrame(
          pin::Frame("ee" + std::to_string(i), ee_parents[i], M, pin::OP_FRAME)));
    }
    v_starts_ = v_starts;
    v_sizes_ = v_sizes;
    data_ = pin::Data(model_);
    J_ = pin::Data::Matrix6x::Zero(6, model_.nv);
    tau_ = VectorXd::Zero(model_.nv);
    nv_ = model_.nv;
    dx_ = VectorXd::Zero(k_);
    f_ = VectorXd::Zero(k_);
    Dv_ = VectorXd::Zero(model_.nv);
  }

  int nv() const { return nv_; }
  bool delayed() const { return !blocks_.empty(); }

  void add_delayed(int receiver, int source, int signal, const MatrixXd& G, double T0,
                   const VectorXd& a, const VectorXd& w, const VectorXd& phi, bool modulate,
                   const MatrixXd& H) {
    DelayedBlock b;
    b.receiver = receiver; b.source = source; b.signal = signal; b.G = G; b.H = H;
    b.profile.T0 = T0; b.profile.a = a; b.profile.w = w; b.profile.phi = phi;
    b.modulate = modulate; b.dissipates = H.size() > 0;
    b.zhat = VectorXd::Zero(G.cols());
    if (G.rows() != v_sizes_[receiver] || G.cols() != v_sizes_[source])
      throw std::invalid_argument("delayed block gain shape");
    blocks_.push_back(b);
  }

  void start_history(const VectorXd& q0, const VectorXd& v0, int order) {
    VectorXd y(2 * nv_);
    y << q0, v0;
    double keep = 0.0;
    for (const auto& b : blocks_)
      keep = std::max(keep, b.profile.T0 + b.profile.a.cwiseAbs().sum());
    history_.reset(y, order, 1.5 * keep + 1e-3);
    past_ = VectorXd::Zero(2 * nv_);
  }

  void record(double t, const VectorXd& q, const VectorXd& v, const VectorXd& a) {
    VectorXd y(2 * nv_), dy(2 * nv_);
    y << q, v;
    dy << v, a;
    history_.record(t, y, dy);
  }

  // a = ABA(q, v, tau(t, q, v)); also leaves tau_ set.
  const VectorXd& acceleration(const VectorXd& q, const VectorXd& v) {
    torques(q, v);
    return pin::aba(model_, data_, q, v, tau_);
  }

  const VectorXd& acceleration_at(double t, const VectorXd& q, const VectorXd& v) {
    t_ = t;
    return acceleration(q, v);
  }

  const VectorXd& torques_at(double t, const VectorXd& q, const VectorXd& v) {
    t_ = t;
    return torques(q, v);
  }

  const VectorXd& torques(const VectorXd& q, const VectorXd& v) {
    tau_.noalias() = c_;
    tau_.noalias() -= A_ * q;
    tau_.noalias() -= B_ * v;
    if (!spring_arms_.empty()) {
      pin::computeJointJacobians(model_, data_, q);
      for (size_t s = 0; s < spring_arms_.size(); ++s) {
        const int i = spring_arms_[s];
        const pin::SE3& oMf = pin::updateFramePlacement(model_, data_, frames_[i]);
        J_.setZero();
        pin::getFrameJacobian(model_, data_, frames_[i], pin::LOCAL_WORLD_ALIGNED, J_);
        dx_ = oMf.translation().head(k_) - spring_xd_[s];
        f_.noalias() = spring_Kp_[s] * dx_;
        tau_.segment(v_starts_[i], v_sizes_[i]).noalias() -=
            J_.topRows(k_).middleCols(v_starts_[i], v_sizes_[i]).transpose() * f_;
      }
    }
    if (gravity_arms_[0] || gravity_arms_[1]) {
      const VectorXd& g = pin::computeGeneralizedGravity(model_, data_, q);
      for (size_t i = 0; i < v_starts_.size(); ++i)
        if (gravity_arms_[i]) tau_.segment(v_starts_[i], v_sizes_[i]) += g.segment(v_starts_[i], v_sizes_[i]);
    }
    for (auto& b : blocks_) {
      const int src = b.source, n = v_sizes_[src];
      const double T = b.profile.T(t_);
      if (T == 0.0 && b.profile.a.size() == 0) {
        b.zhat = (b.signal == 0 ? q : v).segment(v_starts_[src], n);
      } else {
        history_.at(t_ - T, past_);
        b.zhat = past_.segment(b.signal * nv_ + v_starts_[src], n);
      }
      if (b.modulate) b.zhat *= std::sqrt(1.0 - b.profile.Tdot(t_));
      tau_.segment(v_starts_[b.receiver], v_sizes_[b.receiver]).noalias() += b.G * b.zhat;
    }
    return tau_;
  }

  // The dissipation rate at v, with the delayed blocks' received signals of the last
  // torque evaluation (the integrators call it right after acceleration at the same state).
  double rate(const VectorXd& v) {
    Dv_.noalias() = D_ * v;
    double r = v.dot(Dv_);
    for (const auto& b : blocks_)
      if (b.dissipates)
        r += -v.segment(v_starts_[b.receiver], v_sizes_[b.receiver]).dot(b.G * b.zhat) +
             0.5 * b.zhat.dot(b.H * b.zhat);
    return r;
  }

  // Fixed-step run: returns the number of samples filled (stops at a non-finite state).
  int run_fixed(const VectorXd& q0, const VectorXd& v0, double dt, int every, int n_out,
                double last_dt, int last_steps, bool rk4, double blowup, RowMatrixXd& Q,
                RowMatrixXd& V, VectorXd& Dint, double t0 = 0.0, RowMatrixXd* Tau = nullptr) {
    VectorXd q = q0, v = v0, q2(nv_), q3(nv_), q4(nv_), v2(nv_), v3(nv_), v4(nv_), a1(nv_),
        a2(nv_), a3(nv_), a4(nv_), tmp(nv_), dq(nv_);
    double d = 0.0, t = t0;
    const bool rec = delayed();
    Q.row(0) = q;
    V.row(0) = v;
    Dint(0) = 0.0;
    if (Tau) Tau->row(0) = torques_at(t, q, v).transpose();
    for (int i = 1; i < n_out; ++i) {
      const int steps = (i < n_out - 1) ? every : last_steps;
      const double h = (i < n_out - 1) ? dt : last_dt;
      for (int s = 0; s < steps; ++s) {
        if (rk4) {
          const double h2 = 0.5 * h;
          a1 = acceleration_at(t, q, v);
          const double r1 = rate(v);
          if (rec) record(t, q, v, a1);
          dq = h2 * v;
          pin::integrate(model_, q, dq, q2);
          v2 = v + h2 * a1;
          a2 = acceleration_at(t + h2, q2, v2);
          const double r2 = rate(v2);
          dq = h2 * v2;
          pin::integrate(model_, q, dq, q3);
          v3 = v + h2 * a2;
          a3 = acceleration_at(t + h2, q3, v3);
          const double r3 = rate(v3);
          dq = h * v3;
          pin::integrate(model_, q, dq, q4);
          v4 = v + h * a3;
          a4 = acceleration_at(t + h, q4, v4);
          const double r4 = rate(v4);
          const double w = h / 6.0;
          dq = w * (v + 2.0 * v2 + 2.0 * v3 + v4);
          pin::integrate(model_, q, dq, tmp);
          v = v + w * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
          q = tmp;
          d = d + w * (r1 + 2.0 * r2 + 2.0 * r3 + r4);
        } else {
          a1 = acceleration_at(t, q, v);
          if (rec) record(t, q, v, a1);
          v += h * a1;
          dq = h * v;
          pin::integrate(model_, q, dq, tmp);
          q = tmp;
          torques_at(t, q, v);  // the rate reads the received signals at (t, q, v+)
          d = d + h * rate(v);
        }
        t += h;
      }
      if (!q.allFinite() || !v.allFinite() || q.cwiseAbs().maxCoeff() >= blowup ||
          v.cwiseAbs().maxCoeff() >= blowup)
        return i;
      Q.row(i) = q;
      V.row(i) = v;
      Dint(i) = d;
      if (Tau) Tau->row(i) = torques_at(t, q, v).transpose();
    }
    return n_out;
  }

  // scipy right-hand side of y = [q, v, D].
  VectorXd rhs(double t, const VectorXd& y) {
    VectorXd dy(2 * nv_ + 1);
    const VectorXd q = y.head(nv_), v = y.segment(nv_, nv_);
    dy.head(nv_) = v;
    dy.segment(nv_, nv_) = acceleration_at(t, q, v);
    dy(2 * nv_) = rate(v);
    return dy;
  }

  // Per sample: end points (N, 2k), torques (N, nv), each arm's kinetic energy (N, 2) (its
  // block of M, not M itself) and gravity potential (N, 2).
  py::tuple diagnostics(const RowMatrixXd& Q, const RowMatrixXd& V) {
    const int N = static_cast<int>(Q.rows());
    RowMatrixXd X(N, 2 * k_), T(N, nv_), K(N, 2), P = RowMatrixXd::Zero(N, 2);
    for (int j = 0; j < N; ++j) {
      const VectorXd q = Q.row(j).transpose(), v = V.row(j).transpose();
      T.row(j) = torques(q, v).transpose();
      pin::forwardKinematics(model_, data_, q);
      for (size_t i = 0; i < frames_.size(); ++i)
        X.row(j).segment(i * k_, k_) =
            pin::updateFramePlacement(model_, data_, frames_[i]).translation().head(k_).transpose();
      // gravity potential of each arm's bodies: P_i = -sum m g . c (DualArm.gravity_potentials)
      for (int jj = 1; jj < model_.njoints; ++jj) {
        const int idx = model_.joints[jj].idx_v();
        for (size_t i = 0; i < v_starts_.size(); ++i)
          if (idx >= v_starts_[i] && idx < v_starts_[i] + v_sizes_[i]) {
            const pin::Inertia& I = model_.inertias[jj];
            P(j, i) -= I.mass() * model_.gravity.linear().dot(data_.oMi[jj].act(I.lever()));
          }
      }
      pin::crba(model_, data_, q);
      data_.M.triangularView<Eigen::StrictlyLower>() =
          data_.M.transpose().triangularView<Eigen::StrictlyLower>();
      for (size_t i = 0; i < frames_.size(); ++i) {
        const auto vi = v.segment(v_starts_[i], v_sizes_[i]);
        K(j, i) = 0.5 * vi.dot(data_.M.block(v_starts_[i], v_starts_[i], v_sizes_[i],
                                              v_sizes_[i]) * vi);
      }
    }
    return py::make_tuple(X, T, K, P);
  }

 private:
  pin::Model model_;
  pin::Data data_;
  int k_, nv_ = 0;
  std::vector<int> spring_arms_;
  std::vector<MatrixXd> spring_Kp_;
  std::vector<VectorXd> spring_xd_;
  std::vector<int> gravity_arms_;
  std::vector<pin::FrameIndex> frames_;
  std::vector<int> v_starts_, v_sizes_;
  MatrixXd A_, B_;
  VectorXd c_;
  MatrixXd D_;
  pin::Data::Matrix6x J_;
  VectorXd tau_, dx_, f_, Dv_;
  double t_ = 0.0;
  std::vector<DelayedBlock> blocks_;
  History history_;
  VectorXd past_;
};

// Run many loops in parallel threads (each owns its model and data).
std::vector<py::tuple> run_many(std::vector<FastLoop*> loops, const std::vector<VectorXd>& q0s,
                                const std::vector<VectorXd>& v0s, double dt, int every,
                                int n_out, double last_dt, int last_steps, bool rk4,
                                double blowup, int threads) {
  const size_t n = loops.size();
  std::vector<RowMatrixXd> Qs(n), Vs(n);
  std::vector<VectorXd> Ds(n);
  std::vector<int> filled(n, 0);
  for (size_t i = 0; i < n; ++i) {
    Qs[i] = RowMatrixXd::Constant(n_out, loops[i]->nv(), NAN);
    Vs[i] = RowMatrixXd::Constant(n_out, loops[i]->nv(), NAN);
    Ds[i] = VectorXd::Zero(n_out);
  }
  {
    py::gil_scoped_release release;
    auto work = [&](size_t start, size_t stride) {
      for (size_t i = start; i < n; i += stride)
        filled[i] = loops[i]->run_fixed(q0s[i], v0s[i], dt, every, n_out, last_dt, last_steps,
                                        rk4, blowup, Qs[i], Vs[i], Ds[i]);
    };
    const size_t T = std::max(1, threads);
    std::vector<std::thread> pool;
    for (size_t t = 1; t < T; ++t) pool.emplace_back(work, t, T);
    work(0, T);
    for (auto& th : pool) th.join();
  }
  std::vector<py::tuple> out;
  for (size_t i = 0; i < n; ++i) out.push_back(py::make_tuple(filled[i], Qs[i], Vs[i], Ds[i]));
  return out;
}

PYBIND11_MODULE(_fastloop, m) {
  m.doc() = "coopreach's compiled closed loop (Pinocchio, header-only).";
  py::class_<JointSpec>(m, "JointSpec")
      .def(py::init([](int parent, const std::string& axis, const Eigen::Matrix4d& placement,
                       double mass, const Eigen::Vector3d& lever, const Eigen::Matrix3d& inertia,
                       const std::string& name) {
        return JointSpec{parent, axis.at(0), placement, mass, lever, inertia, name};
      }));
  py::class_<FastLoop>(m, "FastLoop")
      .def(py::init<const std::vector<JointSpec>&, const Eigen::Vector3d&, const VectorXd&,
                    const std::vector<int>&, const std::vector<Eigen::Matrix4d>&,
                    const std::vector<int>&, const std::vector<int>&, int,
                    const std::vector<int>&, const std::vector<MatrixXd>&,
                    const std::vector<VectorXd>&, const MatrixXd&, const MatrixXd&,
                    const VectorXd&, const MatrixXd&, const std::vector<int>&>())
      .def("acceleration", [](FastLoop& s, const VectorXd& q, const VectorXd& v) {
        return VectorXd(s.acceleration(q, v));
      })
      .def("torques", [](FastLoop& s, const VectorXd& q, const VectorXd& v) {
        return VectorXd(s.torques(q, v));
      })
      .def("rate", &FastLoop::rate)
      .def("rhs", [](FastLoop& s, double t, const VectorXd& y) { return s.rhs(t, y); })
      .def("add_delayed", &FastLoop::add_delayed)
      .def("start_history", &FastLoop::start_history)
      .def("record", &FastLoop::record)
      .def("torques_at", [](FastLoop& s, double t, const VectorXd& q, const VectorXd& v) {
        return VectorXd(s.torques_at(t, q, v));
      })
      .def("run_fixed_at", [](FastLoop& s, double t0, const VectorXd& q0, const VectorXd& v0,
                              double dt, int every, int n_out, double last_dt, int last_steps,
                              bool rk4, double blowup) {
        RowMatrixXd Q = RowMatrixXd::Constant(n_out, s.nv(), NAN), V = Q, T = Q;
        VectorXd D = VectorXd::Zero(n_out);
        int filled;
        {
          py::gil_scoped_release release;
          filled = s.run_fixed(q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup, Q, V,
                               D, t0, &T);
        }
        return py::make_tuple(filled, Q, V, D, T);
      })
      .def("diagnostics", &FastLoop::diagnostics)
      .def("run_fixed", [](FastLoop& s, const VectorXd& q0, const VectorXd& v0, double dt,
                           int every, int n_out, double last_dt, int last_steps, bool rk4,
                           double blowup) {
        RowMatrixXd Q = RowMatrixXd::Constant(n_out, s.nv(), NAN), V = Q;
        VectorXd D = VectorXd::Zero(n_out);
        int filled;
        {
          py::gil_scoped_release release;
          filled = s.run_fixed(q0, v0, dt, every, n_out, last_dt, last_steps, rk4, blowup, Q, V, D);
        }
        return py::make_tuple(filled, Q, V, D);
      });
  m.def("run_many", &run_many);
}
