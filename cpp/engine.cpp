// reactionless._engine: the compiled simulation loop of one swing phase.
//
// A line-for-line port of reactionless.simulation.simulate_phase (the Python
// reference engine, which stays the readable specification and the test
// oracle) with the built-in controllers of reactionless.control and
// reactionless.singular, the computed-torque servo, the rigid and
// spring-damper plants, fixed-step RK4 and the outcome checks. Dynamics are
// Pinocchio's own algorithms (computeAllTerms, ABA with an external wrench,
// CRBA, frame Jacobians), used header-only from the pin wheel.
//
// Every step mirrors the Python operation order so the two engines agree to
// rounding (the tests ask 1e-9 relative on whole runs).

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <Eigen/Dense>
#include <Eigen/SVD>

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

namespace nb = nanobind;
namespace pin = pinocchio;

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec3 = Eigen::Vector3d;

constexpr int NX = 3;

// ------------------------------------------------------------------ model
struct BodySpec {
  double mass, inertia, length, com;
};

static pin::Inertia planar_inertia(double mass, double inertia, double com) {
  return pin::Inertia(mass, Vec3(com, 0.0, 0.0), Eigen::Matrix3d::Identity() * inertia);
}

// Mirrors dynamics._add_bodies / build_chain / fix_root.
static pin::FrameIndex add_bodies(pin::Model &model, pin::JointIndex jid, pin::FrameIndex fid,
                                  const std::vector<BodySpec> &bodies, const pin::Inertia &first_inertia) {
  const pin::SE3 eye = pin::SE3::Identity();
  if (jid > 0) {
    model.appendBodyToJoint(jid, first_inertia, eye);
    fid = model.addBodyFrame("body0", jid, eye, (int)fid);
  } else {
    pin::SE3 placement = model.frames[fid].placement;
    fid = model.addFrame(pin::Frame("body0", 0, fid, placement, pin::BODY), false);
  }
  double prev_length = bodies[0].length;
  for (size_t k = 1; k < bodies.size(); ++k) {
    pin::SE3 placement(Eigen::Matrix3d::Identity(), Vec3(prev_length, 0.0, 0.0));
    if (jid == 0) placement = model.frames[fid].placement * placement;
    jid = model.addJoint(jid, pin::JointModelRZ(), placement, "phi" + std::to_string(k));
    model.appendBodyToJoint(jid, planar_inertia(bodies[k].mass, bodies[k].inertia, bodies[k].com), eye);
    fid = model.addJointFrame(jid, (int)fid);
    fid = model.addBodyFrame("body" + std::to_string(k), jid, eye, (int)fid);
    prev_length = bodies[k].length;
  }
  pin::Frame tip("tip", jid, fid, pin::SE3(Eigen::Matrix3d::Identity(), Vec3(prev_length, 0.0, 0.0)), pin::OP_FRAME);
  return model.addFrame(tip, false);
}

static pin::FrameIndex build_chain(pin::Model &model, const std::vector<BodySpec> &bodies, double grip_mass,
                                   double grip_inertia, bool gripping) {
  model.gravity.setZero();
  const pin::SE3 eye = pin::SE3::Identity();
  pin::JointIndex jid = model.addJoint(0, pin::JointModelPX(), eye, "root_x");
  jid = model.addJoint(jid, pin::JointModelPY(), eye, "root_y");
  jid = model.addJoint(jid, pin::JointModelRZ(), eye, "root_theta");
  pin::FrameIndex fid = model.addJointFrame(jid, -1);
  const BodySpec &first = bodies[0];
  pin::Inertia inertia = gripping ? planar_inertia(grip_mass, grip_inertia, first.com)
                                  : planar_inertia(first.mass, first.inertia, first.com);
  return add_bodies(model, jid, fid, bodies, inertia);
}

static void build_fixed(pin::Model &model, const std::vector<BodySpec> &bodies, const Vec3 &root_pose) {
  model.gravity.setZero();
  Eigen::Matrix3d R;
  const double c = std::cos(root_pose[2]), s = std::sin(root_pose[2]);
  R << c, -s, 0, s, c, 0, 0, 0, 1;
  pin::SE3 grip(R, Vec3(root_pose[0], root_pose[1], 0.0));
  pin::FrameIndex fid = model.addFrame(pin::Frame("grip", 0, 0, grip, pin::OP_FRAME), false);
  const BodySpec &first = bodies[0];
  add_bodies(model, 0, fid, bodies, planar_inertia(first.mass, first.inertia, first.com));
}

