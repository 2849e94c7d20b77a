// The compiled closed chain (carry.hpp): the chain's Pinocchio model with the object's joint,
// its two rigid constraints, the carrying controller's torques, simulate_carry's RK4 loop and
// what it records at the samples. It repeats coopreach/carry/chain.py (model, constraints,
// Baumgarte gains, proximal settings), coopreach/carry/control.py (the terms' forces) and
// coopreach/carry/simulate.py and lie_rk4.py (the Lie-group RK4 stages, q moved with
// pinocchio::integrate and pinocchio::dDifference) call by call.
//
// Its joint collection is the engine's revolute x/y/z (pin_model.hpp) plus the object's
// joints, planar and free flyer (and the mimic joint Pinocchio's Model refers to): six
// types instead of the default collection's 25, so the constraint dynamics builds quickly.
// Pinocchio 4.1 marks RigidConstraintModel and constraintDynamics "the API will change"
// (PINOCCHIO_UNSUPPORTED_MESSAGE, a deprecation attribute); coopreach/carry/chain.py calls the
// same API from Python. The pragma keeps the build log readable.
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>
#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <stdexcept>
#include <string>

#include "carry.hpp"

namespace pin = pinocchio;

namespace {

template<typename _Scalar, int _Options>
struct CarryCollectionTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pin::JointModelPlanarTpl<Scalar, Options> JointModelPlanar;
  typedef pin::JointModelFreeFlyerTpl<Scalar, Options> JointModelFreeFlyer;
  typedef pin::JointModelMimicTpl<Scalar, Options, CarryCollectionTpl> JointModelMimic;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pin::JointDataPlanarTpl<Scalar, Options> JointDataPlanar;
  typedef pin::JointDataFreeFlyerTpl<Scalar, Options> JointDataFreeFlyer;
  typedef pin::JointDataMimicTpl<Scalar, Options, CarryCollectionTpl> JointDataMimic;
  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ, JointModelPlanar,
                         JointModelFreeFlyer, boost::recursive_wrapper<JointModelMimic>>
      JointModelVariant;
  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ, JointDataPlanar,
                         JointDataFreeFlyer, boost::recursive_wrapper<JointDataMimic>>
      JointDataVariant;
};

using Model = pin::ModelTpl<double, 0, CarryCollectionTpl>;
using Data = pin::DataTpl<double, 0, CarryCollectionTpl>;
using Constraint = pin::RigidConstraintModelTpl<double, 0>;
using ConstraintData = pin::RigidConstraintDataTpl<double, 0>;

pin::SE3 se3(const Eigen::Matrix4d& M) {
  return pin::SE3(M.topLeftCorner<3, 3>(), M.topRightCorner<3, 1>());
}

// Work arrays of lie_rk4_step for a model of (nq, nv).
struct LieRk4Work {
  VectorXd q2, q3, q4, qn, v2, v3, v4, a1, a2, a3, a4, k2, k3, k4, dq;
  Data::MatrixXs Jlog;  // dDifference(q_n, q_stage, ARG1) (nv, nv); only its joint blocks set
  LieRk4Work(int nq, int nv)
      : q2(nq), q3(nq), q4(nq), qn(nq), v2(nv), v3(nv), v4(nv), a1(nv), a2(nv), a3(nv),
        a4(nv), k2(nv), k3(nv), k4(nv), dq(nv), Jlog(Data::MatrixXs::Zero(nv, nv)) {}
};

