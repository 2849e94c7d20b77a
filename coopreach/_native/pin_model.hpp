// The Pinocchio side of a FastLoop: only model.cpp, dynamics.cpp and diagnostics.cpp
// include this (and Pinocchio).
//
// The model's joints come from a collection of the three joints the engine runs (revolute
// about x, y, z; coopreach/sim/compiled.py checks every loop's model against them), plus
// the mimic joint Pinocchio's Model itself refers to. Pinocchio's algorithms dispatch over
// the collection's variant, so each one is instantiated for 4 joint types instead of the
// default collection's 25: the arithmetic per joint is the same templates, and the build
// several times quicker.
#pragma once

#include <pinocchio/multibody.hpp>

#include <vector>

#include "loop.hpp"

namespace pin = pinocchio;

template<typename _Scalar, int _Options>
struct RevoluteCollectionTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pin::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pin::JointModelMimicTpl<Scalar, Options, RevoluteCollectionTpl> JointModelMimic;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pin::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pin::JointDataMimicTpl<Scalar, Options, RevoluteCollectionTpl> JointDataMimic;
  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ,
                         boost::recursive_wrapper<JointModelMimic>> JointModelVariant;
  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ,
                         boost::recursive_wrapper<JointDataMimic>> JointDataVariant;
};

using Model = pin::ModelTpl<double, 0, RevoluteCollectionTpl>;
using Data = pin::DataTpl<double, 0, RevoluteCollectionTpl>;

struct PinModel {
  Model model;
  Data data;
  std::vector<pin::FrameIndex> frames;
  Data::Matrix6x J;
};
