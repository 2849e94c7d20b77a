// The model builder: Pinocchio's model rebuilt from the Python-side pin.Model (joint types
// RX/RY/RZ, placements, inertias, armature, gravity, end-point frames). It runs once per
// loop, so setup.py builds it at -O1 (GLUE_OPT); the manifold step q (+) dq, which the
// integrators call at every stage, is in dynamics.cpp.
#include <stdexcept>
#include <string>

#include "pin_model.hpp"

namespace {

std::string shape(const MatrixXd& M) {
  return "(" + std::to_string(M.rows()) + ", " + std::to_string(M.cols()) + ")";
}

[[noreturn]] void bad(const std::string& field, const std::string& received,
                      const std::string& expected) {
  throw std::invalid_argument("EngineSpec." + field + ": received " + received + ", expected " +
                              expected + " (set spec." + field + ")");
}

void square(const MatrixXd& M, int nv, const char* field, const char* unit) {
  if (M.rows() != nv || M.cols() != nv)
    bad(field, "shape " + shape(M),
        "(nv, nv) = (" + std::to_string(nv) + ", " + std::to_string(nv) + ") " + unit);
}

void per_arm(size_t size, size_t n, const char* field) {
  if (size != n)
    bad(field, std::to_string(size) + " entries",
        "one per arm (" + std::to_string(n) + ", as v_starts)");
}

}  // namespace

// Every field of the spec, named when it is missing (left at its default) or of the wrong
// shape: nv is the number of joints (all revolute), n the arms (v_starts).
void check_spec(const EngineSpec& s) {
  const int nv = static_cast<int>(s.joints.size());
  if (nv == 0) bad("joints", "no joints", "one JointSpec per joint of the model");
  for (int j = 0; j < nv; ++j) {
    const JointSpec& J = s.joints[j];
    const std::string at = "joints[" + std::to_string(j) + "]";
    if (J.parent < 0 || J.parent > j)
      bad(at + ".parent", std::to_string(J.parent),
          "a joint before it, 0 (the world) to " + std::to_string(j));
    if (J.axis != 'x' && J.axis != 'y' && J.axis != 'z')
      bad(at + ".axis", std::string("'") + J.axis + "'", "'x', 'y' or 'z'");
    if (!J.placement.allFinite()) bad(at + ".placement", "a non-finite (or no) value",
                                      "a finite (4, 4) placement in the parent's frame");
    if (!std::isfinite(J.mass) || !J.lever.allFinite() || !J.inertia.allFinite())
      bad(at + ".mass, lever, inertia", "a non-finite (or no) value",
          "the body's mass [kg], centre (3,) [m] and inertia (3, 3) [kg m^2]");
  }
  if (!s.gravity.allFinite()) bad("gravity", "a non-finite (or no) value", "(3,) [m/s^2]");
  if (s.armature.size() != nv)
    bad("armature", std::to_string(s.armature.size()) + " entries",
        "(nv,) = (" + std::to_string(nv) + ",) [kg m^2]");
  const size_t n = s.v_starts.size();
  if (n == 0) bad("v_starts", "no arms", "each arm's first velocity index");
  per_arm(s.v_sizes.size(), n, "v_sizes");
  per_arm(s.ee_parents.size(), n, "ee_parents");
  per_arm(s.ee_placements.size(), n, "ee_placements");
  per_arm(s.gravity_arms.size(), n, "gravity_arms");
  for (size_t i = 0; i < n; ++i) {
    if (s.v_starts[i] < 0 || s.v_sizes[i] < 0 || s.v_starts[i] + s.v_sizes[i] > nv)
      bad("v_starts, v_sizes", "arm " + std::to_string(i) + " at " +
          std::to_string(s.v_starts[i]) + " + " + std::to_string(s.v_sizes[i]),
          "slices within the nv = " + std::to_string(nv) + " velocities");
    if (s.ee_parents[i] < 0 || s.ee_parents[i] > nv)
      bad("ee_parents", std::to_string(s.ee_parents[i]),
          "a joint index, 0 to " + std::to_string(nv));
  }
  if (s.task_dim != 2 && s.task_dim != 3)
    bad("task_dim", std::to_string(s.task_dim), "2 (planar) or 3");
  const size_t ns = s.spring_arms.size();
  if (s.spring_Kp.size() != ns || s.spring_xd.size() != ns)
    bad("spring_Kp, spring_xd", std::to_string(s.spring_Kp.size()) + ", " +
        std::to_string(s.spring_xd.size()) + " entries",
        "one Kp and one x_d per task spring (" + std::to_string(ns) + ", as spring_arms)");
  const int k = s.task_dim;
  for (size_t i = 0; i < ns; ++i) {
    if (s.spring_arms[i] < 0 || s.spring_arms[i] >= static_cast<int>(n))
      bad("spring_arms", std::to_string(s.spring_arms[i]), "an arm index below " +
          std::to_string(n));
    if (s.spring_Kp[i].rows() != k || s.spring_Kp[i].cols() != k)
      bad("spring_Kp[" + std::to_string(i) + "]", "shape " + shape(s.spring_Kp[i]),
          "(k, k) with k = task_dim = " + std::to_string(k) + " [N/m]");
    if (s.spring_xd[i].size() != k)
      bad("spring_xd[" + std::to_string(i) + "]", std::to_string(s.spring_xd[i].size()) +
          " entries", "(k,) with k = task_dim = " + std::to_string(k) + " [m]");
  }
  square(s.A, nv, "A", "[N m/rad]");
  square(s.B, nv, "B", "[N m s/rad]");
  if (s.c.size() != nv)
    bad("c", std::to_string(s.c.size()) + " entries",
        "(nv,) = (" + std::to_string(nv) + ",) [N m]");
  square(s.D, nv, "D", "[N m s/rad]");
}

