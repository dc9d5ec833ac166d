// The robot tree that both compiled modules rebuild: the engine (spatial.cpp) and the code
// generator (codegen.cpp) take the same joints, placements and inertias from Python
// (reactionless.sim.compiled.model_arrays) and make the same Pinocchio model of them.
#pragma once

#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Dense>

#include <stdexcept>
#include <string>
#include <vector>

namespace reactionless {

namespace pin = pinocchio;
using Vec = Eigen::VectorXd;

// The joints our models use (build_model's codes), as a Pinocchio joint collection. Pinocchio's
// default collection holds 25 kinds; every algorithm's joint visitor is compiled for each kind
// it holds, so this one (the 8 kinds, and the mimic joint that Model and Data refer to) compiles
// the engine and the code generator in well under half the time, with the same arithmetic.
template <typename _Scalar, int _Options>
struct JointCollectionTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef boost::variant<
      pin::JointModelRevoluteTpl<Scalar, Options, 0>, pin::JointModelRevoluteTpl<Scalar, Options, 1>,
      pin::JointModelRevoluteTpl<Scalar, Options, 2>, pin::JointModelPrismaticTpl<Scalar, Options, 0>,
      pin::JointModelPrismaticTpl<Scalar, Options, 1>, pin::JointModelPrismaticTpl<Scalar, Options, 2>,
      pin::JointModelRevoluteUnalignedTpl<Scalar, Options>, pin::JointModelPrismaticUnalignedTpl<Scalar, Options>,
      boost::recursive_wrapper<pin::JointModelMimicTpl<Scalar, Options, JointCollectionTpl>>>
      JointModelVariant;
  typedef boost::variant<
      pin::JointDataRevoluteTpl<Scalar, Options, 0>, pin::JointDataRevoluteTpl<Scalar, Options, 1>,
      pin::JointDataRevoluteTpl<Scalar, Options, 2>, pin::JointDataPrismaticTpl<Scalar, Options, 0>,
      pin::JointDataPrismaticTpl<Scalar, Options, 1>, pin::JointDataPrismaticTpl<Scalar, Options, 2>,
      pin::JointDataRevoluteUnalignedTpl<Scalar, Options>, pin::JointDataPrismaticUnalignedTpl<Scalar, Options>,
      boost::recursive_wrapper<pin::JointDataMimicTpl<Scalar, Options, JointCollectionTpl>>>
      JointDataVariant;
};
template <typename Scalar>
using ModelT = pin::ModelTpl<Scalar, 0, JointCollectionTpl>;
template <typename Scalar>
using DataT = pin::DataTpl<Scalar, 0, JointCollectionTpl>;
using Model = ModelT<double>;
using Data = DataT<double>;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A Pinocchio model as Python's reactionless.model.rooted made it: joint k (k >= 1)
// hangs from joint parents[k - 1] at placement (R, p), is of kind codes[k - 1]
// (0-2: RX RY RZ, 3-5: PX PY PZ, 6: revolute about axis, 7: prismatic along axis)
// and carries the inertia (mass, com, I); frames are (parent joint, R, p).
struct ModelSpec {
  std::vector<int> parents, codes;
  RowMat axes, rotations, translations, coms, inertias;  // (J, 3), (J, 9), (J, 3), (J, 3), (J, 9)
  Vec masses;
  std::vector<int> frame_joints;
  RowMat frame_rotations, frame_translations;  // (F, 9), (F, 3)
};

inline Eigen::Matrix3d mat3(const RowMat &m, int k) {
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R(i, j) = m(k, 3 * i + j);
  return R;
}

inline Model build_model(const ModelSpec &s, std::vector<pin::FrameIndex> &frames) {
  Model model;
  model.gravity.setZero();
  const int J = (int)s.parents.size();
  for (int k = 0; k < J; ++k) {
    const pin::SE3 placement(mat3(s.rotations, k), s.translations.row(k).transpose());
    const Eigen::Vector3d axis = s.axes.row(k).transpose();
    const std::string name = "j" + std::to_string(k + 1);
    pin::JointIndex id;
    switch (s.codes[k]) {
      case 0: id = model.addJoint(s.parents[k], pin::JointModelRX(), placement, name); break;
      case 1: id = model.addJoint(s.parents[k], pin::JointModelRY(), placement, name); break;
      case 2: id = model.addJoint(s.parents[k], pin::JointModelRZ(), placement, name); break;
      case 3: id = model.addJoint(s.parents[k], pin::JointModelPX(), placement, name); break;
      case 4: id = model.addJoint(s.parents[k], pin::JointModelPY(), placement, name); break;
      case 5: id = model.addJoint(s.parents[k], pin::JointModelPZ(), placement, name); break;
      case 6: id = model.addJoint(s.parents[k], pin::JointModelRevoluteUnaligned(axis), placement, name); break;
      case 7: id = model.addJoint(s.parents[k], pin::JointModelPrismaticUnaligned(axis), placement, name); break;
      default: throw std::invalid_argument("model spec: unknown joint code " + std::to_string(s.codes[k]));
    }
    model.appendBodyToJoint(id, pin::Inertia(s.masses[k], s.coms.row(k).transpose(), mat3(s.inertias, k)),
                            pin::SE3::Identity());
  }
  frames.clear();
  for (int f = 0; f < (int)s.frame_joints.size(); ++f) {
    const pin::SE3 placement(mat3(s.frame_rotations, f), s.frame_translations.row(f).transpose());
    frames.push_back(model.addFrame(
        pin::Frame("f" + std::to_string(f), s.frame_joints[f], 0, placement, pin::FrameType::OP_FRAME), false));
  }
  return model;
}

}  // namespace reactionless