// coopreach/carry/lie_rk4.py's lie_rk4_step (RKMK4 with the exact dexp^-1), stage by stage:
// classical RK4 on the local coordinates xi of q around q_n (q = q_n + xi), whose rate is
// J_log(q_n, q) v, then q_{n+1} = q_n + xi_{n+1}. accel(q, v, a) sets a and returns the
// dissipation rate at that stage.
template <typename Accel>
void lie_rk4_step(const Model& model, Accel&& accel, VectorXd& q, VectorXd& v, double& D,
                  double dt, LieRk4Work& w) {
  const double h2 = 0.5 * dt, s = dt / 6.0;
  auto local_rate = [&](const VectorXd& qs, const VectorXd& vs, VectorXd& k) {
    pin::dDifference(model, q, qs, w.Jlog, pin::ARG1);
    k.noalias() = w.Jlog * vs;
  };
  const double r1 = accel(q, v, w.a1);
  w.dq = h2 * v;
  pin::integrate(model, q, w.dq, w.q2);
  w.v2 = v + h2 * w.a1;
  const double r2 = accel(w.q2, w.v2, w.a2);
  local_rate(w.q2, w.v2, w.k2);
  w.dq = h2 * w.k2;
  pin::integrate(model, q, w.dq, w.q3);
  w.v3 = v + h2 * w.a2;
  const double r3 = accel(w.q3, w.v3, w.a3);
  local_rate(w.q3, w.v3, w.k3);
  w.dq = dt * w.k3;
  pin::integrate(model, q, w.dq, w.q4);
  w.v4 = v + dt * w.a3;
  const double r4 = accel(w.q4, w.v4, w.a4);
  local_rate(w.q4, w.v4, w.k4);
  w.dq = s * (v + 2.0 * w.k2 + 2.0 * w.k3 + w.k4);
  pin::integrate(model, q, w.dq, w.qn);
  v = v + s * (w.a1 + 2.0 * w.a2 + 2.0 * w.a3 + w.a4);
  q = w.qn;
  D = D + s * (r1 + 2.0 * r2 + 2.0 * r3 + r4);
}

}  // namespace

struct CarryPin {
  Model model;
  Data data;
  pin::JointIndex object_joint = 0;
  pin::FrameIndex hands[2] = {0, 0};
  std::vector<Constraint, Eigen::aligned_allocator<Constraint>> constraints;
  std::vector<ConstraintData, Eigen::aligned_allocator<ConstraintData>> datas;
  pin::ProximalSettingsTpl<double> prox;
  Data::Matrix6x J;   // one hand's frame Jacobian (LOCAL_WORLD_ALIGNED)
  Data::Matrix6x Jo;  // the same, for the orientation springs
  Data::MatrixXs Jc;  // the constraints' Jacobian (2 d, nv)
};

namespace {

[[noreturn]] void bad_chain(const std::string& field, const std::string& received,
                            const std::string& expected) {
  throw std::invalid_argument("ChainSpec." + field + ": received " + received +
                              ", expected " + expected + " (set spec." + field + ")");
}

}  // namespace

// The fields of the spec that the constructor does not check against the model it builds:
// named when missing (left at the default) or out of range.
void check_chain_spec(const ChainSpec& s) {
  if (s.arms.empty()) bad_chain("arms", "no joints", "one JointSpec per arm joint");
  if (s.object_joint != "planar" && s.object_joint != "free_flyer")
    bad_chain("object_joint", "'" + s.object_joint + "'", "'planar' or 'free_flyer'");
  if (!s.object_placement.allFinite() || !std::isfinite(s.object_mass) ||
      !s.object_lever.allFinite() || !s.object_inertia.allFinite())
    bad_chain("object_placement, object_mass, object_lever, object_inertia",
              "a non-finite (or no) value",
              "the object joint's placement (4, 4), the object's mass [kg], centre (3,) [m] "
              "and inertia (3, 3) [kg m^2]");
  if (!s.gravity.allFinite()) bad_chain("gravity", "a non-finite (or no) value", "(3,) [m/s^2]");
  const auto two = [](size_t n, const char* field) {
    if (n != 2) bad_chain(field, std::to_string(n) + " entries", "2 (one per arm)");
  };
  two(s.hand_parents.size(), "hand_parents");
  two(s.hand_placements.size(), "hand_placements");
  two(s.grasp_placements.size(), "grasp_placements");
  two(s.arm_roots.size(), "arm_roots");
  two(s.v_starts.size(), "v_starts");
  two(s.v_sizes.size(), "v_sizes");
  if (s.task_dim < 1 || s.task_dim > 3)
    bad_chain("task_dim", std::to_string(s.task_dim), "the task dimension, 1 to 3");
  if (!std::isfinite(s.baumgarte_Kp) || !std::isfinite(s.baumgarte_Kd))
    bad_chain("baumgarte_Kp, baumgarte_Kd", "a non-finite (or no) value",
              "the constraints' Baumgarte gains");
  if (!(s.max_iter >= 1) || !(s.mu >= 0) || !(s.accuracy >= 0))
    bad_chain("accuracy, mu, max_iter",
              std::to_string(s.accuracy) + ", " + std::to_string(s.mu) + ", " +
                  std::to_string(s.max_iter),
              "the proximal settings: accuracy >= 0, mu >= 0, max_iter >= 1");
}

