// The articulated-body algorithm (ABA) in the world convention, pass by pass, vendored.
//
// The three passes below are Pinocchio 4.1.0's pass visitors of
// include/pinocchio/src/algorithm/aba.hxx (pinocchio::impl::AbaWorldConventionForwardStep1,
// AbaWorldConventionBackwardStep and AbaWorldConventionForwardStep2, run in that order by
// pinocchio::impl::abaWorldConvention, which pinocchio::aba(..., Convention::WORLD) calls),
// copied statement by statement. They live here because pinocchio::impl is not Pinocchio's
// public API: a minor release may rename or change it. The engine needs the passes apart (the
// first pass's placements data.oMi and Jacobian data.J are the kinematics the controller's
// torque is assembled from, so the kinematics run once per evaluation), which pinocchio::aba
// does not offer.
//
// The one change: Pinocchio inverts D = S^T U + armature with
// pinocchio::internal::matrix_inversion, which for a joint of 1 to 4 degrees of freedom is
// Eigen's fixed-size inverse(), the call made here (the engine's joints have 1:
// pin_model.hpp). The passes use only the public joint interface (calc, jointCols,
// jointVelocitySelector, the joint data's M, S, v, c, U, StU, Dinv, UDinv) and Pinocchio's
// public visitor base (pinocchio/multibody/visitor.hpp).
//
// tests/test_engine_interface.py compares them with pin.aba and pin.computeFrameJacobian at
// random states (1e-12), and fails if coopreach/_native uses pinocchio::impl anywhere.
#pragma once

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/multibody/visitor.hpp>

