// The Python bindings of the compiled closed chain (carry.hpp), included by bindings.cpp.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "carry.hpp"

inline void bind_carry(pybind11::module_& m) {
  namespace py = pybind11;
  m.def("lie_rk4_free_body", &lie_rk4_free_body, py::arg("mass"), py::arg("lever"),
        py::arg("inertia"), py::arg("gravity"), py::arg("q0"), py::arg("v0"), py::arg("dt"),
        py::arg("n_steps"),
        "(q, v) of a free rigid body after n_steps of the closed chain's Lie-group RK4 step");
  auto view = [](auto pm) {
    return [pm](CarryRun& r) -> Eigen::Ref<std::decay_t<decltype(r.*pm)>> { return r.*pm; };
  };
  py::class_<CarryRun>(m, "CarryRun", "A closed-chain run's result (CarryChain.run), N rows")
      .def_readonly("filled", &CarryRun::filled, "samples filled (before a non-finite state)")
      .def_readonly("status", &CarryRun::status, "Status: ok or diverged")
      .def_property_readonly("Q", view(&CarryRun::Q), "(N, nq) the chain's q")
      .def_property_readonly("V", view(&CarryRun::V), "(N, nv) the chain's v")
      .def_property_readonly("D", view(&CarryRun::D), "(N,) the dissipated energy [J]")
      .def_property_readonly("lam", view(&CarryRun::Lam),
                             "(N, 2 d) the constraint forces (object on each hand)")
      .def_property_readonly("F", view(&CarryRun::F),
                             "(N, 12) each hand's wrench on the object, world axes [N, N m]")
      .def_property_readonly("X", view(&CarryRun::X), "(N, 6) the hand points, world [m]")
      .def_property_readonly("Xo", view(&CarryRun::Xo),
                             "(N, 3) the object's centre of mass, world [m]")
      .def_property_readonly("potential", view(&CarryRun::Pot),
                             "(N, 2) each arm's gravity potential [J]")
      .def_property_readonly("drift", view(&CarryRun::Drift),
                             "(N, 2) largest hand-to-grasp distance [m], weld rotation [rad]")
      .def_property_readonly("E", view(&CarryRun::E),
                             "(N,) kinetic + gravity potential energy [J]")
      .def_property_readonly("power", view(&CarryRun::Power),
                             "(N,) the constraint power lambda^T J_c v [W]");
  py::class_<ChainSpec> spec(m, "ChainSpec",
                             "The engine's description of a closed chain, by name "
                             "(CarryChain(spec)): two arms and the object they hold.");
  spec.def(py::init<>())
#define CHAIN_FIELD(name, doc) .def_readwrite(#name, &ChainSpec::name, doc)
      CHAIN_FIELD(arms, "list of JointSpec (nv): the arms' revolute joints, each after its parent")
      CHAIN_FIELD(object_joint, "str: 'planar' (a pinned bar) or 'free_flyer' (a welded box)")
      CHAIN_FIELD(object_placement, "(4, 4): the object joint's placement in the world [m]")
      CHAIN_FIELD(object_mass, "float: the object's mass [kg]")
      CHAIN_FIELD(object_lever, "(3,): the object's centre of mass in its joint's frame [m]")
      CHAIN_FIELD(object_inertia, "(3, 3): the object's rotational inertia at its centre "
                                  "[kg m^2]")
      CHAIN_FIELD(gravity, "(3,): gravity, world frame [m/s^2]")
      CHAIN_FIELD(armature, "(nv of the chain,): rotor inertias, arms then object [kg m^2]")
      CHAIN_FIELD(hand_parents, "list of int (2): each hand frame's parent joint")
      CHAIN_FIELD(hand_placements, "list of (4, 4) (2): each hand frame in its parent [m]")
      CHAIN_FIELD(grasp_placements, "list of (4, 4) (2): each grasp frame on the object [m]")
      CHAIN_FIELD(arm_roots, "list of int (2): each arm's first joint")
      CHAIN_FIELD(baumgarte_Kp, "float: the constraints' Baumgarte stiffness [1/s^2]")
      CHAIN_FIELD(baumgarte_Kd, "float: the constraints' Baumgarte damping [1/s]")
      CHAIN_FIELD(accuracy, "float: the proximal solver's absolute accuracy")
      CHAIN_FIELD(mu, "float: the proximal solver's mu")
      CHAIN_FIELD(max_iter, "int: the proximal solver's iterations at most")
      CHAIN_FIELD(v_starts, "list of int (2): each arm's first velocity index")
      CHAIN_FIELD(v_sizes, "list of int (2): each arm's number of velocities")
      CHAIN_FIELD(task_dim, "int: k, the task dimension: 2 (planar) or 3");
#undef CHAIN_FIELD
  spec.attr("FIELDS") = py::make_tuple(
      "arms", "object_joint", "object_placement", "object_mass", "object_lever",
      "object_inertia", "gravity", "armature", "hand_parents", "hand_placements",
      "grasp_placements", "arm_roots", "baumgarte_Kp", "baumgarte_Kd", "accuracy", "mu",
      "max_iter", "v_starts", "v_sizes", "task_dim");
  py::class_<CarryChain>(m, "CarryChain")
      .def(py::init<const ChainSpec&>(), py::arg("spec"))
      .def("set_linear", &CarryChain::set_linear)
      .def("add_spring", &CarryChain::add_spring)
      .def("set_gravity", &CarryChain::set_gravity)
      .def("set_hands", &CarryChain::set_hands)
      .def("set_squeeze", &CarryChain::set_squeeze)
      .def("add_orientation", &CarryChain::add_orientation)
      .def_property_readonly("nq", &CarryChain::nq)
      .def_property_readonly("nv", &CarryChain::nv)
      .def_property_readonly("nv_arms", &CarryChain::nv_arms)
      .def_property_readonly("evaluations", &CarryChain::evaluations)
      .def("torques", [](CarryChain& c, const VectorXd& q, const VectorXd& v) {
        if (q.size() != c.nq() || v.size() != c.nv())
          throw std::invalid_argument("closed chain: q (nq) and v (nv) of the chain");
        return VectorXd(c.torques(q, v));
      })
      .def("rate", &CarryChain::rate)
      .def("acceleration", [](CarryChain& c, const VectorXd& q, const VectorXd& v) {
        VectorXd a = c.acceleration(q, v);
        return py::make_tuple(a, VectorXd(c.lambda()), c.solver_iterations());
      })
      .def("run", [](CarryChain& c, const VectorXd& q0, const VectorXd& v0, double dt,
                     int every, int n_out) {
        CarryRun r;
        {
          py::gil_scoped_release release;
          r = c.run(q0, v0, dt, every, n_out);
        }
        return r;
      });
}