CarryChain::CarryChain(const ChainSpec& spec)
    : pin_(new CarryPin), planar_(spec.object_joint == "planar"), v_starts_(spec.v_starts),
      v_sizes_(spec.v_sizes), arm_roots_(spec.arm_roots), k_(spec.task_dim),
      cdim_(planar_ ? 3 : 6) {
  check_chain_spec(spec);
  const std::vector<JointSpec>& arms = spec.arms;
  const bool planar = planar_;
  const Eigen::Matrix4d& object_placement = spec.object_placement;
  const double object_mass = spec.object_mass;
  const Eigen::Vector3d& object_lever = spec.object_lever;
  const Eigen::Matrix3d& object_inertia = spec.object_inertia;
  const Eigen::Vector3d& gravity = spec.gravity;
  const VectorXd& armature = spec.armature;
  const std::vector<int>& hand_parents = spec.hand_parents;
  const std::vector<Eigen::Matrix4d>& hand_placements = spec.hand_placements;
  const std::vector<Eigen::Matrix4d>& grasp_placements = spec.grasp_placements;
  const std::vector<int>& arm_roots = spec.arm_roots;
  const std::vector<int>& v_starts = spec.v_starts;
  const std::vector<int>& v_sizes = spec.v_sizes;
  const double baumgarte_Kp = spec.baumgarte_Kp, baumgarte_Kd = spec.baumgarte_Kd;
  const double accuracy = spec.accuracy, mu = spec.mu;
  const int max_iter = spec.max_iter;
  Model& model = pin_->model;
  for (const auto& j : arms) {
    if (j.parent < 0 || j.parent >= static_cast<int>(model.njoints))
      bad_chain("arms[" + std::to_string(model.njoints - 1) + "].parent",
                std::to_string(j.parent) + " (joint " + j.name + ")",
                "a joint before it, 0 (the world) to " + std::to_string(model.njoints - 1));
    pin::JointIndex id;
    if (j.axis == 'x')
      id = model.addJoint(j.parent, pin::JointModelRX(), se3(j.placement), j.name);
    else if (j.axis == 'y')
      id = model.addJoint(j.parent, pin::JointModelRY(), se3(j.placement), j.name);
    else if (j.axis == 'z')
      id = model.addJoint(j.parent, pin::JointModelRZ(), se3(j.placement), j.name);
    else
      bad_chain("arms[" + std::to_string(model.njoints - 1) + "].axis",
                std::string("'") + j.axis + "'", "'x', 'y' or 'z'");
    model.appendBodyToJoint(id, pin::Inertia(j.mass, j.lever, j.inertia), pin::SE3::Identity());
  }
  nq_arms_ = model.nq;
  nv_arms_ = model.nv;
  for (int i = 0; i < 2; ++i)
    if (v_starts[i] < 0 || v_sizes[i] < 1 || v_starts[i] + v_sizes[i] > nv_arms_ ||
        arm_roots[i] < 1 || arm_roots[i] >= static_cast<int>(model.njoints) ||
        hand_parents[i] < 1 || hand_parents[i] >= static_cast<int>(model.njoints))
      bad_chain("v_starts, v_sizes, arm_roots, hand_parents",
                "arm " + std::to_string(i) + ": slice " + std::to_string(v_starts[i]) + " + " +
                    std::to_string(v_sizes[i]) + ", root " + std::to_string(arm_roots[i]) +
                    ", hand joint " + std::to_string(hand_parents[i]),
                "a slice within the arms' nv = " + std::to_string(nv_arms_) +
                    " velocities and joints 1 to " + std::to_string(model.njoints - 1));
  const pin::SE3 Mo = se3(object_placement);
  if (planar)
    pin_->object_joint = model.addJoint(0, pin::JointModelPlanar(), Mo, "object");
  else
    pin_->object_joint = model.addJoint(0, pin::JointModelFreeFlyer(), Mo, "object");
  model.appendBodyToJoint(pin_->object_joint,
                          pin::Inertia(object_mass, object_lever, object_inertia),
                          pin::SE3::Identity());
  if (armature.size() != model.nv)
    bad_chain("armature", std::to_string(armature.size()) + " entries",
              "(nv,) = (" + std::to_string(model.nv) + ",), the arms' and the object's [kg m^2]");
  model.armature = armature;
  model.gravity.linear(gravity);
  for (int i = 0; i < 2; ++i)
    pin_->hands[i] = model.addFrame(pin::Frame("hand" + std::to_string(i), hand_parents[i],
                                               se3(hand_placements[i]), pin::OP_FRAME));
  nq_ = model.nq;
  nv_ = model.nv;
  pin_->data = Data(model);
  // chain.py: a pin (3D, LOCAL_WORLD_ALIGNED) or a weld (6D, LOCAL) per hand
  const auto kind = planar ? pin::CONTACT_3D : pin::CONTACT_6D;
  const auto ref = planar ? pin::LOCAL_WORLD_ALIGNED : pin::LOCAL;
  for (int i = 0; i < 2; ++i) {
    const pin::Frame& f = model.frames[pin_->hands[i]];
    Constraint cm(kind, model, f.parentJoint, f.placement, pin_->object_joint,
                  se3(grasp_placements[i]), ref);
    cm.name = i == 0 ? "grasp_left" : "grasp_right";
    cm.setBaumgarteCorrectorParameters(
        pin::BaumgarteCorrectorParametersTpl<double>(baumgarte_Kp, baumgarte_Kd));
    pin_->constraints.push_back(cm);
  }
  for (const auto& cm : pin_->constraints) pin_->datas.push_back(cm.createData());
  pin::initConstraintDynamics(model, pin_->data, pin_->constraints, pin_->datas);
  pin_->prox = pin::ProximalSettingsTpl<double>(accuracy, mu, max_iter);
  pin_->J = Data::Matrix6x::Zero(6, nv_);
  pin_->Jo = Data::Matrix6x::Zero(6, nv_);
  pin_->Jc = Data::MatrixXs::Zero(2 * cdim_, nv_);
  A_ = B_ = Dlin_ = MatrixXd::Zero(nv_arms_, nv_arms_);
  c_ = VectorXd::Zero(nv_arms_);
  Kh_ = Dh_ = MatrixXd::Zero(2 * k_, 2 * k_);
  ch_ = VectorXd::Zero(2 * k_);
  tau_arms_ = VectorXd::Zero(nv_arms_);
  tau_ = VectorXd::Zero(nv_);
  a_ = VectorXd::Zero(nv_);
  lam_ = VectorXd::Zero(2 * cdim_);
  x_ = xdot_ = f_ = VectorXd::Zero(2 * k_);
  Dv_ = VectorXd::Zero(nv_arms_);
}