FastLoop::FastLoop(const EngineSpec& spec)
    : pin_(new PinModel), k_(spec.task_dim), spring_arms_(spec.spring_arms),
      spring_Kp_(spec.spring_Kp), spring_xd_(spec.spring_xd), gravity_arms_(spec.gravity_arms),
      A_(spec.A), B_(spec.B), c_(spec.c), D_(spec.D) {
  check_spec(spec);
  const std::vector<JointSpec>& joints = spec.joints;
  const Eigen::Vector3d& gravity = spec.gravity;
  const VectorXd& armature = spec.armature;
  const std::vector<int>& ee_parents = spec.ee_parents;
  const std::vector<Eigen::Matrix4d>& ee_placements = spec.ee_placements;
  const std::vector<int>& v_starts = spec.v_starts;
  const std::vector<int>& v_sizes = spec.v_sizes;
  spring_r0_.assign(spring_arms_.size(), INFINITY);
  Model& model = pin_->model;
  for (const auto& j : joints) {
    pin::SE3 M(j.placement.topLeftCorner<3, 3>(), j.placement.topRightCorner<3, 1>());
    pin::JointIndex id;
    if (j.axis == 'x')
      id = model.addJoint(j.parent, pin::JointModelRX(), M, j.name);
    else if (j.axis == 'y')
      id = model.addJoint(j.parent, pin::JointModelRY(), M, j.name);
    else
      id = model.addJoint(j.parent, pin::JointModelRZ(), M, j.name);
    model.appendBodyToJoint(id, pin::Inertia(j.mass, j.lever, j.inertia), pin::SE3::Identity());
  }
  if (armature.size() != model.nv) throw std::invalid_argument("armature size");
  model.armature = armature;
  model.gravity.linear(gravity);
  for (size_t i = 0; i < ee_parents.size(); ++i) {
    pin::SE3 M(ee_placements[i].topLeftCorner<3, 3>(), ee_placements[i].topRightCorner<3, 1>());
    pin_->frames.push_back(model.addFrame(
        pin::Frame("ee" + std::to_string(i), ee_parents[i], M, pin::OP_FRAME)));
  }
  v_starts_ = v_starts;
  v_sizes_ = v_sizes;
  pin_->data = Data(model);
  pin_->J = Data::Matrix6x::Zero(6, model.nv);
  tau_ = VectorXd::Zero(model.nv);
  nv_ = model.nv;
  prepare_torques();  // dynamics.cpp: the structural zeros of A, B and D
  Dv_ = VectorXd::Zero(model.nv);
}

FastLoop::~FastLoop() = default;
