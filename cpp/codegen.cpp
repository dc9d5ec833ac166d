// reactionless._codegen: C code for one robot's own dynamics (reactionless.generated).
//
// The model is the engine's (model.hpp: the joints, placements and inertias that
// Python's reactionless.model.rooted built). Pinocchio's own algorithms run on
// CasADi's symbolic scalar (pinocchio/autodiff/casadi.hpp) over that model cast to
// casadi::SX: the result is the expression graph of the robot's CRBA, bias, tip
// Jacobian and ABA, with every inertia and placement a constant, so the zeros that
// the structure makes known are folded away. CasADi writes the graphs as plain C
// (no CasADi at run time); Python compiles it and the engine calls it in place of
// the generic algorithms (cpp/spatial.cpp, GeneratedDynamics). The functions, all in
// Pinocchio's coordinates, dense column-major outputs:
//
//   rl_terms(q[nv], v[nv]) -> (M[nv x nv] symmetric, nle[nv], J[6 x nv] tip LOCAL_WORLD_ALIGNED,
//                              R[3 x 3], p[3] the tip's pose)                     of the gripping tree
//   rl_aba(q[nv], v[nv], tau[nv]) -> ddq[nv]                                      of the gripping tree
//   rl_aba_fixed(q[n], v[n], tau[n]) -> ddq[n]                                    of the welded tree
//
// Every function is made with CasADi's common subexpression elimination ("cse"): rl_terms runs three of
// Pinocchio's algorithms (CRBA, the bias, the frame Jacobian), each of which computes the joints' sin and cos
// again; merged, each is computed once. Merging identical operations on identical operands changes no result.
//
// The welded tree is generated with the weld at the origin: in zero gravity (the engine's, always)
// its joint accelerations do not depend on where the weld sits in the world.

#include <pinocchio/autodiff/casadi.hpp>

#include "model.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <map>
#include <string>
#include <vector>

namespace nb = nanobind;

namespace reactionless {

using SX = casadi::SX;
using ModelSX = ModelT<SX>;
using DataSX = DataT<SX>;
using VecSX = Eigen::Matrix<SX, Eigen::Dynamic, 1>;
using MatSX = Eigen::Matrix<SX, Eigen::Dynamic, Eigen::Dynamic>;

// Eigen's matrix of SX scalars -> one dense SX matrix (column-major, as the engine reads it).
template <class M>
static SX dense(const M &m) {
  SX out = SX::zeros(m.rows(), m.cols());
  for (Eigen::Index j = 0; j < m.cols(); ++j)
    for (Eigen::Index i = 0; i < m.rows(); ++i) out(i, j) = m(i, j);
  return SX::densify(out);
}

static VecSX entries(const SX &x) {
  VecSX v(x.size1());
  for (casadi_int i = 0; i < x.size1(); ++i) v[i] = x(i);
  return v;
}

static ModelSpec spec_of(const nb::dict &d) {
  ModelSpec s;
  s.parents = nb::cast<std::vector<int>>(d["parents"]);
  s.codes = nb::cast<std::vector<int>>(d["codes"]);
  s.axes = nb::cast<RowMat>(d["axes"]);
  s.rotations = nb::cast<RowMat>(d["rotations"]);
  s.translations = nb::cast<RowMat>(d["translations"]);
  s.masses = nb::cast<Vec>(d["masses"]);
  s.coms = nb::cast<RowMat>(d["coms"]);
  s.inertias = nb::cast<RowMat>(d["inertias"]);
  s.frame_joints = nb::cast<std::vector<int>>(d["frame_joints"]);
  s.frame_rotations = nb::cast<RowMat>(d["frame_rotations"]);
  s.frame_translations = nb::cast<RowMat>(d["frame_translations"]);
  return s;
}

// Every generated function's options (the comment at the top: common subexpressions merged).
static casadi::Dict function_options() { return casadi::Dict{{"cse", true}}; }

static casadi::Function terms_function(const Model &model, pin::FrameIndex tip) {
  const int nv = model.nv;
  ModelSX ms = model.cast<SX>();
  DataSX d(ms);
  const SX q = SX::sym("q", nv), v = SX::sym("v", nv);
  const VecSX qs = entries(q), vs = entries(v);
  pin::crba(ms, d, qs, pin::Convention::LOCAL);
  for (int j = 0; j < nv; ++j)
    for (int i = j + 1; i < nv; ++i) d.M(i, j) = d.M(j, i);  // CRBA fills the upper triangle
  pin::nonLinearEffects(ms, d, qs, vs);
  typename DataSX::Matrix6x J = DataSX::Matrix6x::Zero(6, nv);
  pin::computeFrameJacobian(ms, d, qs, tip, pin::LOCAL_WORLD_ALIGNED, J);
  const auto &pose = d.oMf[tip];
  return casadi::Function("rl_terms", {q, v},
                          {dense(d.M), dense(d.nle), dense(J), dense(pose.rotation()), dense(pose.translation())},
                          {"q", "v"}, {"M", "nle", "J", "R", "p"}, function_options());
}

static casadi::Function aba_function(const Model &model, const std::string &name) {
  const int nv = model.nv;
  ModelSX ms = model.cast<SX>();
  DataSX d(ms);
  const SX q = SX::sym("q", nv), v = SX::sym("v", nv), tau = SX::sym("tau", nv);
  pin::aba(ms, d, entries(q), entries(v), entries(tau), pin::Convention::LOCAL);
  return casadi::Function(name, {q, v, tau}, {dense(d.ddq)}, {"q", "v", "tau"}, {"ddq"}, function_options());
}

// Write the C source of `model`'s functions (and the welded tree's, unless `fixed` is None) to `path`;
// returns each function's number of instructions (the cost of one call, in scalar operations).
static std::map<std::string, long long> generate(const nb::dict &model_d, nb::object fixed_d, const std::string &path) {
  std::vector<pin::FrameIndex> frames, fixed_frames;
  const Model model = build_model(spec_of(model_d), frames);
  if (frames.size() < 2) throw std::invalid_argument("codegen: the gripping tree needs its grip and tip frames");
  std::vector<casadi::Function> fs = {terms_function(model, frames[1]), aba_function(model, "rl_aba")};
  if (!fixed_d.is_none()) {
    const Model fixed = build_model(spec_of(nb::cast<nb::dict>(fixed_d)), fixed_frames);
    fs.push_back(aba_function(fixed, "rl_aba_fixed"));
  }
  const auto slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "" : path.substr(0, slash + 1);
  const std::string file = slash == std::string::npos ? path : path.substr(slash + 1);
  casadi::CodeGenerator gen(file, casadi::Dict{{"with_header", false}, {"casadi_real", "double"},
                                               {"casadi_int", "long long int"}, {"verbose", false}});
  std::map<std::string, long long> ops;
  for (const auto &f : fs) {
    gen.add(f);
    ops[f.name()] = (long long)f.n_instructions();
  }
  gen.generate(dir);
  return ops;
}

}  // namespace reactionless

NB_MODULE(_codegen, m) {
  m.doc() = "C code of one robot's dynamics from Pinocchio on CasADi's SX (see reactionless.generated)";
  // the layout of the functions written here (names, inputs, outputs, options): reactionless.generated.VERSION,
  // which keys the cache, must be the same number, or the generator is not used
  m.attr("LAYOUT") = 3;
  m.def("generate", &reactionless::generate, nb::arg("model"), nb::arg("fixed").none(), nb::arg("path"),
        "Write the C source of the robot's rl_terms, rl_aba (and rl_aba_fixed) to `path`; {name: instructions}.");
}