CarryChain::~CarryChain() = default;

void CarryChain::set_linear(const MatrixXd& A, const MatrixXd& B, const VectorXd& c,
                            const MatrixXd& D) {
  const int n = nv_arms_;
  if (A.rows() != n || A.cols() != n || B.rows() != n || B.cols() != n || c.size() != n ||
      D.rows() != n || D.cols() != n)
    throw std::invalid_argument("closed chain: the linear block is (nv_arms, nv_arms)");
  A_ = A; B_ = B; c_ = c; Dlin_ = D;
}

void CarryChain::add_spring(int side, const MatrixXd& Kp, const VectorXd& x_d, double r0) {
  if (side < 0 || side > 1 || Kp.rows() != k_ || Kp.cols() != k_ || x_d.size() != k_)
    throw std::invalid_argument("closed chain: a task spring is (side, Kp (k, k), x_d (k))");
  spring_arms_.push_back(side); spring_Kp_.push_back(Kp); spring_xd_.push_back(x_d);
  spring_r0_.push_back(r0);
}

void CarryChain::set_gravity(int side) {
  if (side < 0 || side > 1) throw std::invalid_argument("closed chain: side 0 or 1");
  gravity_[side] = true;
}

void CarryChain::set_hands(const MatrixXd& K, const MatrixXd& D, const VectorXd& c) {
  const int n = 2 * k_;
  if (K.rows() != n || K.cols() != n || D.rows() != n || D.cols() != n || c.size() != n)
    throw std::invalid_argument("closed chain: the hand block is (2k, 2k), (2k, 2k), (2k)");
  Kh_ = K; Dh_ = D; ch_ = c; hands_ = true;
}

