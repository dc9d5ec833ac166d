// reactionless._engine, general part: one swing phase of any robot tree (reactionless.sim.phase).
//
// The model is the one Python built (reactionless.model.rooted), passed in as its
// joints, placements and inertias, and rebuilt here with Pinocchio's own API: no
// robot is described in C++. Every stage is bound on its own (terms, law, servo,
// desired pose, RK4 step) so that each is tested against its Python counterpart
// one call at a time; `run` chains them. Outcomes come back structured (a code
// and the sample where the run stopped); Python words the reason, once.

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/spatial.hpp>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "numerics.hpp"

namespace nb = nanobind;
namespace pin = pinocchio;

namespace reactionless {

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;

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

static Mat3 mat3(const RowMat &m, int k) {
  Mat3 R;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R(i, j) = m(k, 3 * i + j);
  return R;
}

static pin::Model build_model(const ModelSpec &s, std::vector<pin::FrameIndex> &frames) {
  pin::Model model;
  model.gravity.setZero();
  const int J = (int)s.parents.size();
  for (int k = 0; k < J; ++k) {
    const pin::SE3 placement(mat3(s.rotations, k), s.translations.row(k).transpose());
    const Vec3 axis = s.axes.row(k).transpose();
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

// The phase: the models (gripping, welded), the coordinate map, the swing, the law, the checks.
struct SpatialSpec {
  ModelSpec model, fixed;  // frames of `model`: 0 the supporting grip, 1 the tip
  int nx = 6;
  std::vector<int> order;
  Vec sign;  // Pinocchio coordinate nx + k = sign[k] * phi[order[k]]
  bool planar = false;
  std::vector<int> rows;  // task rows of the 6-D twist
  Mat S, surface;         // (k, nx), (3, 3)
  Vec x_s, phi0, phid0;
  // swing: the planar ellipse in the plane (origin, basis), SLERP from R0 by rotvec
  double a = 0, b = 0, psi = 0, rx = 0, ry = 0, theta1 = 0, theta2 = 0, traj_t0 = 0, traj_duration = 1;
  Vec origin = Vec::Zero(3), rotvec = Vec::Zero(3);
  Mat basis = Mat::Identity(3, 3), R0 = Mat::Identity(3, 3);
  // law and servo
  bool reactionless = true, feedforward = false, project = true;
  Mat K;
  double kv = 50.0, km = 10.0;
  // integration and checks
  double dt = 1e-3, t0 = 0.0, max_joint_rate = 2.0 * M_PI, min_w = 0.0;
  int N = 0;
  Mat limits = Mat::Zero(0, 2);
};

struct Terms {
  Mat H, J;  // (nv, nv), (6, nv): canonical order; J: the tip's twist, world axes
  Vec c;
  Mat3 tip_R;
  Vec3 tip_p;
};

struct LawOut {
  Vec phid_d;
  Mat Hhat, R, Hpinv;
  double u = 1, v = 1, w = 1;
};

// outcome codes (Python words them: reactionless.sim.compiled)
enum { COMPLETED = 0, NONFINITE_STATE = 1, NONFINITE_CONTROL = 2, CHECK_FAILED = 3 };

struct SpatialOut {
  int code = COMPLETED, samples = 0;
  RowMat t, phi, phid, tau, phid_d, reaction, reaction_world, reaction_axis, tip_position, tip_rotation,
      desired_position, desired_rotation, u, v_m, w;
};

class SpatialEngine {
 public:
  explicit SpatialEngine(const SpatialSpec &spec) : sp(spec) {
    model = build_model(sp.model, frames);
    fixed = build_model(sp.fixed, fixed_frames);
    data = pin::Data(model);
    data_root = pin::Data(model);
    fdata = pin::Data(fixed);
    n = (int)sp.order.size();
    nx = sp.nx;
    nv = nx + n;
    T = Mat::Zero(nv, nv);
    T.topLeftCorner(nx, nx).setIdentity();
    for (int k = 0; k < n; ++k) T(nx + k, nx + sp.order[k]) = sp.sign[k];
    // fixed model: welded at the grip, joints in its own depth-first order (same as `model` after the root)
    Vec q = to_pin(full(sp.x_s, Vec::Zero(n)));
    J6 = Mat::Zero(6, nv);
    pin::computeFrameJacobian(model, data_root, q, frames[0], pin::LOCAL_WORLD_ALIGNED, J6);
    J_root = rows_of(J6 * T).leftCols(nx);
    if (sp.planar) {
      Mat R3 = Mat::Zero(3, 3);
      R3.topLeftCorner(2, 2) = sp.surface.topLeftCorner(2, 2).transpose();
      R3(2, 2) = 1.0;
      surfaceT = R3;
    } else {
      surfaceT = Mat::Zero(6, 6);
      surfaceT.topLeftCorner(3, 3) = sp.surface.transpose();
      surfaceT.bottomRightCorner(3, 3) = sp.surface.transpose();
    }
  }

  Vec full(const Vec &root, const Vec &joints) const {
    Vec x(nv);
    x << root, joints;
    return x;
  }
  Vec to_pin(const Vec &x) const { return T * x; }
  Vec from_pin(const Vec &y) const { return T.transpose() * y; }
  Mat rows_of(const Mat &J) const {
    if (!sp.planar) return J;
    Mat out(3, J.cols());
    out.row(0) = J.row(0);
    out.row(1) = J.row(1);
    out.row(2) = J.row(5);
    return out;
  }

  // Stage: dynamics (reactionless.model.rooted.compute_terms), canonical order.
  const Terms &terms(const Vec &q, const Vec &v) {
    const Vec qp = to_pin(q), vp = to_pin(v);
    pin::crba(model, data, qp, pin::Convention::LOCAL);
    Mat &M = data.M;
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
    pin::nonLinearEffects(model, data, qp, vp);
    J6.setZero();
    pin::computeFrameJacobian(model, data, qp, frames[1], pin::LOCAL_WORLD_ALIGNED, J6);
    tr.H = T.transpose() * M * T;
    tr.c = T.transpose() * data.nle;
    tr.J = J6 * T;
    tr.tip_R = data.oMf[frames[1]].rotation();
    tr.tip_p = data.oMf[frames[1]].translation();
    return tr;
  }

  // Stage: joint accelerations with the supporting gripper held (ABA on the welded tree).
  Vec fixed_accel(const Vec &phi, const Vec &phid, const Vec &tau) {
    Vec qp(n), vp(n), tp(n);
    for (int k = 0; k < n; ++k) {
      qp[k] = sp.sign[k] * phi[sp.order[k]];
      vp[k] = sp.sign[k] * phid[sp.order[k]];
      tp[k] = sp.sign[k] * tau[sp.order[k]];
    }
    pin::aba(fixed, fdata, qp, vp, tp, pin::Convention::LOCAL);
    Vec a(n);
    for (int k = 0; k < n; ++k) a[sp.order[k]] = sp.sign[k] * fdata.ddq[k];
    return a;
  }

  // Stage: desired pose and twist (reactionless.plan.swing.SpatialSwing).
  void desired(double t, Vec3 &p, Mat3 &R, Vec6 &twist) const {
    double s = (t - sp.traj_t0) / sp.traj_duration;
    s = std::min(std::max(s, 0.0), 1.0);
    const double th = sp.theta1 + s * (sp.theta2 - sp.theta1);
    const double c = std::cos(th), sn = std::sin(th), cp = std::cos(sp.psi), spp = std::sin(sp.psi);
    double ex = sp.a * c, ey = sp.b * sn;
    const double u = cp * ex - spp * ey + sp.rx, w = spp * ex + cp * ey + sp.ry;
    p = sp.origin + sp.basis.col(0) * u + sp.basis.col(1) * w;
    const Vec3 rv = sp.rotvec;
    R = sp.R0 * pin::exp3(Vec3(s * rv));
    const bool inside = t >= sp.traj_t0 && t <= sp.traj_t0 + sp.traj_duration;
    const double rate = (sp.theta2 - sp.theta1) / sp.traj_duration;
    ex = -sp.a * sn;
    ey = sp.b * c;
    const double du = inside ? (cp * ex - spp * ey) * rate : 0.0, dw = inside ? (spp * ex + cp * ey) * rate : 0.0;
    twist.head<3>() = sp.basis.col(0) * du + sp.basis.col(1) * dw;
    twist.tail<3>() = inside ? Vec3(sp.R0 * rv / sp.traj_duration) : Vec3::Zero();
  }

  // Stage: the law (control.TaskPriorityRNS / NoReactionless) from the terms' blocks.
  LawOut law(const Mat &H_sm, const Mat &J_m, const Vec &e, const Vec &xd_d) const {
    LawOut o;
    o.Hhat = sp.S * H_sm;
    const int m = (int)n;
    if (o.Hhat.rows() == 0) {
      o.R = Mat::Identity(m, m);
      o.Hpinv = Mat::Zero(m, 0);
    } else {
      o.Hpinv = pinv_and_prod(o.Hhat, 1e-12, nullptr);
      o.R = Mat::Identity(m, m) - o.Hpinv * o.Hhat;
    }
    Vec r = sp.K * e;
    if (sp.feedforward) r += xd_d;
    o.u = prod_sv(o.Hhat);
    o.v = prod_sv(J_m);
    if (sp.reactionless) {
      Mat Jp = pinv_and_prod(J_m * o.R, 1e-15, &o.w);
      o.phid_d = o.R * (Jp * r);
    } else {
      o.phid_d = pinv_and_prod(J_m, 1e-15, nullptr) * r;
      pinv_and_prod(J_m * o.R, 1e-15, &o.w);
      o.R = Mat::Identity(m, m);
      o.Hpinv = Mat::Zero(m, 0);
    }
    return o;
  }

  // Stage: the servo (control.ComputedTorqueServo with a rigid grip): phidd and tau.
  std::tuple<Vec, Vec> servo(const Terms &t, const LawOut &o, const Vec &phid) const {
    Vec phidd = sp.kv * (o.phid_d - phid);
    const Mat H_sm = t.H.topRightCorner(nx, n);
    if (sp.reactionless && sp.project && o.Hhat.rows()) {
      const Vec drift = sp.S * t.c.head(nx) + sp.km * (o.Hhat * phid);
      phidd = o.R * phidd - o.Hpinv * drift;
    }
    const Vec tau = t.H.bottomRightCorner(n, n) * phidd + t.c.tail(n);
    return {phidd, tau};
  }

  // Stage: one RK4 step of the held plant, state y = [phi, phid], torque held.
  Vec step(const Vec &y, const Vec &tau) {
    auto f = [&](const Vec &z) {
      Vec d(2 * n);
      d << z.tail(n), fixed_accel(z.head(n), z.tail(n), tau);
      return d;
    };
    const double h = sp.dt;
    const Vec k1 = f(y), k2 = f(y + 0.5 * h * k1), k3 = f(y + 0.5 * h * k2), k4 = f(y + h * k3);
    return y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }

  Vec pose_error(const Vec3 &p_d, const Mat3 &R_d, const Vec3 &p_h, const Mat3 &R_h) const {
    Vec6 e6;
    e6.head<3>() = p_d - p_h;
    e6.tail<3>() = pin::log3(Mat3(R_d * R_h.transpose()));
    Vec e(sp.rows.size());
    for (size_t i = 0; i < sp.rows.size(); ++i) e[i] = e6[sp.rows[i]];
    return e;
  }

  Mat task_rows(const Mat &J) const {
    Mat out(sp.rows.size(), J.cols());
    for (size_t i = 0; i < sp.rows.size(); ++i) out.row(i) = J.row(sp.rows[i]);
    return out;
  }

  bool checks_fail(const Vec &phid, const Vec &phid_d, double w, const Vec &phi) const {
    if (phid.cwiseAbs().maxCoeff() > sp.max_joint_rate) return true;
    if (phid_d.cwiseAbs().maxCoeff() > sp.max_joint_rate) return true;
    if (w < sp.min_w) return true;
    for (int j = 0; j < sp.limits.rows(); ++j)
      if (phi[j] < sp.limits(j, 0) || phi[j] > sp.limits(j, 1)) return true;
    return false;
  }

  SpatialOut run() {
    SpatialOut out;
    const int N = sp.N + 1;
    auto z = [&](RowMat &m, int cols) { m = RowMat::Zero(N, cols); };
    z(out.t, 1); z(out.phi, n); z(out.phid, n); z(out.tau, n); z(out.phid_d, n); z(out.reaction, nx);
    z(out.reaction_world, 6); z(out.reaction_axis, 1); z(out.tip_position, 3); z(out.tip_rotation, 9);
    z(out.desired_position, 3); z(out.desired_rotation, 9); z(out.u, 1); z(out.v_m, 1); z(out.w, 1);
    Vec y(2 * n);
    y << sp.phi0, sp.phid0;
    for (int k = 0; k < N; ++k) {
      const double t = sp.t0 + k * sp.dt;
      const Vec phi = y.head(n), phid = y.tail(n);
      if (!phi.allFinite() || !phid.allFinite()) {
        out.code = NONFINITE_STATE;
        out.t(k, 0) = t;
        break;
      }
      const Terms &tm = terms(full(sp.x_s, phi), full(Vec::Zero(nx), phid));
      const Mat H_sm = tm.H.topRightCorner(nx, n);
      const Mat J_full = rows_of(tm.J).rightCols(n);
      const Mat J_m = sp.planar ? J_full : task_rows(J_full);
      Vec3 p_d;
      Mat3 R_d;
      Vec6 twist;
      desired(t, p_d, R_d, twist);
      const Vec e = pose_error(p_d, R_d, tm.tip_p, tm.tip_R);
      Vec xd_d(sp.rows.size());
      for (size_t i = 0; i < sp.rows.size(); ++i) xd_d[i] = twist[sp.rows[i]];
      const LawOut o = law(H_sm, J_m, e, xd_d);
      auto [phidd_c, tau] = servo(tm, o, phid);
      if (!tau.allFinite() || !o.phid_d.allFinite()) {
        out.code = NONFINITE_CONTROL;
        out.t(k, 0) = t;
        out.w(k, 0) = o.w;
        break;
      }
      const Vec phidd = fixed_accel(phi, phid, tau);
      const Vec F = H_sm * phidd + tm.c.head(nx);
      const Vec W = J_root.transpose().partialPivLu().solve(F);
      Vec6 W6;
      if (sp.planar) W6 << W[0], W[1], 0.0, 0.0, 0.0, W[2];
      else W6 = W;
      Vec comp;
      if (sp.planar) {
        const Vec3 f = sp.surface.transpose() * W6.head<3>(), m = sp.surface.transpose() * W6.tail<3>();
        comp = Vec3(f[0], f[1], m[2]);
      } else {
        comp = surfaceT * W6;
      }
      out.t(k, 0) = t;
      out.phi.row(k) = phi;
      out.phid.row(k) = phid;
      out.tau.row(k) = tau;
      out.phid_d.row(k) = o.phid_d;
      out.reaction.row(k) = comp;
      out.reaction_world.row(k) = W6;
      out.reaction_axis(k, 0) = sp.S.rows() ? (sp.S * F).norm() : 0.0;
      out.tip_position.row(k) = tm.tip_p;
      out.desired_position.row(k) = p_d;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
          out.tip_rotation(k, 3 * i + j) = tm.tip_R(i, j);
          out.desired_rotation(k, 3 * i + j) = R_d(i, j);
        }
      out.u(k, 0) = o.u;
      out.v_m(k, 0) = o.v;
      out.w(k, 0) = o.w;
      out.samples = k + 1;
      if (checks_fail(phid, o.phid_d, o.w, phi)) {
        out.code = CHECK_FAILED;
        break;
      }
      if (k == N - 1) break;
      y = step(y, tau);
    }
    return out;
  }

  // The floor: Pinocchio's own calls that one step needs (CRBA, bias, the tip Jacobian, four ABA of the held
  // plant) and nothing else, in microseconds per step.
  double floor_us(int steps) {
    const Vec q = to_pin(full(sp.x_s, sp.phi0)), v = to_pin(full(Vec::Zero(nx), sp.phid0));
    Vec qf(n), vf(n), tf = Vec::Constant(n, 1e-3);
    for (int k = 0; k < n; ++k) {
      qf[k] = sp.sign[k] * sp.phi0[sp.order[k]];
      vf[k] = sp.sign[k] * sp.phid0[sp.order[k]];
    }
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i) {
      pin::crba(model, data, q, pin::Convention::LOCAL);
      pin::nonLinearEffects(model, data, q, v);
      pin::computeFrameJacobian(model, data, q, frames[1], pin::LOCAL_WORLD_ALIGNED, J6);
      for (int s = 0; s < 4; ++s) pin::aba(fixed, fdata, qf, vf, tf, pin::Convention::LOCAL);
    }
    const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    return us / steps;
  }

  SpatialSpec sp;
  pin::Model model, fixed;
  pin::Data data, data_root, fdata;
  std::vector<pin::FrameIndex> frames, fixed_frames;
  int n = 0, nx = 6, nv = 6;
  Mat T, J6, J_root, surfaceT;
  Terms tr;
};

void bind_spatial(nb::module_ &m) {
  nb::class_<ModelSpec>(m, "ModelSpec")
      .def(nb::init<>())
      .def_rw("parents", &ModelSpec::parents)
      .def_rw("codes", &ModelSpec::codes)
      .def_rw("axes", &ModelSpec::axes)
      .def_rw("rotations", &ModelSpec::rotations)
      .def_rw("translations", &ModelSpec::translations)
      .def_rw("masses", &ModelSpec::masses)
      .def_rw("coms", &ModelSpec::coms)
      .def_rw("inertias", &ModelSpec::inertias)
      .def_rw("frame_joints", &ModelSpec::frame_joints)
      .def_rw("frame_rotations", &ModelSpec::frame_rotations)
      .def_rw("frame_translations", &ModelSpec::frame_translations);
  nb::class_<SpatialSpec>(m, "SpatialSpec")
      .def(nb::init<>())
      .def_rw("model", &SpatialSpec::model)
      .def_rw("fixed", &SpatialSpec::fixed)
      .def_rw("nx", &SpatialSpec::nx)
      .def_rw("order", &SpatialSpec::order)
      .def_rw("sign", &SpatialSpec::sign)
      .def_rw("planar", &SpatialSpec::planar)
      .def_rw("rows", &SpatialSpec::rows)
      .def_rw("S", &SpatialSpec::S)
      .def_rw("surface", &SpatialSpec::surface)
      .def_rw("x_s", &SpatialSpec::x_s)
      .def_rw("phi0", &SpatialSpec::phi0)
      .def_rw("phid0", &SpatialSpec::phid0)
      .def_rw("a", &SpatialSpec::a)
      .def_rw("b", &SpatialSpec::b)
      .def_rw("psi", &SpatialSpec::psi)
      .def_rw("rx", &SpatialSpec::rx)
      .def_rw("ry", &SpatialSpec::ry)
      .def_rw("theta1", &SpatialSpec::theta1)
      .def_rw("theta2", &SpatialSpec::theta2)
      .def_rw("traj_t0", &SpatialSpec::traj_t0)
      .def_rw("traj_duration", &SpatialSpec::traj_duration)
      .def_rw("origin", &SpatialSpec::origin)
      .def_rw("rotvec", &SpatialSpec::rotvec)
      .def_rw("basis", &SpatialSpec::basis)
      .def_rw("R0", &SpatialSpec::R0)
      .def_rw("reactionless", &SpatialSpec::reactionless)
      .def_rw("feedforward", &SpatialSpec::feedforward)
      .def_rw("project", &SpatialSpec::project)
      .def_rw("K", &SpatialSpec::K)
      .def_rw("kv", &SpatialSpec::kv)
      .def_rw("km", &SpatialSpec::km)
      .def_rw("dt", &SpatialSpec::dt)
      .def_rw("t0", &SpatialSpec::t0)
      .def_rw("max_joint_rate", &SpatialSpec::max_joint_rate)
      .def_rw("min_w", &SpatialSpec::min_w)
      .def_rw("N", &SpatialSpec::N)
      .def_rw("limits", &SpatialSpec::limits);
  nb::class_<SpatialOut>(m, "SpatialOut")
      .def_ro("code", &SpatialOut::code)
      .def_ro("samples", &SpatialOut::samples)
      .def_ro("t", &SpatialOut::t)
      .def_ro("phi", &SpatialOut::phi)
      .def_ro("phid", &SpatialOut::phid)
      .def_ro("tau", &SpatialOut::tau)
      .def_ro("phid_d", &SpatialOut::phid_d)
      .def_ro("reaction", &SpatialOut::reaction)
      .def_ro("reaction_world", &SpatialOut::reaction_world)
      .def_ro("reaction_axis", &SpatialOut::reaction_axis)
      .def_ro("tip_position", &SpatialOut::tip_position)
      .def_ro("tip_rotation", &SpatialOut::tip_rotation)
      .def_ro("desired_position", &SpatialOut::desired_position)
      .def_ro("desired_rotation", &SpatialOut::desired_rotation)
      .def_ro("u", &SpatialOut::u)
      .def_ro("v_m", &SpatialOut::v_m)
      .def_ro("w", &SpatialOut::w);
  nb::class_<SpatialEngine>(m, "SpatialEngine")
      .def(nb::init<const SpatialSpec &>(), nb::arg("spec"))
      .def("terms", [](SpatialEngine &e, const Vec &q, const Vec &v) {
        const Terms &t = e.terms(q, v);
        return std::make_tuple(t.H, t.c, e.rows_of(t.J), Mat(t.tip_R), Vec(t.tip_p));
      }, nb::arg("q"), nb::arg("v"), "Stage: (H, c, J_tip, tip R, tip p), canonical order.")
      .def("fixed_accel", &SpatialEngine::fixed_accel, nb::arg("phi"), nb::arg("phid"), nb::arg("tau"),
           "Stage: joint accelerations, the gripper held.")
      .def("desired", [](const SpatialEngine &e, double t) {
        Vec3 p;
        Mat3 R;
        Vec6 tw;
        e.desired(t, p, R, tw);
        return std::make_tuple(Vec(p), Mat(R), Vec(tw));
      }, nb::arg("t"), "Stage: desired (p, R, twist).")
      .def("law", [](const SpatialEngine &e, const Mat &H_sm, const Mat &J_m, const Vec &err, const Vec &xd_d) {
        const LawOut o = e.law(H_sm, J_m, err, xd_d);
        return std::make_tuple(o.phid_d, o.R, o.Hpinv, o.u, o.v, o.w);
      }, nb::arg("H_sm"), nb::arg("J_m"), nb::arg("error"), nb::arg("xd_d"),
           "Stage: (phid_d, R_rns, Hhat^+, u, v, w).")
      .def("servo", [](SpatialEngine &e, const Vec &q, const Vec &v, const Mat &H_sm, const Mat &J_m, const Vec &err,
                       const Vec &xd_d) {
        const Terms &t = e.terms(q, v);
        const LawOut o = e.law(H_sm, J_m, err, xd_d);
        return e.servo(t, o, v.tail(e.n));
      }, nb::arg("q"), nb::arg("v"), nb::arg("H_sm"), nb::arg("J_m"), nb::arg("error"), nb::arg("xd_d"),
           "Stage: (phidd, tau) of the servo after the law at (q, v).")
      .def("step", &SpatialEngine::step, nb::arg("y"), nb::arg("tau"), "Stage: one RK4 step of [phi, phid].")
      .def("run", &SpatialEngine::run, "The whole phase.")
      .def("floor_us", &SpatialEngine::floor_us, nb::arg("steps"),
           "Microseconds per step of Pinocchio's own calls for one step (the floor).");
}

}  // namespace reactionless