// ------------------------------------------------------------------ numerics
#include "numerics.hpp"
using reactionless::pinv_and_prod;
using reactionless::prod_sv;

// singular.damped_pinv: variable damping near the smallest singular value.
static Mat damped_pinv(const Mat &J, double sigma0, double lambda_max, double *lam_out, double *prod) {
  Eigen::JacobiSVD<Mat> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vec &sv = svd.singularValues();
  const double s_min = sv.size() ? sv[sv.size() - 1] : 0.0;
  const double lam2 = s_min < sigma0 ? lambda_max * lambda_max * (1.0 - (s_min / sigma0) * (s_min / sigma0)) : 0.0;
  Vec inv(sv.size());
  for (int i = 0; i < sv.size(); ++i) {
    const double d = sv[i] * sv[i] + lam2;
    inv[i] = d > 1e-300 ? sv[i] / d : 0.0;
  }
  if (lam_out) *lam_out = std::sqrt(lam2);
  if (prod) *prod = sv.prod();
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

static double wrap_pi(double e) {
  // -((-e + pi) % (2 pi) - pi) with Python's floored modulo
  const double two_pi = 2.0 * M_PI;
  double x = -e + M_PI;
  double m = std::fmod(x, two_pi);
  if (m != 0.0 && (m < 0.0) != (two_pi < 0.0)) m += two_pi;
  return -(m - M_PI);
}

static Vec3 tip_error(const Vec3 &x_d, const Vec3 &x_h) {
  Vec3 e = x_d - x_h;
  e[2] = wrap_pi(e[2]);
  return e;
}

// ------------------------------------------------------------------ spec
enum Controller { PAPER = 0, NO_RNS = 1, DLS = 2, SR_TP = 3, W_GRADIENT = 4 };

struct PhaseSpec {
  // robot
  std::vector<std::tuple<double, double, double, double>> bodies;  // mass, inertia, length, com_from_proximal
  double grip_mass = 1000.0, grip_inertia = 1e9;
  bool gripping = true;
  int base_index = 0;
  // state
  Vec q0, v0;
  // plant
  bool rigid = true;
  Vec kp = Vec::Constant(3, 3000.0), kc = Vec::Constant(3, 3000.0), anchor = Vec::Zero(3);
  // trajectory (SwingTrajectory of an Ellipse)
  double a = 0, b = 0, psi = 0, rx = 0, ry = 0, theta1 = 0, theta2 = 0;
  double gamma0 = 0, gamma_f = 0, traj_duration = 1.0, traj_t0 = 0.0;
  // controller
  int controller = PAPER;
  bool reactionless = true;
  Mat K = Mat::Identity(3, 3);
  bool feedforward = false;
  double sigma0 = 0.02, lambda_max = 0.02, k_w = 20.0, h = 1e-6, max_rate = 0.2;
  // servo
  double kv = 50.0, km = 10.0;
  bool project = true;
  // axis
  Mat S = Mat::Zero(0, 3);
  Mat T = Mat::Identity(3, 3);
  // settings
  double dt = 1e-3;
  int N = 0;
  double t0 = 0.0;
  double max_joint_rate = 2.0 * M_PI, min_w = 0.0;
  Mat limits = Mat::Zero(0, 2);
  Vec grip_limits = Vec::Constant(3, std::numeric_limits<double>::infinity());
  // reach
  bool reach = false;
  Vec reach_target = Vec::Zero(3);
  double reach_pos_tol = 1e-3, reach_ang_tol = 0.0, reach_t_from = 0.0;
  int step_index = 0, root_flag = 0;
};

struct PhaseOut {
  int outcome = 0;  // 0 completed, 1 diverged, 2 target_not_reached (unused here), 3 detached
  std::string reason;
  bool reached = false;
  int samples = 0;
  double min_margin = 1.0;
  RowMat t, q, v, tau, phid_d, reaction_rigid, reaction_spring, reaction_axis, x_h, x_d, p_base, u, v_m, w;
};

struct Terms {
  Mat H_s, H_sm, H_m;
  Vec c_s, c_m;
  Mat J_m;
  Vec3 x_h;
  Eigen::Vector2d p_base;
};

static std::string fmt(const char *f, double a, double b = 0, double c = 0, double d = 0) {
  char buf[512];
  std::snprintf(buf, sizeof buf, f, a, b, c, d);
  return buf;
}

class Engine {
 public:
  explicit Engine(const PhaseSpec &spec) : sp(spec) {
    for (auto &b : sp.bodies) bodies.push_back({std::get<0>(b), std::get<1>(b), std::get<2>(b), std::get<3>(b)});
    n = (int)bodies.size() - 1;
    nv = NX + n;
    tip = build_chain(model, bodies, sp.grip_mass, sp.grip_inertia, sp.gripping);
    data = pin::Data(model);
    data_eval = pin::Data(model);
    data_plant = pin::Data(model);
    fext.assign(model.njoints, pin::Force::Zero());
    if (sp.rigid) {
      build_fixed(fixed, bodies, sp.q0.head<3>());
      fdata = pin::Data(fixed);
    }
    base_len = bodies[sp.base_index].length;
    J6 = Mat::Zero(6, nv);
  }

  // The dynamics at (q, v): CRBA, nonlinear effects (RNEA), joint Jacobians and
  // the tip frame; the same calls as dynamics.compute_terms.
  const Terms &compute_terms(const Vec &q, const Vec &v) {
    pin::crba(model, data, q, pin::Convention::LOCAL);
    pin::nonLinearEffects(model, data, q, v);
    pin::computeJointJacobians(model, data, q);
    pin::updateFramePlacement(model, data, tip);
    Mat &M = data.M;
    M.triangularView<Eigen::StrictlyLower>() = M.transpose().triangularView<Eigen::StrictlyLower>();
    J6.setZero();
    pin::getFrameJacobian(model, data, tip, pin::LOCAL_WORLD_ALIGNED, J6);
    Terms &t = terms_;
    t.H_s = M.topLeftCorner(NX, NX);
    t.H_sm = M.topRightCorner(NX, n);
    t.H_m = M.bottomRightCorner(n, n);
    t.c_s = data.nle.head(NX);
    t.c_m = data.nle.tail(n);
    if (t.J_m.rows() != 3 || t.J_m.cols() != n) t.J_m.resize(3, n);
    t.J_m.row(0) = J6.row(0).tail(n);
    t.J_m.row(1) = J6.row(1).tail(n);
    t.J_m.row(2) = J6.row(5).tail(n);
    const auto &p = data.oMf[tip].translation();
    t.x_h << p[0], p[1], q[2] + q.tail(n).sum();
    Vec3 pb = data.oMi[NX + sp.base_index].act(Vec3(0.5 * base_len, 0.0, 0.0));
    t.p_base << pb[0], pb[1];
    return t;
  }

  void coupling_and_jacobian(const Vec &q, Mat &H_sm, Mat &J_m) {
    pin::crba(model, data_eval, q, pin::Convention::LOCAL);
    H_sm = data_eval.M.topRightCorner(NX, n);
    Mat J(6, nv);
    J.setZero();
    pin::computeFrameJacobian(model, data_eval, q, tip, pin::LOCAL_WORLD_ALIGNED, J);
    J_m.resize(3, n);
    J_m.row(0) = J.row(0).tail(n);
    J_m.row(1) = J.row(1).tail(n);
    J_m.row(2) = J.row(5).tail(n);
  }

  // -- trajectory (trajectory.SwingTrajectory)
  void desired(double t, Vec3 &x_d, Vec3 &xd_d) const {
    double tau = (t - sp.traj_t0) / sp.traj_duration;
    tau = std::min(std::max(tau, 0.0), 1.0);
    const double th = sp.theta1 + tau * (sp.theta2 - sp.theta1);
    const double c = std::cos(th), s = std::sin(th);
    const double cp = std::cos(sp.psi), spp = std::sin(sp.psi);
    double ex = sp.a * c, ey = sp.b * s;
    x_d << cp * ex - spp * ey + sp.rx, spp * ex + cp * ey + sp.ry, sp.gamma0 + tau * (sp.gamma_f - sp.gamma0);
    const double inside = (t >= sp.traj_t0 && t <= sp.traj_t0 + sp.traj_duration) ? 1.0 : 0.0;
    const double rate = (sp.theta2 - sp.theta1) / sp.traj_duration;
    ex = -sp.a * s;
    ey = sp.b * c;
    xd_d << (cp * ex - spp * ey) * rate * inside, (spp * ex + cp * ey) * rate * inside,
        (sp.gamma_f - sp.gamma0) / sp.traj_duration * inside;
  }

  // -- controllers: phid_d, R, Hpinv, u, v, w
  struct Out {
    Vec phid_d;
    Mat Hhat, R, Hpinv;
    double u, v, w;
  };

  void reaction_null_space(const Mat &Hhat, Mat &R, Mat &Hpinv) {
    if (Hhat.rows() == 0) {
      R = Mat::Identity(n, n);
      Hpinv = Mat::Zero(n, 0);
      return;
    }
    Hpinv = pinv_and_prod(Hhat, 1e-12, nullptr);
    R = Mat::Identity(n, n) - Hpinv * Hhat;
  }

  Vec3 task_rate(const Vec3 &x_d, const Vec3 &xd_d, const Terms &t) const {
    Vec3 r = sp.K * tip_error(x_d, t.x_h);
    if (sp.feedforward) r = r + xd_d;
    return r;
  }

  Out control(const Terms &t, const Vec3 &x_d, const Vec3 &xd_d, const Vec &q) {
    // What every law shares: the projector the servo keeps and u, v. A law
    // sets phid_d and w, and overrides the rest where it differs.
    Out o;
    o.Hhat = sp.S * t.H_sm;
    reaction_null_space(o.Hhat, o.R, o.Hpinv);
    o.u = prod_sv(o.Hhat);
    o.v = prod_sv(t.J_m);  // as control._sqrt_det_gram: the product of the singular values
    const Mat &R = o.R;
    const Vec3 r = task_rate(x_d, xd_d, t);
    switch (sp.controller) {
      case PAPER: {
        Mat Jp = pinv_and_prod(t.J_m * R, 1e-15, &o.w);
        o.phid_d = R * (Jp * r);
        break;
      }
      case NO_RNS: {
        o.phid_d = pinv_and_prod(t.J_m, 1e-15, nullptr) * r;
        pinv_and_prod(t.J_m * R, 1e-15, &o.w);
        o.R = Mat::Identity(n, n);  // no constraint for the servo to keep
        o.Hpinv = Mat::Zero(n, 0);
        break;
      }
      case DLS:
      case W_GRADIENT: {
        const Mat J_tilde = t.J_m * R;
        double lam;
        Mat Js = damped_pinv(J_tilde, sp.sigma0, sp.lambda_max, &lam, &o.w);
        o.phid_d = R * (Js * r);
        if (sp.controller == W_GRADIENT && sp.k_w > 0) {
          Mat Jplus = pinv_and_prod(J_tilde, 1e-10, nullptr);
          Mat N2 = R - Jplus * J_tilde;
          Vec extra = sp.k_w * (N2 * w_gradient(t, q));
          const double norm = extra.cwiseAbs().maxCoeff();
          if (norm > sp.max_rate) extra *= sp.max_rate / norm;
          o.phid_d = o.phid_d + extra;
        }
        break;
      }
      case SR_TP: {
        double lam;
        Mat Js = damped_pinv(t.J_m, sp.sigma0, sp.lambda_max, &lam, &o.v);  // v from J_m's own SVD
        o.phid_d = R * (Js * r);
        pinv_and_prod(t.J_m * R, 1e-15, &o.w);
        break;
      }
      default:
        throw std::invalid_argument("unknown controller code");
    }
    return o;
  }

  double w_of(const Mat &H_sm, const Mat &J_m) {
    Mat R, Hpinv;
    reaction_null_space(sp.S * H_sm, R, Hpinv);
    double w;
    pinv_and_prod(J_m * R, 1e-15, &w);
    return w;
  }

  Vec w_gradient(const Terms &t, const Vec &q) {
    const double w0 = w_of(t.H_sm, t.J_m);
    Vec grad(n);
    Mat H_sm, J_m;
    for (int j = 0; j < n; ++j) {
      Vec qe = q;
      qe[NX + j] += sp.h;  // q[NX:] += dphi, dphi = h e_j
      coupling_and_jacobian(qe, H_sm, J_m);
      grad[j] = (w_of(H_sm, J_m) - w0) / sp.h;
    }
    return grad;
  }

  // -- servo (control.ComputedTorqueServo)
  Vec acceleration(const Terms &t, const Out &o, const Vec &phid) const {
    Vec phidd = sp.kv * (o.phid_d - phid);
    if (sp.reactionless && sp.project && o.Hhat.rows() > 0) {
      Vec drift = sp.S * t.c_s + sp.km * (o.Hhat * phid);
      phidd = o.R * phidd - o.Hpinv * drift;
    }
    return phidd;
  }

  Vec torque(const Terms &t, const Vec &phidd, const Vec3 *F_s) const {
    if (!F_s) return t.H_m * phidd + t.c_m;
    Mat rhs(NX, n + 2);
    rhs.leftCols(n) = t.H_sm;
    rhs.col(n) = t.c_s;
    rhs.col(n + 1) = *F_s;
    Mat X = t.H_s.partialPivLu().solve(rhs);
    Mat H_star = t.H_m - t.H_sm.transpose() * X.leftCols(n);
    Vec c_star = t.c_m - t.H_sm.transpose() * X.col(n);
    return H_star * phidd + c_star + t.H_sm.transpose() * X.col(n + 1);
  }

  // -- plants
  Vec3 spring_force(const Vec &q, const Vec &v) const {
    Vec3 F;
    for (int i = 0; i < 3; ++i) F[i] = -sp.kp[i] * (q[i] - sp.anchor[i]) - sp.kc[i] * v[i];
    return F;
  }

  Vec fd_spring(const Vec &q, const Vec &v, const Vec &tau, const Vec3 &F) {
    Vec tau_full = Vec::Zero(nv);
    tau_full.tail(n) = tau;
    const double c = std::cos(q[2]), s = std::sin(q[2]);
    fext[NX] = pin::Force(Vec3(c * F[0] + s * F[1], -s * F[0] + c * F[1], 0.0), Vec3(0.0, 0.0, F[2]));
    return pin::aba(model, data_plant, q, v, tau_full, fext, pin::Convention::LOCAL);
  }

  Vec fd_fixed(const Vec &phi, const Vec &phid, const Vec &tau) {
    return pin::aba(fixed, fdata, phi, phid, tau, pin::Convention::LOCAL);
  }

  Vec deriv(const Vec &y, const Vec &tau) {
    if (sp.rigid) {
      Vec d(2 * n);
      d.head(n) = y.tail(n);
      d.tail(n) = fd_fixed(y.head(n), y.tail(n), tau);
      return d;
    }
    Vec q = y.head(nv), v = y.tail(nv);
    Vec3 F = spring_force(q, v);
    Vec d(2 * nv);
    d.head(nv) = v;
    d.tail(nv) = fd_spring(q, v, tau, F);
    return d;
  }

  PhaseOut run() {
    PhaseOut out;
    const int N = sp.N, rows = N + 1;
    const int k_axes = (int)sp.S.rows();
    auto alloc = [&](RowMat &m, int cols) { m = RowMat::Zero(rows, cols); };
    alloc(out.t, 1); alloc(out.q, nv); alloc(out.v, nv); alloc(out.tau, n); alloc(out.phid_d, n);
    alloc(out.reaction_rigid, 3); alloc(out.reaction_spring, 3); alloc(out.reaction_axis, 1);
    alloc(out.x_h, 3); alloc(out.x_d, 3); alloc(out.p_base, 2); alloc(out.u, 1); alloc(out.v_m, 1); alloc(out.w, 1);
    const bool glim = std::isfinite(sp.grip_limits[0]) || std::isfinite(sp.grip_limits[1]) ||
                      std::isfinite(sp.grip_limits[2]);
    Vec y = sp.rigid ? Vec(2 * n) : Vec(2 * nv);
    if (sp.rigid) {
      y.head(n) = sp.q0.tail(n);
      y.tail(n) = sp.v0.tail(n);
    } else {
      y.head(nv) = sp.q0;
      y.tail(nv) = sp.v0;
    }
    int logged = 0;
    double min_margin = 1.0;
    for (int k = 0; k <= N; ++k) {
      const double t = sp.t0 + k * sp.dt;
      Vec q(nv), v(nv);
      if (sp.rigid) {
        q.head(NX) = sp.q0.head(NX);
        q.tail(n) = y.head(n);
        v.head(NX).setZero();
        v.tail(n) = y.tail(n);
      } else {
        q = y.head(nv);
        v = y.tail(nv);
      }
      if (!q.allFinite() || !v.allFinite()) {
        out.outcome = 1;
        out.reason = fmt("non-finite state at t = %.3f s", t);
        break;
      }
      const Terms &terms = compute_terms(q, v);
      Vec3 x_d, xd_d;
      desired(t, x_d, xd_d);
      Out o = control(terms, x_d, xd_d, q);
      Vec3 F_s;
      const Vec3 *Fp = nullptr;
      if (!sp.rigid) {
        F_s = spring_force(q, v);
        Fp = &F_s;
      }
      Vec phid = v.tail(n);
      Vec phidd_c = acceleration(terms, o, phid);
      Vec tau = torque(terms, phidd_c, Fp);
      if (!tau.allFinite() || !o.phid_d.allFinite()) {
        out.outcome = 1;
        out.reason = fmt("non-finite control at t = %.3f s (w = %.3g)", t, o.w);
        break;
      }
      // The acceleration at the sample, which the log needs, is also RK4's first stage.
      Vec a_full = sp.rigid ? fd_fixed(q.tail(n), phid, tau) : fd_spring(q, v, tau, F_s);
      Vec phidd = sp.rigid ? a_full : Vec(a_full.tail(n));
      Vec3 F_rigid = terms.H_sm * phidd + terms.c_s;
      out.t(k, 0) = t;
      out.q.row(k) = q.transpose();
      out.v.row(k) = v.transpose();
      out.tau.row(k) = tau.transpose();
      out.phid_d.row(k) = o.phid_d.transpose();
      Vec3 Rr = sp.T * F_rigid;
      out.reaction_rigid.row(k) = Rr.transpose();
      Vec3 Rs = Vec3::Zero();
      if (!sp.rigid) {
        Rs = sp.T * F_s;
        out.reaction_spring.row(k) = Rs.transpose();
      }
      out.reaction_axis(k, 0) = k_axes ? (sp.S * F_rigid).norm() : 0.0;
      out.x_h.row(k) = terms.x_h.transpose();
      out.x_d.row(k) = x_d.transpose();
      out.p_base.row(k) = terms.p_base.transpose();
      out.u(k, 0) = o.u;
      out.v_m(k, 0) = o.v;
      out.w(k, 0) = o.w;
      logged = k + 1;
      const double rate = phid.cwiseAbs().maxCoeff();
      const double cmd = o.phid_d.cwiseAbs().maxCoeff();
      if (rate > sp.max_joint_rate) {
        out.outcome = 1;
        out.reason = fmt("joint rate %.3g rad/s beyond the limit %.3g at t = %.3f s (w = %.3g)", rate,
                         sp.max_joint_rate, t, o.w);
        break;
      }
      if (cmd > sp.max_joint_rate) {
        out.outcome = 1;
        out.reason = fmt("commanded joint rate %.3g rad/s beyond the limit %.3g at t = %.3f s (w = %.3g)", cmd,
                         sp.max_joint_rate, t, o.w);
        break;
      }
      if (glim) {
        const Vec3 &Fg = sp.rigid ? Rr : Rs;
        const double l0 = std::abs(Fg[0]) / sp.grip_limits[0];
        const double l1 = std::max(0.0, -Fg[1]) / sp.grip_limits[1];
        const double l2 = std::abs(Fg[2]) / sp.grip_limits[2];
        min_margin = std::min(min_margin, 1.0 - std::max(l0, std::max(l1, l2)));
        if (std::abs(Fg[0]) > sp.grip_limits[0]) {
          out.outcome = 3;
          out.reason = fmt("tangential reaction %.4g N beyond the grip's %.4g N at t = %.3f s", std::abs(Fg[0]),
                           sp.grip_limits[0], t);
          break;
        }
        if (-Fg[1] > sp.grip_limits[1]) {
          out.outcome = 3;
          out.reason = fmt("pull-out force %.4g N beyond the grip's %.4g N at t = %.3f s", -Fg[1], sp.grip_limits[1], t);
          break;
        }
        if (std::abs(Fg[2]) > sp.grip_limits[2]) {
          out.outcome = 3;
          out.reason = fmt("moment %.4g N m beyond the grip's %.4g N m at t = %.3f s", std::abs(Fg[2]),
                           sp.grip_limits[2], t);
          break;
        }
      }
      if (o.w < sp.min_w) {
        out.outcome = 1;
        out.reason = fmt("w = %.3g below the floor %.3g at t = %.3f s", o.w, sp.min_w, t);
        break;
      }
      if (sp.limits.rows() == n) {
        bool bad = false;
        for (int j = 0; j < n; ++j) {
          const double p = q[NX + j];
          if (p < sp.limits(j, 0) || p > sp.limits(j, 1)) {
            out.outcome = 1;
            out.reason = "joint " + std::to_string(j + 1) + fmt(" at %.1f deg outside its limits at t = %.3f s",
                                                                p * 180.0 / M_PI, t);
            bad = true;
            break;
          }
        }
        if (bad) break;
      }
      if (sp.reach && t >= sp.reach_t_from - 1e-12) {
        Vec3 target = sp.reach_target;
        Vec3 e = tip_error(target, terms.x_h);
        if (std::hypot(e[0], e[1]) <= sp.reach_pos_tol && std::abs(e[2]) <= sp.reach_ang_tol) {
          out.reached = true;
          break;
        }
      }
      if (k == N) break;
      // RK4, zero-order hold on tau
      const double dt = sp.dt;
      Vec k1(y.size());
      if (sp.rigid) {
        k1.head(n) = y.tail(n);
        k1.tail(n) = a_full;
      } else {
        k1.head(nv) = y.tail(nv);
        k1.tail(nv) = a_full;
      }
      Vec k2 = deriv(y + 0.5 * dt * k1, tau);
      Vec k3 = deriv(y + 0.5 * dt * k2, tau);
      Vec k4 = deriv(y + dt * k3, tau);
      y = y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    out.samples = logged;
    out.min_margin = min_margin;
    auto trim = [&](RowMat &m) { m.conservativeResize(logged, m.cols()); };
    trim(out.t); trim(out.q); trim(out.v); trim(out.tau); trim(out.phid_d); trim(out.reaction_rigid);
    trim(out.reaction_spring); trim(out.reaction_axis); trim(out.x_h); trim(out.x_d); trim(out.p_base);
    trim(out.u); trim(out.v_m); trim(out.w);
    return out;
  }

  // The floor: only the Pinocchio calls one step of the spring plant needs
  // (CRBA, nonlinear effects, joint Jacobians and the tip frame once; ABA with
  // the grip wrench four times, for RK4).
  double floor_us(int steps) {
    Vec q = sp.q0, v = sp.v0, tau = Vec::Zero(n);
    Vec3 F(1.0, 2.0, 0.1);
    Mat J(6, nv);
    J.setZero();
    Vec acc = Vec::Zero(nv);
    auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i) {
      pin::crba(model, data, q, pin::Convention::LOCAL);
      pin::nonLinearEffects(model, data, q, v);
      pin::computeJointJacobians(model, data, q);
      pin::updateFramePlacement(model, data, tip);
      pin::getFrameJacobian(model, data, tip, pin::LOCAL_WORLD_ALIGNED, J);
      for (int s = 0; s < 4; ++s) acc += fd_spring(q, v, tau, F);
    }
    auto t1 = std::chrono::steady_clock::now();
    if (!acc.allFinite()) return -1.0;
    return std::chrono::duration<double, std::micro>(t1 - t0).count() / steps;
  }

  PhaseSpec sp;
  std::vector<BodySpec> bodies;
  int n = 0, nv = 0;
  pin::Model model, fixed;
  pin::Data data, data_eval, data_plant, fdata;
  pin::FrameIndex tip = 0;
  PINOCCHIO_ALIGNED_STD_VECTOR(pin::Force) fext;
  double base_len = 0.0;
  Mat J6;
  Terms terms_;
};

static PhaseOut simulate_phase(const PhaseSpec &spec) {
  if ((int)spec.bodies.size() < 2) throw std::invalid_argument("bodies: need at least two");
  const int nv = NX + (int)spec.bodies.size() - 1;
  if (spec.q0.size() != nv || spec.v0.size() != nv) throw std::invalid_argument("q0, v0: wrong size");
  if (spec.S.cols() != 3) throw std::invalid_argument("S: expected k x 3");
  nb::gil_scoped_release release;
  Engine e(spec);
  return e.run();
}

static double floor_us(const PhaseSpec &spec, int steps) {
  nb::gil_scoped_release release;
  Engine e(spec);
  return e.floor_us(steps);
}

namespace reactionless {
void bind_spatial(nb::module_ &m);  // spatial.cpp: the general core's loop and its stages
}

NB_MODULE(_engine, m) {
  m.doc() = "Compiled simulation loop of reactionless (see reactionless.fast and reactionless.sim.compiled)";
  reactionless::bind_spatial(m);
  nb::class_<PhaseSpec>(m, "PhaseSpec")
      .def(nb::init<>())
      .def_rw("bodies", &PhaseSpec::bodies)
      .def_rw("grip_mass", &PhaseSpec::grip_mass)
      .def_rw("grip_inertia", &PhaseSpec::grip_inertia)
      .def_rw("gripping", &PhaseSpec::gripping)
      .def_rw("base_index", &PhaseSpec::base_index)
      .def_rw("q0", &PhaseSpec::q0)
      .def_rw("v0", &PhaseSpec::v0)
      .def_rw("rigid", &PhaseSpec::rigid)
      .def_rw("kp", &PhaseSpec::kp)
      .def_rw("kc", &PhaseSpec::kc)
      .def_rw("anchor", &PhaseSpec::anchor)
      .def_rw("a", &PhaseSpec::a)
      .def_rw("b", &PhaseSpec::b)
      .def_rw("psi", &PhaseSpec::psi)
      .def_rw("rx", &PhaseSpec::rx)
      .def_rw("ry", &PhaseSpec::ry)
      .def_rw("theta1", &PhaseSpec::theta1)
      .def_rw("theta2", &PhaseSpec::theta2)
      .def_rw("gamma0", &PhaseSpec::gamma0)
      .def_rw("gamma_f", &PhaseSpec::gamma_f)
      .def_rw("traj_duration", &PhaseSpec::traj_duration)
      .def_rw("traj_t0", &PhaseSpec::traj_t0)
      .def_rw("controller", &PhaseSpec::controller)
      .def_rw("reactionless", &PhaseSpec::reactionless)
      .def_rw("K", &PhaseSpec::K)
      .def_rw("feedforward", &PhaseSpec::feedforward)
      .def_rw("sigma0", &PhaseSpec::sigma0)
      .def_rw("lambda_max", &PhaseSpec::lambda_max)
      .def_rw("k_w", &PhaseSpec::k_w)
      .def_rw("h", &PhaseSpec::h)
      .def_rw("max_rate", &PhaseSpec::max_rate)
      .def_rw("kv", &PhaseSpec::kv)
      .def_rw("km", &PhaseSpec::km)
      .def_rw("project", &PhaseSpec::project)
      .def_rw("S", &PhaseSpec::S)
      .def_rw("T", &PhaseSpec::T)
      .def_rw("dt", &PhaseSpec::dt)
      .def_rw("N", &PhaseSpec::N)
      .def_rw("t0", &PhaseSpec::t0)
      .def_rw("max_joint_rate", &PhaseSpec::max_joint_rate)
      .def_rw("min_w", &PhaseSpec::min_w)
      .def_rw("limits", &PhaseSpec::limits)
      .def_rw("grip_limits", &PhaseSpec::grip_limits)
      .def_rw("reach", &PhaseSpec::reach)
      .def_rw("reach_target", &PhaseSpec::reach_target)
      .def_rw("reach_pos_tol", &PhaseSpec::reach_pos_tol)
      .def_rw("reach_ang_tol", &PhaseSpec::reach_ang_tol)
      .def_rw("reach_t_from", &PhaseSpec::reach_t_from)
      .def_rw("step_index", &PhaseSpec::step_index)
      .def_rw("root_flag", &PhaseSpec::root_flag);
  nb::class_<PhaseOut>(m, "PhaseOut")
      .def_ro("outcome", &PhaseOut::outcome)
      .def_ro("reason", &PhaseOut::reason)
      .def_ro("reached", &PhaseOut::reached)
      .def_ro("samples", &PhaseOut::samples)
      .def_ro("min_margin", &PhaseOut::min_margin)
      .def_ro("t", &PhaseOut::t)
      .def_ro("q", &PhaseOut::q)
      .def_ro("v", &PhaseOut::v)
      .def_ro("tau", &PhaseOut::tau)
      .def_ro("phid_d", &PhaseOut::phid_d)
      .def_ro("reaction_rigid", &PhaseOut::reaction_rigid)
      .def_ro("reaction_spring", &PhaseOut::reaction_spring)
      .def_ro("reaction_axis", &PhaseOut::reaction_axis)
      .def_ro("x_h", &PhaseOut::x_h)
      .def_ro("x_d", &PhaseOut::x_d)
      .def_ro("p_base", &PhaseOut::p_base)
      .def_ro("u", &PhaseOut::u)
      .def_ro("v_m", &PhaseOut::v_m)
      .def_ro("w", &PhaseOut::w);
  m.def("simulate_phase", &simulate_phase, nb::arg("spec"), "Run one phase; see reactionless.fast.");
  m.def("floor_us", &floor_us, nb::arg("spec"), nb::arg("steps"),
        "Microseconds per step of Pinocchio's own calls for one spring-plant step (the floor).");
}