void CarryChain::set_squeeze(double force) { squeeze_ = force; }

void CarryChain::add_orientation(int side, double Ko, double Do, const Eigen::Matrix3d& R_d) {
  if (side < 0 || side > 1) throw std::invalid_argument("closed chain: side 0 or 1");
  or_side_.push_back(side); or_Ko_.push_back(Ko); or_Do_.push_back(Do); or_Rd_.push_back(R_d);
}

// control.py and terms/: tau = c - A q - B v + sum of J_i^T f_i (hand forces) + J_w^T mu
// (orientation springs) - J_i^T Kp (x_i - x_d) (task springs) + g_i (gravity blocks)
const VectorXd& CarryChain::torques(const VectorXd& q, const VectorXd& v) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  const auto qa = q.head(nq_arms_);
  const auto va = v.head(nv_arms_);
  tau_arms_.noalias() = c_;
  tau_arms_.noalias() -= A_ * qa;
  tau_arms_.noalias() -= B_ * va;
  Dv_.noalias() = Dlin_ * va;
  rate_ = va.dot(Dv_);
  pin::computeJointJacobians(model, data, q);
  Eigen::Matrix<double, 3, Eigen::Dynamic> Jt[2];
  for (int i = 0; i < 2; ++i) {
    const pin::SE3& oMf = pin::updateFramePlacement(model, data, pin_->hands[i]);
    pin_->J.setZero();
    pin::getFrameJacobian(model, data, pin_->hands[i], pin::LOCAL_WORLD_ALIGNED, pin_->J);
    Jt[i] = pin_->J.topRows<3>().middleCols(v_starts_[i], v_sizes_[i]);
    x_.segment(i * k_, k_) = oMf.translation().head(k_);
    xdot_.segment(i * k_, k_).noalias() =
        Jt[i].topRows(k_) * va.segment(v_starts_[i], v_sizes_[i]);
  }
  f_.setZero();
  if (hands_) {
    f_.noalias() = ch_;
    f_.noalias() -= Kh_ * x_;
    f_.noalias() -= Dh_ * xdot_;
    rate_ += xdot_.dot(Dh_ * xdot_);
  }
  if (squeeze_ != 0.0) {
    const VectorXd r = x_.segment(k_, k_) - x_.head(k_);
    const VectorXd u = r / std::max(r.norm(), 1e-9);  // control.py SQUEEZE_MIN_DISTANCE
    f_.head(k_) += squeeze_ * u;
    f_.segment(k_, k_) -= squeeze_ * u;
  }
  for (size_t s = 0; s < spring_arms_.size(); ++s) {
    const int i = spring_arms_[s];
    const VectorXd dx = x_.segment(i * k_, k_) - spring_xd_[s];
    VectorXd fs = spring_Kp_[s] * dx;
    if (std::isfinite(spring_r0_[s])) {
      const double r = std::sqrt(std::max(dx.dot(fs), 0.0));
      if (r > spring_r0_[s]) fs *= spring_r0_[s] / r;
    }
    f_.segment(i * k_, k_) -= fs;
  }
  for (int i = 0; i < 2; ++i)
    tau_arms_.segment(v_starts_[i], v_sizes_[i]).noalias() +=
        Jt[i].topRows(k_).transpose() * f_.segment(i * k_, k_);
  for (size_t o = 0; o < or_side_.size(); ++o) {
    const int i = or_side_[o];
    const pin::SE3& oMf = data.oMf[pin_->hands[i]];
    pin_->Jo.setZero();
    pin::getFrameJacobian(model, data, pin_->hands[i], pin::LOCAL_WORLD_ALIGNED, pin_->Jo);
    const auto Jw = pin_->Jo.bottomRows<3>().middleCols(v_starts_[i], v_sizes_[i]);
    const Eigen::Vector3d phi = pin::log3(Eigen::Matrix3d(oMf.rotation() * or_Rd_[o].transpose()));
    const Eigen::Vector3d w = Jw * va.segment(v_starts_[i], v_sizes_[i]);
    tau_arms_.segment(v_starts_[i], v_sizes_[i]).noalias() -=
        Jw.transpose() * (or_Ko_[o] * phi + or_Do_[o] * w);
    rate_ += or_Do_[o] * w.dot(w);
  }
  if (gravity_[0] || gravity_[1]) {
    const VectorXd& g = pin::computeGeneralizedGravity(model, data, q);
    for (int i = 0; i < 2; ++i)
      if (gravity_[i]) tau_arms_.segment(v_starts_[i], v_sizes_[i]) += g.segment(v_starts_[i], v_sizes_[i]);
  }
  return tau_arms_;
}

