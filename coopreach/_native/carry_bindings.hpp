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
  py::class_<CarryChain>(m, "CarryChain")
      .def(py::init<const std::vector<JointSpec>&, bool, const Eigen::Matrix4d&, double,
                    const Eigen::Vector3d&, const Eigen::Matrix3d&, const Eigen::Vector3d&,
                    const VectorXd&, const std::vector<int>&,
                    const std::vector<Eigen::Matrix4d>&, const std::vector<Eigen::Matrix4d>&,
                    const std::vector<int>&, double, double, double, double, int,
                    const std::vector<int>&, const std::vector<int>&, int>())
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
        py::dict out;
        out["filled"] = r.filled;
        out["Q"] = r.Q;
        out["V"] = r.V;
        out["D"] = r.D;
        out["lam"] = r.Lam;
        out["F"] = r.F;
        out["X"] = r.X;
        out["Xo"] = r.Xo;
        out["potential"] = r.Pot;
        out["drift"] = r.Drift;
        out["E"] = r.E;
        out["power"] = r.Power;
        return out;
      });
}