namespace coopreach {
namespace aba_world {

// Pass 1 (AbaWorldConventionForwardStep1): joint placements, Jacobian columns, spatial
// velocities, bias accelerations and articulated inertias at (q, v), world frame.
template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl,
          typename ConfigVectorType, typename TangentVectorType>
struct ForwardStep1
    : public pinocchio::fusion::JointUnaryVisitorBase<ForwardStep1<
          Scalar, Options, JointCollectionTpl, ConfigVectorType, TangentVectorType>> {
  typedef pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl> Model;
  typedef pinocchio::DataTpl<Scalar, Options, JointCollectionTpl> Data;
  typedef boost::fusion::vector<const Model&, Data&, const ConfigVectorType&,
                                const TangentVectorType&>
      ArgsType;

  template <typename JointModel>
  static void algo(const pinocchio::JointModelBase<JointModel>& jmodel,
                   pinocchio::JointDataBase<typename JointModel::JointDataDerived>& jdata,
                   const Model& model, Data& data, const Eigen::MatrixBase<ConfigVectorType>& q,
                   const Eigen::MatrixBase<TangentVectorType>& v) {
    typedef typename Model::JointIndex JointIndex;
    typedef typename Data::Motion Motion;

    const JointIndex i = jmodel.id();
    Motion& ov = data.ov[i];
    jmodel.calc(jdata.derived(), q.derived(), v.derived());

    const JointIndex& parent = model.parents[i];
    data.liMi[i] = model.jointPlacements[i] * jdata.M();
    if (parent > 0)
      data.oMi[i] = data.oMi[parent] * data.liMi[i];
    else
      data.oMi[i] = data.liMi[i];

    jmodel.jointCols(data.J) = data.oMi[i].act(jdata.S());

    ov = data.oMi[i].act(jdata.v());
    if (parent > 0) ov += data.ov[parent];

    data.oa_gf[i] = data.oMi[i].act(jdata.c());
    if (parent > 0) data.oa_gf[i] += (data.ov[parent] ^ ov);

    data.oinertias[i] = data.oYcrb[i] = data.oMi[i].act(model.inertias[i]);
    data.oYaba[i] = data.oYcrb[i].matrix();

    data.oh[i] = data.oYcrb[i] * ov;  // necessary for ABA derivatives
    data.of[i] = ov.cross(data.oh[i]);
  }
};

// Pass 2 (AbaWorldConventionBackwardStep): articulated inertias and bias forces from the
// leaves to the root, under the torque in data.u.
template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl>
struct BackwardStep : public pinocchio::fusion::JointUnaryVisitorBase<
                          BackwardStep<Scalar, Options, JointCollectionTpl>> {
  typedef pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl> Model;
  typedef pinocchio::DataTpl<Scalar, Options, JointCollectionTpl> Data;
  typedef boost::fusion::vector<const Model&, Data&> ArgsType;

  template <typename JointModel>
  static void algo(const pinocchio::JointModelBase<JointModel>& jmodel,
                   pinocchio::JointDataBase<typename JointModel::JointDataDerived>& jdata,
                   const Model& model, Data& data) {
    typedef typename Model::JointIndex JointIndex;
    typedef typename Data::Inertia Inertia;
    typedef typename Data::Force Force;
    typedef typename Data::Matrix6x Matrix6x;

    const JointIndex i = jmodel.id();
    const JointIndex parent = model.parents[i];
    typename Inertia::Matrix6& Ia = data.oYaba[i];

    typedef typename pinocchio::SizeDepType<JointModel::NV>::template ColsReturn<
        Matrix6x>::Type ColBlock;
    ColBlock Jcols = jmodel.jointCols(data.J);

    Force& fi = data.of[i];

    jmodel.jointVelocitySelector(data.u).noalias() -= Jcols.transpose() * fi.toVector();

    jdata.U().noalias() = Ia * Jcols;
    jdata.StU().noalias() = Jcols.transpose() * jdata.U();

    // Account for the rotor inertia contribution
    jdata.StU().diagonal() += jmodel.jointVelocitySelector(model.armature);

    jdata.Dinv() = jdata.StU().inverse();  // pinocchio::internal::matrix_inversion (1-4 dof)
    jdata.UDinv().noalias() = jdata.U() * jdata.Dinv();

    if (parent > 0) {
      Ia.noalias() -= jdata.UDinv() * jdata.U().transpose();

      fi.toVector().noalias() +=
          Ia * data.oa_gf[i].toVector() + jdata.UDinv() * jmodel.jointVelocitySelector(data.u);
      data.oYaba[parent] += Ia;
      data.of[parent] += fi;
    }
  }
};

// Pass 3 (AbaWorldConventionForwardStep2): the joint accelerations data.ddq from the root
// to the leaves, and each body's spatial acceleration and force.
template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl>
struct ForwardStep2 : public pinocchio::fusion::JointUnaryVisitorBase<
                          ForwardStep2<Scalar, Options, JointCollectionTpl>> {
  typedef pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl> Model;
  typedef pinocchio::DataTpl<Scalar, Options, JointCollectionTpl> Data;
  typedef boost::fusion::vector<const Model&, Data&> ArgsType;

  template <typename JointModel>
  static void algo(const pinocchio::JointModelBase<JointModel>& jmodel,
                   pinocchio::JointDataBase<typename JointModel::JointDataDerived>& jdata,
                   const Model& model, Data& data) {
    typedef typename Model::JointIndex JointIndex;
    typedef typename Data::Matrix6x Matrix6x;

    typedef typename pinocchio::SizeDepType<JointModel::NV>::template ColsReturn<
        Matrix6x>::Type ColBlock;
    ColBlock J_cols = jmodel.jointCols(data.J);

    const JointIndex i = jmodel.id();
    const JointIndex parent = model.parents[i];

    data.oa_gf[i] += data.oa_gf[parent];  // does take into account the gravity field
    jmodel.jointVelocitySelector(data.ddq).noalias() =
        jdata.Dinv() * jmodel.jointVelocitySelector(data.u) -
        jdata.UDinv().transpose() * data.oa_gf[i].toVector();
    data.oa_gf[i].toVector().noalias() += J_cols * jmodel.jointVelocitySelector(data.ddq);

    // Handle consistent output
    data.oa[i] = data.oa_gf[i] + model.gravity;
    data.of[i] = data.oinertias[i] * data.oa_gf[i] + data.ov[i].cross(data.oh[i]);
  }
};

// abaWorldConvention's first pass alone, with its set-up of the root (data.oa_gf[0],
// data.of[0]): after it, data.oMi and data.J are as computeJointJacobians leaves them.
template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl,
          typename ConfigVectorType, typename TangentVectorType>
void kinematics(const pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl>& model,
                pinocchio::DataTpl<Scalar, Options, JointCollectionTpl>& data,
                const ConfigVectorType& q, const TangentVectorType& v) {
  typedef typename pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl>::JointIndex
      JointIndex;
  typedef ForwardStep1<Scalar, Options, JointCollectionTpl, ConfigVectorType,
                       TangentVectorType>
      Pass1;
  data.oa_gf[0] = -model.gravity;
  data.of[0].setZero();
  for (JointIndex i = 1; i < static_cast<JointIndex>(model.njoints); ++i)
    Pass1::run(model.joints[i], data.joints[i], typename Pass1::ArgsType(model, data, q, v));
}

// abaWorldConvention's second and third passes and its force accumulation under tau, after
// kinematics() at the same (q, v); returns data.ddq.
template <typename Scalar, int Options, template <typename, int> class JointCollectionTpl,
          typename TangentVectorType>
const typename pinocchio::DataTpl<Scalar, Options, JointCollectionTpl>::TangentVectorType&
finish(const pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl>& model,
       pinocchio::DataTpl<Scalar, Options, JointCollectionTpl>& data,
       const TangentVectorType& tau) {
  typedef typename pinocchio::ModelTpl<Scalar, Options, JointCollectionTpl>::JointIndex
      JointIndex;
  typedef BackwardStep<Scalar, Options, JointCollectionTpl> Pass2;
  typedef ForwardStep2<Scalar, Options, JointCollectionTpl> Pass3;
  data.u = tau;
  for (JointIndex i = static_cast<JointIndex>(model.njoints) - 1; i > 0; --i)
    Pass2::run(model.joints[i], data.joints[i], typename Pass2::ArgsType(model, data));
  for (JointIndex i = 1; i < static_cast<JointIndex>(model.njoints); ++i)
    Pass3::run(model.joints[i], data.joints[i], typename Pass3::ArgsType(model, data));
  for (JointIndex i = static_cast<JointIndex>(model.njoints) - 1; i > 0; --i)
    data.of[model.parents[i]] += data.of[i];
  return data.ddq;
}

}  // namespace aba_world
}  // namespace coopreach