const VectorXd& CarryChain::acceleration(const VectorXd& q, const VectorXd& v) {
  if (q.size() != nq_ || v.size() != nv_)
    throw std::invalid_argument("closed chain: q (nq) and v (nv) of the chain");
  ++evaluations_;
  torques(q, v);
  tau_.head(nv_arms_) = tau_arms_;
  tau_.tail(nv_ - nv_arms_).setZero();
  a_ = pin::constraintDynamics(pin_->model, pin_->data, q, v, tau_, pin_->constraints,
                               pin_->datas, pin_->prox);
  lam_ = pin_->data.lambda_c;
  iters_ = pin_->prox.iter;
  return a_;
}

void CarryChain::integrate(const VectorXd& q, const VectorXd& dq, VectorXd& q_out) const {
  pin::integrate(pin_->model, q, dq, q_out);
}

// simulate.py's record at a sample: lambda, hand forces and points, object centre, power,
// drift, energy and the arms' potentials
void CarryChain::sample(double, const VectorXd& q, const VectorXd& v, CarryRun& out, int row) {
  const Model& model = pin_->model;
  Data& data = pin_->data;
  acceleration(q, v);
  out.Q.row(row) = q;
  out.V.row(row) = v;
  out.Lam.row(row) = lam_;
  pin::getConstraintsJacobian(model, data, pin_->constraints, pin_->datas, pin_->Jc);
  out.Power(row) = lam_.dot(pin_->Jc * v);
  pin::forwardKinematics(model, data, q);
  double pos = 0.0, rot = 0.0;
  for (int i = 0; i < 2; ++i) {
    const Constraint& cm = pin_->constraints[i];
    const pin::SE3 M1 = data.oMi[cm.joint1_id] * cm.joint1_placement;
    const pin::SE3 M2 = data.oMi[cm.joint2_id] * cm.joint2_placement;
    const VectorXd lam = -lam_.segment(i * cdim_, cdim_);
    Eigen::Matrix<double, 6, 1> F = Eigen::Matrix<double, 6, 1>::Zero();
    if (planar_) {
      F.head<3>() = lam;
    } else {
      F.head<3>() = M1.rotation() * lam.head<3>();
      F.tail<3>() = M1.rotation() * lam.tail<3>();
      rot = std::max(rot, pin::log3(Eigen::Matrix3d(M1.rotation().transpose() *
                                                    M2.rotation())).norm());
    }
    out.F.block<1, 6>(row, 6 * i) = F.transpose();
    out.X.block<1, 3>(row, 3 * i) = M1.translation().transpose();
    pos = std::max(pos, (M1.translation() - M2.translation()).norm());
  }
  out.Drift(row, 0) = pos;
  out.Drift(row, 1) = rot;
  out.Xo.row(row) = data.oMi[pin_->object_joint].translation().transpose();
  out.E(row) = pin::computeKineticEnergy(model, data, q, v) +
               pin::computePotentialEnergy(model, data, q);
  pin::centerOfMass(model, data, q, true);
  const Eigen::Vector3d g = model.gravity.linear();
  for (int i = 0; i < 2; ++i) {
    const int r = arm_roots_[i];
    out.Pot(row, i) = -data.mass[r] * g.dot(data.oMi[r].act(data.com[r]));
  }
}

// simulate.py's loop: lie_rk4_step (coopreach/carry/lie_rk4.py) every step
CarryRun CarryChain::run(const VectorXd& q0, const VectorXd& v0, double dt, int every,
                         int n_out) {
  if (q0.size() != nq_ || v0.size() != nv_)
    throw std::invalid_argument("closed chain: q0 (nq) and v0 (nv) of the chain");
  if (!(dt > 0) || every < 1 || n_out < 1)
    throw std::invalid_argument("closed chain: dt > 0, every >= 1, n_out >= 1");
  CarryRun out;
  const int d2 = 2 * cdim_;
  out.Q = RowMatrixXd::Constant(n_out, nq_, NAN);
  out.V = RowMatrixXd::Constant(n_out, nv_, NAN);
  out.D = VectorXd::Constant(n_out, NAN);
  out.Lam = RowMatrixXd::Constant(n_out, d2, NAN);
  out.F = RowMatrixXd::Constant(n_out, 12, NAN);
  out.X = RowMatrixXd::Constant(n_out, 6, NAN);
  out.Xo = RowMatrixXd::Constant(n_out, 3, NAN);
  out.Pot = RowMatrixXd::Constant(n_out, 2, NAN);
  out.Drift = RowMatrixXd::Constant(n_out, 2, NAN);
  out.E = VectorXd::Constant(n_out, NAN);
  out.Power = VectorXd::Constant(n_out, NAN);
  VectorXd q = q0, v = v0;
  LieRk4Work work(nq_, nv_);
  auto accel = [this](const VectorXd& qs, const VectorXd& vs, VectorXd& a) {
    a = acceleration(qs, vs);
    return rate_;
  };
  double D = 0.0, t = 0.0;
  for (int j = 0; j < n_out; ++j) {
    if (j) {
      for (int s = 0; s < every; ++s) {
        lie_rk4_step(pin_->model, accel, q, v, D, dt, work);
        t += dt;
      }
      if (!q.allFinite() || !v.allFinite()) {
        out.filled = j;
        out.status = Status::diverged;
        return out;
      }
    }
    sample(t, q, v, out, j);
    out.D(j) = D;
  }
  out.filled = n_out;
  return out;
}

// A lone rigid body on a free flyer (no arms, no constraints, no torque; gravity as given),
// stepped n_steps times by lie_rk4_step with Pinocchio's ABA: the engine's step on its own,
// for the order test (tests/test_carry_lie_rk4.py).
std::pair<VectorXd, VectorXd> lie_rk4_free_body(double mass, const Eigen::Vector3d& lever,
                                                const Eigen::Matrix3d& inertia,
                                                const Eigen::Vector3d& gravity,
                                                const VectorXd& q0, const VectorXd& v0,
                                                double dt, int n_steps) {
  Model model;
  const pin::JointIndex j =
      model.addJoint(0, pin::JointModelFreeFlyer(), pin::SE3::Identity(), "body");
  model.appendBodyToJoint(j, pin::Inertia(mass, lever, inertia), pin::SE3::Identity());
  model.gravity.linear(gravity);
  if (q0.size() != model.nq || v0.size() != model.nv)
    throw std::invalid_argument("free body: q0 (7) and v0 (6)");
  if (!(dt > 0) || n_steps < 0) throw std::invalid_argument("free body: dt > 0, n_steps >= 0");
  Data data(model);
  const VectorXd tau = VectorXd::Zero(model.nv);
  auto accel = [&](const VectorXd& qs, const VectorXd& vs, VectorXd& a) {
    a = pin::aba(model, data, qs, vs, tau);
    return 0.0;
  };
  LieRk4Work work(model.nq, model.nv);
  VectorXd q = q0, v = v0;
  double D = 0.0;
  for (int i = 0; i < n_steps; ++i) lie_rk4_step(model, accel, q, v, D, dt, work);
  return {q, v};
}
