// reactionless._engine: the compiled loop of one swing phase of any robot tree (reactionless.sim.phase).
//
// The model is the one Python built (reactionless.model.rooted), passed in as its
// joints, placements and inertias, and rebuilt here with Pinocchio's own API: no
// robot is described in C++. Every stage is bound on its own (terms, law, servo,
// desired pose, the plants' accelerations, RK4 steps) so that each is tested
// against its Python counterpart one call at a time; `run` chains them. Outcomes
// come back structured (a code and the sample where the run stopped); Python
// words the reason, once. The supporting gripper is held rigidly (the joints are
// integrated, ABA on the tree welded at the grip) or floats on the spring-damper
// of eq. 24 (the whole tree is integrated, ABA with the spring's generalised
// force on the root coordinates), as in the Python loop. The laws are the registry's
// built-in ones (reactionless.laws, by their codes): eq. 13, the baseline without
// reactionless control, and the three singularity-robust laws of reactionless.singular.
//
// Cost: a step is meant to cost little more than Pinocchio's own calls (CRBA, the
// bias, the tip Jacobian, four ABA: `floor_us`; w-gradient adds, per joint, a CRBA, a tip
// Jacobian at the perturbed joints and two small decompositions). So the step allocates nothing
// (every work array is a member, sized once), Pinocchio's joint order is mapped
// to the canonical one by index and sign (no permutation matrix products), the
// held grip's root Jacobian is factored once, the first RK4 stage is the ABA the
// log already needs, and the singular value decompositions are one-sided Jacobi
// (SmallSVD below), one per matrix, each giving its pseudo-inverse and its
// product of singular values. The paper's law skips the SVDs of J_m and J~ where
// it is safe: a Cholesky factor of J J^T (SmallChol) gives the product and J~^+,
// while J~'s smallest singular value is provably at least dls's sigma0 and the
// condition number is small (normal_ok); near a singularity it takes the SVD.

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
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <dlfcn.h>

#include "qp_solve.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "model.hpp"
#include "numerics.hpp"

namespace nb = nanobind;
namespace pin = pinocchio;

namespace reactionless {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6>;  // at most 6 x 6, on the stack
using Vec6d = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1>;
using CRef = Eigen::Ref<const Vec>;
using MRef = Eigen::Ref<const Mat>;

// The singular value decomposition of a small matrix A (m x n) by one-sided (Hestenes) Jacobi:
// the rows of A (of A^T if A is tall) are rotated in pairs until they are orthogonal to
// working precision. For a wide A, U^T A = B with orthogonal rows, so sigma_i = |B_i|,
// A = U B = U Sigma V^T with V = B^T Sigma^-1, and A^+ = B^T Sigma^-2 U^T; a tall A is the
// same on A^T. The singular values are those of a matrix within a few ulps of A (the method
// is backward stable, as LAPACK's SVD that numpy calls), so their product (u, v, w) and the
// pseudo-inverse keep numpy's meaning and, in normal conditions, its digits to ~1e-15.
// Cost: the pairs are taken in round-robin order, so that the pairs of one round are disjoint
// and their rotations' square roots and divisions overlap; the rows' squared norms are updated
// with each rotation (a' = a - t c, b' = b + t c) and recomputed every sweep; columns of A that
// are exactly zero (joints off the tip's path) are left out, as they stay zero. The work arrays
// are members: a decomposition of the same size allocates nothing.
class SmallSVD {
 public:
  void compute(const MRef &A, bool with_u) {
    m = (int)A.rows();
    n = (int)A.cols();
    tall = m > n;
    has_u = with_u;
    cols.clear();
    if (tall) {
      B = A.transpose();
    } else {
      for (int j = 0; j < n; ++j)
        if (!(A.col(j).array() == 0.0).all()) cols.push_back(j);
      if ((int)cols.size() == n) {
        cols.clear();
        B = A;
      } else {
        B.resize(m, (int)cols.size());
        for (int jj = 0; jj < (int)cols.size(); ++jj) B.col(jj) = A.col(cols[jj]);
      }
    }
    const int p = (int)B.rows(), q = (int)B.cols();
    if (with_u) U.setIdentity(p, p);
    s.resize(p);
    nrm.resize(p);
    if (p != scheduled) schedule(p);
    if (p == 0 || q == 0) {
      s.setZero();
      smax = 0.0;
      return;
    }
    const double tol = std::max(p, q) * std::numeric_limits<double>::epsilon(), tol2 = tol * tol;
    const int half = (int)(pairs.size() / (2 * rounds));
    for (int sweep = 0; sweep < 60; ++sweep) {
      for (int i = 0; i < p; ++i) nrm[i] = B.row(i).squaredNorm();
      bool rotated = false;
      for (int r = 0; r < rounds; ++r) {
        const int *pr = &pairs[2 * half * r];
        double cs[4], sn[4], tc[4];
        bool go[4];
        for (int h = 0; h < half; ++h) {  // the rotations of the round (independent: disjoint rows)
          const int i = pr[2 * h], j = pr[2 * h + 1];
          go[h] = false;
          if (i < 0) continue;
          const double a = nrm[i], b = nrm[j], c = B.row(i).dot(B.row(j));
          if (!(c * c > tol2 * a * b)) continue;
          // the rotation (cs, sn) that makes the two rows orthogonal, the smaller angle:
          // t = tan = sign(d) 2 c / (|d| + sqrt(d^2 + 4 c^2)), d = b - a
          const double d = b - a;
          const double t = std::copysign(1.0, d) * 2.0 * c / (std::abs(d) + std::sqrt(d * d + 4.0 * c * c));
          go[h] = true;
          cs[h] = 1.0 / std::sqrt(1.0 + t * t);
          sn[h] = cs[h] * t;
          tc[h] = t * c;
        }
        for (int h = 0; h < half; ++h) {
          if (!go[h]) continue;
          rotated = true;
          const int i = pr[2 * h], j = pr[2 * h + 1];
          rotate(B.row(i).data(), B.row(j).data(), q, cs[h], sn[h]);
          if (with_u) rotate(U.col(i).data(), U.col(j).data(), p, cs[h], sn[h]);
          const double a = nrm[i] - tc[h], b = nrm[j] + tc[h];  // one of them drops: if by much, recompute
          nrm[i] = a > 0.01 * nrm[i] ? a : B.row(i).squaredNorm();
          nrm[j] = b > 0.01 * nrm[j] ? b : B.row(j).squaredNorm();
        }
      }
      if (!rotated) break;
    }
    for (int i = 0; i < p; ++i) s[i] = B.row(i).norm();
    smax = s.maxCoeff();
  }

  // The product of the singular values (min(m, n) of them; 1 for an empty matrix).
  double product() const {
    double prod = 1.0;
    for (int i = 0; i < s.size(); ++i) prod *= s[i];
    return prod;
  }

  // x = A^+ r with numpy's rule: singular values <= rcond * the largest are dropped.
  void solve(const CRef &r, double rcond, Vec &x) {
    weights(rcond);
    apply(r, x);
  }

  // x = A^# r with the variable-damping inverse of reactionless.singular.damped_pinv:
  // A^# = sum_i s_i / (s_i^2 + lam^2) v_i u_i^T, lam^2 = lambda_max^2 (1 - (s_min / sigma0)^2) when
  // s_min < sigma0, else 0; a term whose s_i^2 + lam^2 is not above 1e-300 is dropped. As v_i = B_i^T / s_i,
  // the weight of B's row i is 1 / (s_i^2 + lam^2). Returns lam. (The values are unsorted: s_min by minCoeff.)
  double damped_solve(const CRef &r, double sigma0, double lambda_max, Vec &x) {
    if (!has_u) throw std::logic_error("SmallSVD: the damped inverse needs U (compute(A, true))");
    const double s_min = s.size() ? s.minCoeff() : 0.0;
    const double ratio = s_min < sigma0 ? s_min / sigma0 : 0.0;
    const double lam2 = s_min < sigma0 ? lambda_max * lambda_max * (1.0 - ratio * ratio) : 0.0;
    wgt.resize(s.size());
    for (int i = 0; i < s.size(); ++i) {
      const double d = s[i] * s[i] + lam2;
      wgt[i] = d > 1e-300 ? 1.0 / d : 0.0;
    }
    apply(r, x);
    return std::sqrt(lam2);
  }

  // x = B^T W U^T r (wide) or U W B r (tall), with the weights W of the last solve or damped_solve.
  void apply(const CRef &r, Vec &x) {
    x.resize(n);
    if (!s.size() || !B.cols()) {
      x.setZero();
      return;
    }
    if (!tall) {  // x = B^T W U^T r
      tmp.noalias() = U.transpose() * r;
      tmp.array() *= wgt.array();
      if (cols.empty()) {
        x.noalias() = B.transpose() * tmp;
      } else {
        xc.noalias() = B.transpose() * tmp;
        x.setZero();
        for (int jj = 0; jj < (int)cols.size(); ++jj) x[cols[jj]] = xc[jj];
      }
    } else {  // x = U W B r
      tmp.noalias() = B * r;
      tmp.array() *= wgt.array();
      x.noalias() = U * tmp;
    }
  }

  // P = A^+ (n x m).
  void pinv(double rcond, Mat &P) {
    weights(rcond);
    P.resize(n, m);
    if (!s.size() || !B.cols()) {
      P.setZero();
      return;
    }
    BW = wgt.asDiagonal() * B;
    if (tall) {
      P.noalias() = U * BW;
    } else if (cols.empty()) {
      P.noalias() = BW.transpose() * U.transpose();
    } else {
      Pc.noalias() = BW.transpose() * U.transpose();
      P.setZero();
      for (int jj = 0; jj < (int)cols.size(); ++jj) P.row(cols[jj]) = Pc.row(jj);
    }
  }

  const Vec &values() const { return s; }

 private:
  static void rotate(double *__restrict x, double *__restrict y, int len, double c, double s) {
    for (int k = 0; k < len; ++k) {
      const double a = x[k], b = y[k];
      x[k] = c * a - s * b;
      y[k] = s * a + c * b;
    }
  }

  // The round-robin tournament of p players: rounds of disjoint pairs (-1: a bye).
  void schedule(int p) {
    scheduled = p;
    pairs.clear();
    const int players = p + (p & 1);
    rounds = std::max(players - 1, 0);
    std::vector<int> pl(players);
    for (int i = 0; i < players; ++i) pl[i] = i;
    for (int r = 0; r < rounds; ++r) {
      for (int i = 0; i < players / 2; ++i) {
        const int a = pl[i], b = pl[players - 1 - i];
        const bool real = a < p && b < p;
        pairs.push_back(real ? std::min(a, b) : -1);
        pairs.push_back(real ? std::max(a, b) : -1);
      }
      std::rotate(pl.begin() + 1, pl.end() - 1, pl.end());
    }
    if (players / 2 > 4) throw std::invalid_argument("SmallSVD: at most 8 rows");
  }

  void weights(double rcond) {
    if (!has_u) throw std::logic_error("SmallSVD: the pseudo-inverse needs U (compute(A, true))");
    const double cutoff = rcond * smax;
    wgt.resize(s.size());
    for (int i = 0; i < s.size(); ++i) wgt[i] = s[i] > cutoff ? 1.0 / (s[i] * s[i]) : 0.0;
  }

  int m = 0, n = 0, scheduled = -1, rounds = 0;
  bool tall = false, has_u = false;
  std::vector<int> cols, pairs;  // kept columns (empty: all); the schedule, two entries per pair
  RowMat B, BW;
  Mat U, Pc;
  Vec s, nrm, wgt, tmp, xc;
  double smax = 0.0;
};

// The phase: the models (gripping, welded), the coordinate map, the swing, the law, the grip, the checks.
struct SpatialSpec {
  ModelSpec model, fixed;  // frames of `model`: 0 the supporting grip, 1 the tip; `fixed` unused on the spring
  int nx = 6;
  std::vector<int> order;
  Vec sign;  // Pinocchio coordinate nx + k = sign[k] * phi[order[k]]
  bool planar = false;
  std::vector<int> rows;  // task rows of the 6-D twist
  Mat S, surface;         // (k, nx), (3, 3)
  Vec x_s, phi0, phid0;
  // the grip: held rigidly, or on the spring-damper F_s = -kp (x_s - anchor) - kc xd_s (eq. 24)
  bool spring = false;
  Vec kp, kc, anchor, xd_s0;  // (nx,) each, spring only
  // swing: the planar ellipse in the plane (origin, basis), SLERP from R0 by rotvec
  double a = 0, b = 0, psi = 0, rx = 0, ry = 0, theta1 = 0, theta2 = 0, traj_t0 = 0, traj_duration = 1;
  bool traj_min_jerk = false;  // the swing's timing: minimum jerk, else the paper's linear one
  Vec origin = Vec::Zero(3), rotvec = Vec::Zero(3);
  Mat basis = Mat::Identity(3, 3), R0 = Mat::Identity(3, 3);
  // law and servo: the law's code (reactionless.laws.code: the enum Law below, bound as _engine.Law), the robust laws'
  // settings (reactionless.singular), whether it keeps the reactionless constraint (the servo projects)
  int law = 0;
  double sigma0 = 0.02, lambda_max = 0.02, k_w = 20.0, h = 1e-6, max_rate = 0.2;
  bool reactionless = true, feedforward = false, project = true;
  Mat K;
  double kv = 50.0, km = 10.0;
  // integration and checks
  double dt = 1e-3, t0 = 0.0, max_joint_rate = 2.0 * M_PI, min_w = 0.0;
  int N = 0;
  Mat limits = Mat::Zero(0, 2);
  // grip limits (planar robots: |F_t|, pull-out -F_n, |M| of the grip's force; inf: none)
  bool grip_limited = false;
  Vec grip_limits = Vec::Constant(3, std::numeric_limits<double>::infinity());
  // the reach target (reactionless.sim.phase.PoseReach): stop once the tip is there, from reach_t_from on
  bool reach = false;
  Vec reach_p = Vec::Zero(3);
  Mat reach_R = Mat::Identity(3, 3);
  double reach_pos_tol = 0.0, reach_ang_tol = 0.0, reach_t_from = 0.0;
  // flexible joints (reactionless.flexible, Spong's model): each motor (angle theta, reflected rotor inertia fB)
  // behind a spring fk and damper fd; the plant is integrated in `substeps` RK4 steps per control period; the
  // controller reads the links, or the motors with motor_sensing
  bool flexible = false, motor_sensing = false;
  Vec fk, fd, fB, theta0, thetad0;
  int substeps = 1;
  // generated dynamics (reactionless.generated): the compiled library of this robot's rl_terms, rl_aba and
  // rl_aba_fixed ("": Pinocchio's generic algorithms), generated with the root frame at the world's origin;
  // (gen_R, gen_p) is this phase's origin (RootedModel.origin), to which the tip's pose and Jacobian are moved
  std::string generated;
  Mat gen_R = Mat::Identity(3, 3);
  Vec gen_p = Vec::Zero(3);
  // the qp law (law QP, reactionless.qp.GripQP): hold the axis strictly (the nominal law is then eq. 13, else
  // no-rns), its mu, horizon and rate_fraction, ProxQP's eps_abs and eps_primal_inf (reactionless.qp.EPS_ABS,
  // EPS_PRIMAL_INF), the holding limits' rows on the generalised root force (m x nx: G T, G of
  // reactionless.qp.grip_bounds, T = GripContext.to_surface; m = 3 in the plane, 8 in space) and their bounds
  // (m each, with margin / spring gain; inf: none), the positions the damper aims at (n x 2:
  // GripQP.damped_limits of the robot's limits, or none)
  bool qp_hold = false;
  double qp_mu = 1e-3, qp_horizon = 0.2, qp_rate_fraction = 0.5, qp_eps_abs = 1e-10, qp_eps_primal_inf = 1e-12;
  Mat qp_C = Mat::Zero(0, 0), qp_limits = Mat::Zero(0, 2);
  Vec qp_lo = Vec::Zero(0), qp_hi = Vec::Zero(0);
  // the spring's force gain and step peak (reactionless.qp.spring_force_gain, spring_step_peak; qp_lo, qp_hi are
  // margin * limit / gain): under gravity on the spring, the static load reaches the spring through the step
  // response (up to qp_step times the load) and only what the swing adds is bounded with the gain, within the
  // room the load leaves (GripQP.problem)
  double qp_gain = 1.0, qp_step = 1.0;
  // gravity (reactionless.model.rooted.gravity_twin): `weight` is `model` with the supporting gripper's real
  // inertia; its generalised gravity under `gravity` (world, m/s^2) joins the bias, the plants' ABA and, off the
  // reactionless axes' bias, the servo's and qp's (control.swing_bias). Zero: none (the paper's).
  ModelSpec weight;
  Vec gravity = Vec::Zero(3);
};

// One function of a generated library (CasADi's calling convention: pointers to the inputs and outputs,
// integer and real work arrays sized by its _work function); the outputs are dense, column-major.
struct GeneratedFn {
  using Eval = int (*)(const double **, double **, long long *, double *, int);
  using Work = int (*)(long long *, long long *, long long *, long long *);
  Eval eval = nullptr;
  std::vector<const double *> arg;
  std::vector<double *> res;
  std::vector<long long> iw;
  std::vector<double> w;

  // Load `name`, whose inputs and outputs must be dense of the sizes `ins` and `outs` (rows, cols each).
  void load(void *lib, const std::string &name, const std::vector<std::pair<int, int>> &ins,
            const std::vector<std::pair<int, int>> &outs) {
    using Sparsity = const long long *(*)(long long);
    using Count = long long (*)(void);
    eval = reinterpret_cast<Eval>(dlsym(lib, name.c_str()));
    auto work = reinterpret_cast<Work>(dlsym(lib, (name + "_work").c_str()));
    auto n_in = reinterpret_cast<Count>(dlsym(lib, (name + "_n_in").c_str()));
    auto n_out = reinterpret_cast<Count>(dlsym(lib, (name + "_n_out").c_str()));
    auto sp_in = reinterpret_cast<Sparsity>(dlsym(lib, (name + "_sparsity_in").c_str()));
    auto sp_out = reinterpret_cast<Sparsity>(dlsym(lib, (name + "_sparsity_out").c_str()));
    if (!eval || !work || !n_in || !n_out || !sp_in || !sp_out)
      throw std::invalid_argument("generated dynamics: the library has no " + name);
    auto dense_of = [](const long long *s, std::pair<int, int> want) {
      if (s[0] != want.first || s[1] != want.second) return false;
      if (s[2] == 1) return true;  // CasADi's compact mark of a dense pattern: {rows, cols, 1}
      for (int c = 0; c <= s[1]; ++c)  // else the column pointers of a dense matrix: 0, rows, 2 rows, ...
        if (s[2 + c] != (long long)c * s[0]) return false;
      return true;
    };
    bool ok = n_in() == (long long)ins.size() && n_out() == (long long)outs.size();
    for (size_t i = 0; ok && i < ins.size(); ++i) ok = dense_of(sp_in((long long)i), ins[i]);
    for (size_t i = 0; ok && i < outs.size(); ++i) ok = dense_of(sp_out((long long)i), outs[i]);
    if (!ok) throw std::invalid_argument("generated dynamics: the library does not match this robot (" + name +
                                         "'s sizes differ; a stale cache?)");
    long long na = 0, nr = 0, ni = 0, nw = 0;
    work(&na, &nr, &ni, &nw);
    arg.assign(na, nullptr);
    res.assign(nr, nullptr);
    iw.assign(ni, 0);
    w.assign(nw, 0.0);
  }
  // Evaluate on the inputs `in` into the outputs `out` (each a dense, column-major array of its size). Every
  // input must be given: the library is compiled on that contract (reactionless.generated.inputs_given: CasADi's
  // "a null input reads as zeros" is taken out, so that each joint's sin and cos pair into one sincos).
  void call(std::initializer_list<const double *> in, std::initializer_list<double *> out) {
    for (const double *p : in)
      if (!p) throw std::invalid_argument("generated dynamics: an input not given (the library reads every one)");
    std::copy(in.begin(), in.end(), arg.begin());
    std::copy(out.begin(), out.end(), res.begin());
    if (eval(arg.data(), res.data(), iw.data(), w.data(), 0) != 0)
      throw std::runtime_error("generated dynamics: a generated function failed");
  }
};

// The loaded library (dlopen keeps one copy per process however many engines hold it).
struct GeneratedDynamics {
  void *lib = nullptr;
  GeneratedFn terms, aba, aba_fixed;
  GeneratedDynamics(const std::string &path, int nv, int n, bool welded) {
    lib = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!lib) throw std::invalid_argument(std::string("generated dynamics: cannot load ") + dlerror());
    try {
      terms.load(lib, "rl_terms", {{nv, 1}, {nv, 1}}, {{nv, nv}, {nv, 1}, {6, nv}, {3, 3}, {3, 1}});
      aba.load(lib, "rl_aba", {{nv, 1}, {nv, 1}, {nv, 1}}, {{nv, 1}});
      if (welded) aba_fixed.load(lib, "rl_aba_fixed", {{n, 1}, {n, 1}, {n, 1}}, {{n, 1}});
    } catch (...) {
      dlclose(lib);
      throw;
    }
  }
  ~GeneratedDynamics() { dlclose(lib); }
  GeneratedDynamics(const GeneratedDynamics &) = delete;
  GeneratedDynamics &operator=(const GeneratedDynamics &) = delete;
};

// the laws, by reactionless.laws' codes: control.TaskPriorityRNS, control.NoReactionless, singular.DampedRNS,
// singular.SingularityRobustTP, singular.GradientRNS
enum Law { PAPER = 0, NO_RNS = 1, DLS = 2, SR_TP = 3, W_GRADIENT = 4, QP = 5 };

// outcome codes (Python words them: reactionless.sim.compiled)
enum { COMPLETED = 0, NONFINITE_STATE = 1, NONFINITE_CONTROL = 2, CHECK_FAILED = 3, DETACHED = 4, INFEASIBLE = 5 };

struct SpatialOut {
  int code = COMPLETED, samples = 0;  // every series has `samples` rows
  bool reached = false;               // stopped at the reach target
  double t_stop = 0.0, w_stop = 0.0;  // a non-finite stop: its time, and w if the control was not finite
  int qp_status = 0;                  // INFEASIBLE: ProxQP's status (or -1: a non-finite answer)
  RowMat t, phi, phid, tau, phid_d, x_s, xd_s, reaction, reaction_spring, reaction_world, reaction_axis,
      tip_position, tip_rotation, desired_position, desired_rotation, u, v_m, w, theta, thetad;
};

// The law's small products, by hand and out of line. Its matrices have at most 6 rows (Hhat, J_m, J~) or a depth
// of at most 6 (Hhat's k, the root's nx), where Eigen's blocked GEMM (which dynamic sizes take once rows + cols +
// depth >= 20: the spatial robots' J_m Hpinv, S H_sm, JmHp Hhat) and its matrix-vector kernel spend more on packing
// and dispatch than on the multiplications (docs/benchmarks.md). Each entry is one sum over k in order, first term
// a_0 b_0, as Eigen's coefficient-based (lazy) products and its column-major matrix-vector products form it. Eigen's
// blocked GEMM may sum in another order (Eigen 3.4 splits even and odd k on some shapes once the depth reaches 8),
// so on such shapes the last bits can differ from Eigen's product: on the presets' shapes every output is the
// same, bit for bit, on the default x86-64 build (with -DREACTIONLESS_NATIVE=ON, or on aarch64, the compiler may
// fuse the multiply-adds). Out of line, so that the compiler's inlining of the rest of this file (Pinocchio's
// algorithms) depends on them as little as possible (w_at keeps Eigen's products for that reason). Up to 6 rows
// are unrolled, in pairs of lanes, the partial sums in registers.
namespace small {

// Two doubles (SSE2's register, NEON's), as GCC and Clang vectorise them: each lane rounded as the scalar would be.
typedef double v2d __attribute__((vector_size(16)));
inline v2d load2(const double *p) {
  v2d v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void store2(double *p, v2d v) { std::memcpy(p, &v, sizeof v); }

// sum_i a_i b_i (s >= 1) as Eigen 3.4 reduces a dynamic-size vector's products with SSE2's packets of two
// (Redux.h, LinearVectorizedTraversal: the products unaligned, so from index 0): two packet sums over the whole
// quadruples, added, then the pair left, the packet's two lanes added, then the odd last product.
inline double dot(const double *a, const double *b, int s) {
  if (s < 2) return a[0] * b[0];
  const int end2 = (s / 4) * 4, end = (s / 2) * 2;
  v2d p0 = load2(a) * load2(b);
  if (end > 2) {
    v2d p1 = load2(a + 2) * load2(b + 2);
    for (int i = 4; i < end2; i += 4) {
      p0 += load2(a + i) * load2(b + i);
      p1 += load2(a + i + 2) * load2(b + i + 2);
    }
    p0 += p1;
    if (end > end2) p0 += load2(a + end2) * load2(b + end2);
  }
  double res = p0[0] + p0[1];
  for (int i = end; i < s; ++i) res += a[i] * b[i];
  return res;
}

// y_i += a x_i, i < s, in pairs of lanes (x and y may lie in one array, never overlapping): y_i + a x_i, as Eigen's
// y -= b * x gives y_i - b x_i for a = -b
inline void axpy(double a, const double *x, double *y, int s) {
  const v2d av = {a, a};
  int i = 0;
  for (; i + 2 <= s; i += 2) store2(y + i, load2(y + i) + av * load2(x + i));
  for (; i < s; ++i) y[i] += a * x[i];
}

// Whether every entry of x is finite (Eigen's allFinite() forms x - x and tests it for NaN: the same answer)
inline bool finite(const Vec &x) {
  const double *v = x.data();
  for (Eigen::Index i = 0; i < x.size(); ++i)
    if (!std::isfinite(v[i])) return false;
  return true;
}

// C = A B (or D - A B) for A of M rows: column j of C is sum_k A.col(k) B(k, j), the rows in pairs (an odd last
// row alone), the pairs' partial sums in registers
template <int M>
void mm_rows(const double *A, Eigen::Index lda, const double *B, Eigen::Index ldb, const double *D, Eigen::Index ldd,
             double *C, Eigen::Index ldc, Eigen::Index p, Eigen::Index n) {
  constexpr int P = M / 2;
  constexpr bool odd = M % 2;
  for (Eigen::Index j = 0; j < n; ++j) {
    const double *b = B + j * ldb;
    v2d acc[P > 0 ? P : 1];
    double acc1 = 0.0;
    {
      const v2d bk = {b[0], b[0]};
      for (int q = 0; q < P; ++q) acc[q] = load2(A + 2 * q) * bk;
      if (odd) acc1 = A[M - 1] * b[0];
    }
    for (Eigen::Index k = 1; k < p; ++k) {
      const double *a = A + k * lda;
      const v2d bk = {b[k], b[k]};
      for (int q = 0; q < P; ++q) acc[q] += load2(a + 2 * q) * bk;
      if (odd) acc1 += a[M - 1] * b[k];
    }
    double *c = C + j * ldc;
    if (D) {
      const double *d = D + j * ldd;
      for (int q = 0; q < P; ++q) store2(c + 2 * q, load2(d + 2 * q) - acc[q]);
      if (odd) c[M - 1] = d[M - 1] - acc1;
    } else {
      for (int q = 0; q < P; ++q) store2(c + 2 * q, acc[q]);
      if (odd) c[M - 1] = acc1;
    }
  }
}

// mm_rows for m <= 6 rows; false: more rows
inline bool mm_upto6(Eigen::Index m, const double *A, Eigen::Index lda, const double *B, Eigen::Index ldb,
                     const double *D, Eigen::Index ldd, double *C, Eigen::Index ldc, Eigen::Index p, Eigen::Index n) {
  switch (m) {
    case 1: mm_rows<1>(A, lda, B, ldb, D, ldd, C, ldc, p, n); return true;
    case 2: mm_rows<2>(A, lda, B, ldb, D, ldd, C, ldc, p, n); return true;
    case 3: mm_rows<3>(A, lda, B, ldb, D, ldd, C, ldc, p, n); return true;
    case 4: mm_rows<4>(A, lda, B, ldb, D, ldd, C, ldc, p, n); return true;
    case 5: mm_rows<5>(A, lda, B, ldb, D, ldd, C, ldc, p, n); return true;
    case 6: mm_rows<6>(A, lda, B, ldb, D, ldd, C, ldc, p, n); return true;
  }
  return false;
}

// C = A B, or C = D - A B with D (C aliasing none of A, B and D)
__attribute__((noinline)) inline void mm(const MRef &A, const MRef &B, Mat &C, const MRef *D = nullptr) {
  const Eigen::Index m = A.rows(), p = A.cols(), n = B.cols();
  C.resize(m, n);
  if (m == 0 || n == 0) return;
  if (p == 0) {
    if (D) C = *D; else C.setZero();
    return;
  }
  // A is S (nx <= 6 rows), J_m or J_m Hpinv (the task's rows, at most 6): more rows are never asked for
  if (!mm_upto6(m, A.data(), A.outerStride(), B.data(), B.outerStride(), D ? D->data() : nullptr,
                D ? D->outerStride() : 0, C.data(), C.outerStride(), p, n))
    throw std::logic_error("small::mm: at most 6 rows");
}

// y = A x, or y -= A x with sub (y already of A's rows then; y aliasing neither A nor x)
__attribute__((noinline)) inline void mv(const MRef &A, const CRef &x, Vec &y, bool sub = false) {
  const Eigen::Index m = A.rows(), p = A.cols();
  y.resize(m);
  if (m == 0) return;
  if (p == 0) {
    if (!sub) y.setZero();
    return;
  }
  const double *a = A.data(), *xv = x.data();
  const Eigen::Index lda = A.outerStride();
  double *yv = y.data();
  if (mm_upto6(m, a, lda, xv, p, sub ? yv : nullptr, m, yv, m, p, 1)) return;  // a wide A: C = A x, one column
  // a tall A (Hpinv): the columns in order, acc in a work array
  constexpr Eigen::Index chunk = 32;
  for (Eigen::Index i0 = 0; i0 < m; i0 += chunk) {
    const Eigen::Index len = std::min(chunk, m - i0);
    double acc[chunk];
    const double *a0 = a + i0;
    for (Eigen::Index i = 0; i < len; ++i) acc[i] = a0[i] * xv[0];
    for (Eigen::Index k = 1; k < p; ++k) {
      const double *ak = a0 + k * lda;
      const double xk = xv[k];
      for (Eigen::Index i = 0; i < len; ++i) acc[i] += ak[i] * xk;
    }
    double *yi = yv + i0;
    if (sub) {
      for (Eigen::Index i = 0; i < len; ++i) yi[i] -= acc[i];
    } else {
      for (Eigen::Index i = 0; i < len; ++i) yi[i] = acc[i];
    }
  }
}

}  // namespace small

class SpatialEngine {
 public:
  explicit SpatialEngine(const SpatialSpec &spec) : sp(spec) {
    n = (int)sp.order.size();
    nx = sp.nx;
    nv = nx + n;
    nr = (int)sp.rows.size();
    ns = (int)sp.S.rows();
    if ((int)sp.sign.size() != n) throw std::invalid_argument("spatial spec: order and sign differ in size");
    inv.assign(n, -1);
    isign = Vec::Zero(n);
    for (int k = 0; k < n; ++k) {
      const int j = sp.order[k];
      if (j < 0 || j >= n || inv[j] >= 0) throw std::invalid_argument("spatial spec: order is not a permutation");
      if (std::abs(sp.sign[k]) != 1.0) throw std::invalid_argument("spatial spec: a sign is not +-1");
      inv[j] = k;
      isign[j] = sp.sign[k];
    }
    for (int r : sp.rows)
      if (r < 0 || r > 5) throw std::invalid_argument("spatial spec: a task row is not in 0..5");
    if (sp.S.rows() && sp.S.cols() != nx) throw std::invalid_argument("spatial spec: S must have nx columns");
    if (ns > nx || nr == 0 || sp.K.rows() != nr || sp.K.cols() != nr || sp.x_s.size() != nx ||
        sp.phi0.size() != n || sp.phid0.size() != n || sp.surface.rows() != 3 || sp.surface.cols() != 3 ||
        (sp.limits.rows() && (sp.limits.rows() != n || sp.limits.cols() != 2)))
      throw std::invalid_argument("spatial spec: S, K, x_s, phi0, phid0, surface or limits of the wrong size");
    if (sp.origin.size() != 3 || sp.rotvec.size() != 3 || sp.basis.rows() != 3 || sp.basis.cols() != 3 ||
        sp.R0.rows() != 3 || sp.R0.cols() != 3)
      throw std::invalid_argument("spatial spec: origin and rotvec need 3 entries, basis and R0 must be 3 x 3");
    traj_origin = sp.origin, traj_rotvec = sp.rotvec, traj_basis = sp.basis, traj_R0 = sp.R0;
    if (sp.law < PAPER || sp.law > QP)
      throw std::invalid_argument("spatial spec: unknown law code " + std::to_string(sp.law));
    if (sp.law == QP) {  // the nominal law (reactionless.qp.GripQP.nominal), then the QP after the servo
      if (sp.reactionless != sp.qp_hold)
        throw std::invalid_argument("spatial spec: reactionless must equal qp_hold for law 5 (qp)");
      qp_on = true;
      sp.law = sp.qp_hold ? PAPER : NO_RNS;
    }
    if (sp.reactionless != (sp.law != NO_RNS))
      throw std::invalid_argument("spatial spec: reactionless must be false for law 1 (no-rns) and true otherwise");
    model = build_model(sp.model, frames);
    if (model.nv != nv) throw std::invalid_argument("spatial spec: the model's nv is not nx + n");
    data = Data(model);
    data_plant = Data(model);
    data_eval = Data(model);
    if (!sp.spring) {
      fixed = build_model(sp.fixed, fixed_frames);
      if (fixed.nv != n) throw std::invalid_argument("spatial spec: the welded model's nv is not n");
    } else {
      for (const Vec *g : {&sp.kp, &sp.kc, &sp.anchor, &sp.xd_s0})
        if (g->size() != nx) throw std::invalid_argument("spatial spec: kp, kc, anchor, xd_s0 need nx entries");
    }
    fdata = Data(fixed);
    if (sp.gravity.size() != 3) throw std::invalid_argument("spatial spec: gravity needs 3 entries");
    weighs = !sp.gravity.isZero(0.0);
    if (weighs) {
      std::vector<pin::FrameIndex> none;
      weight = build_model(sp.weight, none);
      if (weight.nv != nv) throw std::invalid_argument("spatial spec: the weight model's nv is not nx + n");
      weight.gravity.linear(Vec3(sp.gravity));
    }
    wdata = Data(weight);
    g_pin = Vec::Zero(nv), g_q = Vec::Zero(nv), weight_s = Vec::Zero(nx);
    if (sp.flexible) {
      for (const Vec *g : {&sp.fk, &sp.fd, &sp.fB, &sp.theta0, &sp.thetad0})
        if (g->size() != n) throw std::invalid_argument("spatial spec: fk, fd, fB, theta0, thetad0 need n entries");
      if (sp.substeps < 1) throw std::invalid_argument("spatial spec: substeps must be >= 1");
    }
    nq = sp.spring ? nv : n;
    half = nq + (sp.flexible ? n : 0);
    tau_j = Vec::Zero(n), th = Vec::Zero(n), thd = Vec::Zero(n);
    qc = Vec::Zero(nv), vc = Vec::Zero(nv), H_sm_t = Mat::Zero(nx, n), c_s_t = Vec::Zero(nx);
    // work arrays, sized once
    qp = Vec::Zero(nv), vp = Vec::Zero(nv), tp = Vec::Zero(nv);
    qf = Vec::Zero(n), vf = Vec::Zero(n), tf = Vec::Zero(n), tw = Vec::Zero(n), yp = Vec::Zero(2 * n), k1p = Vec::Zero(n);
    J6 = Data::Matrix6x::Zero(6, nv);
    H_sm = Mat::Zero(nx, n), J_m = Mat::Zero(nr, n), c_s = Vec::Zero(nx), c_m = Vec::Zero(n);
    Hhat = Mat::Zero(ns, n), Hpinv = Mat::Zero(n, ns), JmHp = Mat::Zero(nr, ns), Jt = Mat::Zero(nr, n);
    r = Vec::Zero(nr), e = Vec::Zero(nr), xd_d = Vec::Zero(nr), phid_d = Vec::Zero(n);
    tmp_s = Vec::Zero(ns), tmp_s2 = Vec::Zero(ns);
    phidd_c = Vec::Zero(n), phidd_p = Vec::Zero(n), tau_p = Vec::Zero(n), tau = Vec::Zero(n), F_s = Vec::Zero(nx);
    // w-gradient's work arrays: the dynamics at perturbed joints (Pinocchio's q, the tip Jacobian, the blocks)
    qe = Vec::Zero(nv), ve = Vec::Zero(nv), J6e = Data::Matrix6x::Zero(6, nv);
    H_sm_e = Mat::Zero(nx, n), J_m_e = Mat::Zero(nr, n), Hhat_e = Mat::Zero(ns, n), Hpinv_e = Mat::Zero(n, ns);
    JmHp_e = Mat::Zero(nr, ns), Jt_e = Mat::Zero(nr, n);
    grad = Vec::Zero(n), extra = Vec::Zero(n), extra_t = Vec::Zero(n), rate_t = Vec::Zero(nr);
    // the grip point's Jacobian at the held pose (constant: the wrench map of every sample), factored once
    Vec q(nv);
    q << sp.x_s, Vec::Zero(n);
    to_pin(q, qp);
    pin::computeFrameJacobian(model, data_plant, qp, frames[0], pin::LOCAL_WORLD_ALIGNED, J6);
    Mat J_root(nx, nx);
    for (int i = 0; i < nx; ++i) J_root.row(i) = J6.row(task_row(i)).head(nx);
    root_lu.compute(J_root.transpose());
    J6.setZero();
    if (!sp.generated.empty()) {
      Vec q0(nv);
      q0 << sp.x_s, sp.phi0;
      load_generated(q0);
    }
    if (qp_on) qp_setup();
    if (sp.planar) {
      surfaceT = Mat::Zero(3, 3);
      surfaceT.topLeftCorner(2, 2) = sp.surface.topLeftCorner(2, 2).transpose();
      surfaceT(2, 2) = 1.0;
    } else {
      surfaceT = Mat::Zero(6, 6);
      surfaceT.topLeftCorner(3, 3) = sp.surface.transpose();
      surfaceT.bottomRightCorner(3, 3) = sp.surface.transpose();
    }
  }

  // A root row of the grip Jacobian: planar roots keep (v_x, v_y, w_z).
  int task_row(int i) const { return sp.planar ? (i == 2 ? 5 : i) : i; }

  // canonical [root, joints] <-> Pinocchio's order and signs (an index map: no matrix products). The loops read
  // raw pointers taken once: through the spec's containers the compiler reloads them after every store.
  void to_pin(const CRef &x, Vec &y) const {
    y.head(nx) = x.head(nx);
    joints_to_pin(x.tail(n), y.tail(n));
  }
  void joints_to_pin(const CRef &x, Eigen::Ref<Vec> y) const {
    const int *order = sp.order.data();
    const double *sign = sp.sign.data(), *xv = x.data();
    double *yv = y.data();
    for (int k = 0; k < n; ++k) yv[k] = sign[k] * xv[order[k]];
  }
  void joints_from_pin(const CRef &y, Eigen::Ref<Vec> x) const {
    const int *order = sp.order.data();
    const double *sign = sp.sign.data(), *yv = y.data();
    double *xv = x.data();
    for (int k = 0; k < n; ++k) xv[order[k]] = sign[k] * yv[k];
  }

  // Stage: dynamics (reactionless.model.rooted.compute_terms) at (q, v) canonical. Pinocchio's M
  // (upper triangle), bias and tip Jacobian stay in `data`/J6; the blocks the step reads are
  // gathered in canonical order: H_sm, c_s, c_m, J_m (task rows), the tip pose.
  void terms(const CRef &q, const CRef &v) {
    to_pin(q, qp);
    to_pin(v, vp);
    if (gen) {
      gen_terms(qp, vp, data, J6, tip_R, tip_p);
    } else {
      pin::crba(model, data, qp, pin::Convention::LOCAL);
      pin::nonLinearEffects(model, data, qp, vp);
      pin::computeFrameJacobian(model, data, qp, frames[1], pin::LOCAL_WORLD_ALIGNED, J6);
      tip_R = data.oMf[frames[1]].rotation();
      tip_p = data.oMf[frames[1]].translation();
    }
    if (weighs) {  // the weight joins the bias (Pinocchio's order): c_s, c_m and the servo's torque see it
      pin::computeGeneralizedGravity(weight, wdata, qp);
      data.nle += wdata.g;
      weight_s = wdata.g.head(nx);
    }
    // the blocks, through raw pointers taken once (as the permutations above)
    const double *M = data.M.data(), *nle = data.nle.data(), *J = J6.data(), *sgn = isign.data();
    const int *pin_col = inv.data(), *rows = sp.rows.data();
    const Eigen::Index ldm = data.M.outerStride(), ldh = H_sm.outerStride(), ldj = J_m.outerStride();
    double *H = H_sm.data(), *Jm = J_m.data(), *cm = c_m.data();
    for (int j = 0; j < n; ++j) {
      const int col = nx + pin_col[j];
      const double s = sgn[j];
      const double *Mc = M + col * ldm, *Jc = J + col * 6;
      for (int i = 0; i < nx; ++i) H[i + j * ldh] = s * Mc[i];  // rows < nx: the upper triangle
      cm[j] = s * nle[col];
      for (int i = 0; i < nr; ++i) Jm[i + j * ldj] = s * Jc[rows[i]];
    }
    c_s = data.nle.head(nx);
  }

  // The generated rl_terms at Pinocchio's (qpin, vpin): M (both triangles), nle, the tip's Jacobian and pose,
  // moved from the generated root frame (the world's origin) to this phase's origin (gen_R, gen_p).
  void gen_terms(const Vec &qpin, const Vec &vpin, Data &d, Data::Matrix6x &J, Mat3 &R, Vec3 &p) {
    gen->terms.call({qpin.data(), vpin.data()}, {d.M.data(), d.nle.data(), J.data(), R_gen.data(), p_gen.data()});
    if (!origin_identity) {
      R.noalias() = origin_R * R_gen;
      p.noalias() = origin_R * p_gen;
      p += origin_p;
      // each column's linear and angular parts (3-vectors, 3 apart in J's storage) times origin_R, summed as
      // Eigen's fixed-size 3 x 3 product sums them: rows 0 and 1 in a pair of lanes, in order, row 2 alone with its
      // last two terms first (the same bits; a loop without Eigen's per-column temporaries)
      const double *Rm = origin_R.data();
      double *Jd = J.data();
      for (int c = 0; c < 2 * nv; ++c) {
        double *x = Jd + 3 * c;
        const double x0 = x[0], x1 = x[1], x2 = x[2];
        x[0] = (Rm[0] * x0 + Rm[3] * x1) + Rm[6] * x2;
        x[1] = (Rm[1] * x0 + Rm[4] * x1) + Rm[7] * x2;
        x[2] = Rm[2] * x0 + (Rm[5] * x1 + Rm[8] * x2);
      }
    } else {
      R = R_gen;
      p = p_gen;
    }
  }

  // Load the generated library and check it against Pinocchio's algorithms at the initial state q (canonical):
  // a library of another robot (a stale cache) is refused, not used.
  void load_generated(const Vec &q) {
    gen = std::make_shared<GeneratedDynamics>(sp.generated, nv, n, !sp.spring);
    if (sp.gen_R.rows() != 3 || sp.gen_R.cols() != 3 || sp.gen_p.size() != 3)
      throw std::invalid_argument("spatial spec: gen_R must be 3 x 3 and gen_p of size 3");
    origin_R = sp.gen_R;
    origin_p = sp.gen_p;
    origin_identity = origin_R == Mat3::Identity() && origin_p == Vec3::Zero();
    Vec v(nv);
    v << Vec::Zero(nx), sp.phid0;
    Vec qpin(nv), vpin(nv);
    to_pin(q, qpin);
    to_pin(v, vpin);
    pin::crba(model, data_eval, qpin, pin::Convention::LOCAL);
    pin::nonLinearEffects(model, data_eval, qpin, vpin);
    pin::computeFrameJacobian(model, data_eval, qpin, frames[1], pin::LOCAL_WORLD_ALIGNED, J6e);
    const Mat M_ref = data_eval.M.triangularView<Eigen::Upper>();
    const Vec nle_ref = data_eval.nle;
    const Mat J_ref = J6e;
    const Vec3 p_ref = data_eval.oMf[frames[1]].translation();
    Mat3 R;
    Vec3 p;
    gen_terms(qpin, vpin, data_eval, J6e, R, p);
    const Mat M_gen = data_eval.M.triangularView<Eigen::Upper>();
    const double scale = 1.0 + M_ref.cwiseAbs().maxCoeff();
    const bool same = (M_gen - M_ref).cwiseAbs().maxCoeff() <= 1e-9 * scale &&
                      (data_eval.nle - nle_ref).cwiseAbs().maxCoeff() <= 1e-9 * (1.0 + nle_ref.cwiseAbs().maxCoeff()) &&
                      (J6e - J_ref).cwiseAbs().maxCoeff() <= 1e-9 * (1.0 + J_ref.cwiseAbs().maxCoeff()) &&
                      (p - p_ref).norm() <= 1e-9 * (1.0 + p_ref.norm());
    J6e.setZero();
    if (!same) {
      gen.reset();
      throw std::invalid_argument("generated dynamics: the library does not match this robot (a stale cache?)");
    }
  }

  // The whole H (canonical, symmetric) and the tip Jacobian's rows of the last `terms` (stage binding only).
  Mat full_H() const {
    Mat H(nv, nv);
    for (int a = 0; a < nv; ++a)
      for (int b = 0; b < nv; ++b) {
        const int pa = a < nx ? a : nx + inv[a - nx], pb = b < nx ? b : nx + inv[b - nx];
        const double s = (a < nx ? 1.0 : isign[a - nx]) * (b < nx ? 1.0 : isign[b - nx]);
        H(a, b) = s * data.M(std::min(pa, pb), std::max(pa, pb));
      }
    return H;
  }
  Vec full_c() const {
    Vec c(nv);
    c << c_s, c_m;
    return c;
  }
  Mat full_J() const {
    const int R = sp.planar ? 3 : 6;
    Mat J(R, nv);
    for (int i = 0; i < R; ++i) {
      const int row = sp.planar ? task_row(i) : i;
      J.row(i).head(nx) = J6.row(row).head(nx);
      for (int j = 0; j < n; ++j) J(i, nx + j) = isign[j] * J6(row, nx + inv[j]);
    }
    return J;
  }

  // Stage: joint accelerations with the supporting gripper held (ABA on the welded tree).
  void fixed_accel(const CRef &phi, const CRef &phid, const CRef &tq, Eigen::Ref<Vec> a) {
    joints_to_pin(phi, qf);
    joints_to_pin(phid, vf);
    joints_to_pin(tq, tf);
    pin_fixed_accel(qf, vf, tf, fdata.ddq);
    joints_from_pin(fdata.ddq, a);
  }

  // fixed_accel in Pinocchio's order and signs: accelerations a of the joints at (q, v) under torque tq.
  void pin_fixed_accel(const CRef &q, const CRef &v, const CRef &tq, Eigen::Ref<Vec> a) {
    const double *t = tq.data();
    if (weighs) {  // the welded tree weighs as the rooted one with its root held at x_s
      g_q.head(nx) = sp.x_s;
      g_q.tail(n) = q;
      pin::computeGeneralizedGravity(weight, wdata, g_q);
      tw = tq - wdata.g.tail(n);
      t = tw.data();
    }
    if (gen) {
      gen->aba_fixed.call({q.data(), v.data(), t}, {a.data()});
    } else {
      pin::aba(fixed, fdata, q, v, Eigen::Map<const Vec>(t, n), pin::Convention::LOCAL);
      a = fdata.ddq;
    }
  }

  // The spring-damper's generalised force on the root coordinates (eq. 24).
  void spring_force(const CRef &xs, const CRef &xsd, Vec &F) const {
    F = -sp.kp.cwiseProduct(xs - sp.anchor) - sp.kc.cwiseProduct(xsd);
  }

  // Stage: accelerations [xdd_s, phidd] (canonical) of the gripping tree on the spring (ABA with F_s on the root).
  void spring_accel(const CRef &q, const CRef &v, const CRef &tq, Eigen::Ref<Vec> a) {
    spring_force(q.head(nx), v.head(nx), F_sa);
    to_pin(q, qp);
    to_pin(v, vp);
    tp.head(nx) = F_sa;
    joints_to_pin(tq, tp.tail(n));
    if (weighs) {
      pin::computeGeneralizedGravity(weight, wdata, qp);
      tp -= wdata.g;
    }
    if (gen) {
      gen->aba.call({qp.data(), vp.data(), tp.data()}, {data_plant.ddq.data()});
    } else {
      pin::aba(model, data_plant, qp, vp, tp, pin::Convention::LOCAL);
    }
    a.head(nx) = data_plant.ddq.head(nx);
    joints_from_pin(data_plant.ddq.tail(n), a.tail(n));
  }

  // A x and A E for a 3 x 3 A by small::mm_rows, each entry summed in order, (a_i0 x_0 + a_i1 x_1) + a_i2 x_2: as
  // Eigen's dynamic-size products summed them when the swing's plane and rotation were dynamic matrices (which made
  // heap temporaries). Eigen's fixed-size products sum row 2 as a_20 x_0 + (a_21 x_1 + a_22 x_2) (rows 0 and 1 in
  // order, in a pair of lanes: gen_terms), which differs in the last bit in about 3 of 10 random cases; these keep
  // every output's bits, whatever the swing's rotation.
  static Vec3 in_order(const Mat3 &A, const Vec3 &x) {
    Vec3 y;
    small::mm_rows<3>(A.data(), 3, x.data(), 3, nullptr, 0, y.data(), 3, 3, 1);
    return y;
  }
  static Mat3 in_order(const Mat3 &A, const Mat3 &E) {
    Mat3 R;
    small::mm_rows<3>(A.data(), 3, E.data(), 3, nullptr, 0, R.data(), 3, 3, 3);
    return R;
  }

  // Stage: desired pose and twist (reactionless.plan.swing.SpatialSwing).
  void desired(double t, Vec3 &p, Mat3 &R, Vec6 &twist) const {
    double tau = (t - sp.traj_t0) / sp.traj_duration;
    tau = std::min(std::max(tau, 0.0), 1.0);
    // the timing profile (trajectory.SwingTrajectory.profile): the paper's linear one, or minimum jerk
    const double s = sp.traj_min_jerk ? tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau) : tau;
    const double th = sp.theta1 + s * (sp.theta2 - sp.theta1);
    const double c = std::cos(th), sn = std::sin(th), cp = std::cos(sp.psi), spp = std::sin(sp.psi);
    double ex = sp.a * c, ey = sp.b * sn;
    const double u = cp * ex - spp * ey + sp.rx, w = spp * ex + cp * ey + sp.ry;
    const Mat3 &basis = traj_basis, &R0 = traj_R0;
    const Vec3 &rv = traj_rotvec;
    p = traj_origin + basis.col(0) * u + basis.col(1) * w;
    R = in_order(R0, pin::exp3(Vec3(s * rv)));
    const bool inside = t >= sp.traj_t0 && t <= sp.traj_t0 + sp.traj_duration;
    ex = -sp.a * sn;
    ey = sp.b * c;
    if (sp.traj_min_jerk) {
      const double srate = inside ? 30.0 * tau * tau * (1.0 - tau) * (1.0 - tau) / sp.traj_duration : 0.0;
      const double rate = (sp.theta2 - sp.theta1) * srate;
      twist.head<3>() = basis.col(0) * ((cp * ex - spp * ey) * rate) + basis.col(1) * ((spp * ex + cp * ey) * rate);
      twist.tail<3>() = in_order(R0, rv) * srate;
      return;
    }
    const double rate = (sp.theta2 - sp.theta1) / sp.traj_duration;
    const double du = inside ? (cp * ex - spp * ey) * rate : 0.0, dw = inside ? (spp * ex + cp * ey) * rate : 0.0;
    twist.head<3>() = basis.col(0) * du + basis.col(1) * dw;
    twist.tail<3>() = inside ? Vec3(in_order(R0, rv) / sp.traj_duration) : Vec3::Zero();
  }

  // Stage: the law (control.TaskPriorityRNS, NoReactionless; singular.DampedRNS, SingularityRobustTP,
  // GradientRNS) from the terms' blocks. Leaves phid_d, Hhat, Hpinv (the projector R_rns = I - Hpinv Hhat
  // is applied, never formed), u, v, w and the damping lam (0 but for the damped inverses).
  // One decomposition per matrix: Hhat (its pseudo-inverse and u), J_m (v; and J_m^+ or J_m^# for no-rns
  // and sr-tp), J~ = J_m R_rns (w; and J~^+ or J~^# for the others). q (canonical [x_s, phi]): where
  // w-gradient evaluates the dynamics at perturbed joints (ControlInput.evaluate); the other laws ignore it.
  void law(const MRef &Hsm, const MRef &Jm, const CRef &err, const CRef &xdd, const Vec *q) {
    small::mm(sp.S, Hsm, Hhat);  // Hhat = S H_sm
    small::mv(sp.K, err, r);     // r = K err
    if (sp.feedforward) r += xdd;
    if (ns) {  // Hhat's pseudo-inverse and u: the normal equations where safe (every law), else the SVD
      bool normal = false;
      if (!svd_always) {
        chol_H.compute(Hhat);
        normal = normal_ok(chol_H, 0.0);
      }
      if (normal) {
        chol_H.pinv(Hhat, Hpinv);
        u = chol_H.prod;
      } else {
        svd_H.compute(Hhat, true);
        svd_H.pinv(1e-12, Hpinv);
        u = svd_H.product();
      }
    } else {
      u = 1.0;
    }
    const bool on_J = sp.law == NO_RNS || sp.law == SR_TP;  // the law inverts J_m itself, not J~
    const bool chol = sp.law == PAPER && !svd_always;        // the paper law: the normal equations where safe
    if (chol) chol_J.compute(Jm);
    if (chol && normal_ok(chol_J, 0.0)) {
      v = chol_J.prod;
    } else {
      svd_J.compute(Jm, on_J);
      v = svd_J.product();
    }
    if (ns) {  // J~ = J_m (I - Hpinv Hhat) = J_m - (J_m Hpinv) Hhat
      small::mm(Jm, Hpinv, JmHp);
      small::mm(JmHp, Hhat, Jt, &Jm);
    } else {
      Jt = Jm;
    }
    lam = 0.0;
    t_path = T_SVD;
    if (chol) {
      chol_T.compute(Jt);
      if (normal_ok(chol_T, sp.sigma0)) {  // w and phid_d = R_rns J~^+ r without the SVD
        t_path = T_NORMAL;
        w = chol_T.prod;
        chol_T.solve(Jt, r, phid_d);
        if (sp.reactionless && ns) project(phid_d);
        return;
      }
      if (qr_ok(chol_T)) {  // below sigma0 but far from rank loss: a QR factor of J~^T, as exact as the SVD
        qr_T.compute(Jt);
        if (qr_T.ok) {
          t_path = T_QR;
          w = qr_T.prod;
          qr_T.solve(r, phid_d);
          if (sp.reactionless && ns) project(phid_d);
          return;
        }
      }
    }
    svd_T.compute(Jt, !on_J);
    w = svd_T.product();
    switch (sp.law) {
      case PAPER:  // phid_d = R_rns J~^+ r
        svd_T.solve(r, 1e-15, phid_d);
        break;
      case NO_RNS:  // phid_d = J_m^+ r
        svd_J.solve(r, 1e-15, phid_d);
        break;
      case DLS:
      case W_GRADIENT:  // phid_d = R_rns J~^# r
        lam = svd_T.damped_solve(r, sp.sigma0, sp.lambda_max, phid_d);
        break;
      case SR_TP:  // phid_d = R_rns J_m^# r
        lam = svd_J.damped_solve(r, sp.sigma0, sp.lambda_max, phid_d);
        break;
    }
    if (sp.reactionless && ns) project(phid_d);
    if (sp.law == W_GRADIENT && sp.k_w > 0) {
      if (!q) throw std::invalid_argument("law: w-gradient needs the state q (its gradient of w)");
      climb_w(*q);
    }
  }

  // The Cholesky factor of G = A A^T for a wide A (m x n, m <= min(n, 6)), its inverse and what tells whether
  // the normal equations may stand in for the SVD: L L^T = G (by hand, on the stack), Li = L^-1,
  // prod = prod L_ii = sqrt(det G) = the product of A's singular values, t = trace(G^-1) = |L^-1|_F^2
  // = sum 1 / s_i^2 (so s_min^2 >= 1 / t) and k2 = trace(G) t >= kappa(A)^2 = s_max^2 / s_min^2 (each trace
  // over-estimates its extreme eigenvalue by at most a factor m). `ok` false: a tall or empty A, or a pivot
  // not positive (A numerically rank deficient).
  struct SmallChol {
    double L[6][6], Li[6][6];
    double prod = 1.0, t = 0.0, k2 = 0.0;
    int m = 0;
    bool ok = false;

    // Each stage dispatches once on m to its body for M = m rows, whose loops the compiler then unrolls: the
    // sums and their order are those of the loops as written, whatever M (the bits do not depend on the unrolling).
    void compute(const MRef &A) {
      m = (int)A.rows();
      ok = false;
      if (m == 0 || m > 6 || m > A.cols()) return;
      switch (m) {
        case 1: factor<1>(A); break;
        case 2: factor<2>(A); break;
        case 3: factor<3>(A); break;
        case 4: factor<4>(A); break;
        case 5: factor<5>(A); break;
        case 6: factor<6>(A); break;
      }
    }

    // G = A A^T (its lower triangle), read column by column where A's entries lie (A is column-major); each entry
    // is summed over the columns in order, as A.row(i).dot(A.row(j)) sums it (the same result, bit for bit, on the
    // default build; with -DREACTIONLESS_NATIVE=ON the compiler may fuse multiply-adds in either differently);
    // then L column by column, and L^-1 column by column
    template <int M>
    void factor(const MRef &A) {
      double G[6][6];
      gram<M>(A, G);
      double trG = 0.0;
      for (int j = 0; j < M; ++j) {
        for (int i = j; i < M; ++i) {
          double g = G[i][j];
          for (int k = 0; k < j; ++k) g -= L[i][k] * L[j][k];
          if (i == j) {
            trG += G[j][j];
            if (!(g > 0.0)) return;
            L[j][j] = std::sqrt(g);
          } else {
            L[i][j] = g / L[j][j];
          }
        }
      }
      t = 0.0;
      prod = 1.0;
      for (int j = 0; j < M; ++j) {
        prod *= L[j][j];
        Li[j][j] = 1.0 / L[j][j];
        t += Li[j][j] * Li[j][j];
        for (int i = j + 1; i < M; ++i) {
          double acc = 0.0;
          for (int k = j; k < i; ++k) acc += L[i][k] * Li[k][j];
          Li[i][j] = -acc / L[i][i];
          t += Li[i][j] * Li[i][j];
        }
      }
      k2 = trG * t;
      ok = true;
    }

    // G's lower triangle for M rows, the sums as compute describes them: the rows in pairs (an odd last row alone),
    // G(2q, j) and G(2q + 1, j) of a pair q reaching row j summed together in one register
    template <int M>
    static void gram(const MRef &A, double G[6][6]) {
      using small::v2d;
      constexpr int P = M / 2;
      constexpr bool odd = M % 2;
      v2d acc[P > 0 ? P : 1][M];  // acc[q][j] = (G(2q, j), G(2q + 1, j)), for 2q + 1 >= j
      double last[M];             // G(M - 1, j), M odd
      const Eigen::Index n = A.cols(), lda = A.outerStride();
      const double *a = A.data();
      for (int j = 0; j < M; ++j) {  // column 0 of A
        const v2d aj = {a[j], a[j]};
        for (int q = 0; q < P; ++q)
          if (2 * q + 1 >= j) acc[q][j] = small::load2(a + 2 * q) * aj;
        if (odd) last[j] = a[M - 1] * a[j];
      }
      for (Eigen::Index c = 1; c < n; ++c) {
        const double *col = a + c * lda;
        v2d x[P > 0 ? P : 1];
        for (int q = 0; q < P; ++q) x[q] = small::load2(col + 2 * q);
        for (int j = 0; j < M; ++j) {
          const v2d aj = {col[j], col[j]};
          for (int q = 0; q < P; ++q)
            if (2 * q + 1 >= j) acc[q][j] += x[q] * aj;
          if (odd) last[j] += col[M - 1] * col[j];
        }
      }
      for (int j = 0; j < M; ++j) {
        for (int q = 0; q < P; ++q) {
          if (2 * q >= j) G[2 * q][j] = acc[q][j][0];
          if (2 * q + 1 >= j) G[2 * q + 1][j] = acc[q][j][1];
        }
        if (odd) G[M - 1][j] = last[j];
      }
    }

    // P = A^T G^-1 = A^T L^-T L^-1 = A^+ (A of full row rank; P sized n x m: allocates nothing)
    void pinv(const MRef &A, Mat &P) const {
      switch (m) {
        case 1: pinv_rows<1>(A, P); break;
        case 2: pinv_rows<2>(A, P); break;
        case 3: pinv_rows<3>(A, P); break;
        case 4: pinv_rows<4>(A, P); break;
        case 5: pinv_rows<5>(A, P); break;
        case 6: pinv_rows<6>(A, P); break;
      }
    }
    template <int M>
    void pinv_rows(const MRef &A, Mat &P) const {
      double Gi[6][6];
      for (int i = 0; i < M; ++i)
        for (int j = 0; j <= i; ++j) {  // (L^-T L^-1)_ij = sum_k Li_ki Li_kj over k >= max(i, j) = i
          double acc = 0.0;
          for (int k = i; k < M; ++k) acc += Li[k][i] * Li[k][j];
          Gi[i][j] = Gi[j][i] = acc;
        }
      const double *a = A.data();
      const Eigen::Index lda = A.outerStride(), ldp = P.outerStride();
      double *p = P.data();
      for (Eigen::Index c = 0; c < A.cols(); ++c) {
        const double *ac = a + c * lda;
        for (int j = 0; j < M; ++j) {
          double acc = 0.0;
          for (int i = 0; i < M; ++i) acc += ac[i] * Gi[i][j];
          p[c + j * ldp] = acc;
        }
      }
    }

    // x = A^T G^-1 r = A^T L^-T (L^-1 r) = A^+ r (A of full row rank), into x (sized n: allocates nothing)
    void solve(const MRef &A, const CRef &r, Vec &x) const {
      switch (m) {
        case 1: solve_rows<1>(A, r, x); break;
        case 2: solve_rows<2>(A, r, x); break;
        case 3: solve_rows<3>(A, r, x); break;
        case 4: solve_rows<4>(A, r, x); break;
        case 5: solve_rows<5>(A, r, x); break;
        case 6: solve_rows<6>(A, r, x); break;
      }
    }
    template <int M>
    void solve_rows(const MRef &A, const CRef &r, Vec &x) const {
      double z[6], y[6];
      for (int i = 0; i < M; ++i) {
        double acc = 0.0;
        for (int k = 0; k <= i; ++k) acc += Li[i][k] * r[k];
        z[i] = acc;
      }
      for (int i = 0; i < M; ++i) {
        double acc = 0.0;
        for (int k = i; k < M; ++k) acc += Li[k][i] * z[k];
        y[i] = acc;
      }
      const Eigen::Index n = A.cols(), lda = A.outerStride();
      const double *a = A.data();
      x.resize(n);
      double *xv = x.data();
      for (Eigen::Index c = 0; c < n; ++c) {  // x_c = sum_i y_i A(i, c), summed from 0.0 in order
        const double *ac = a + c * lda;
        double acc = 0.0;
        for (int i = 0; i < M; ++i) acc += y[i] * ac[i];
        xv[c] = acc;
      }
    }
  };

  // The Householder QR factor of A^T for a wide A (m x n, m <= n): A^T = Q R, Q = H_0 ... H_{m-1}, R m x m upper
  // triangular. Then A A^T = R^T R, so prod |R_ii| = sqrt(det(A A^T)) = the product of A's singular values, and
  // A^+ r = A^T (A A^T)^-1 r = Q R^-T r, the minimum-norm solution. Householder QR is backward stable, as the SVD
  // is: where A has full row rank, far from the SVD's rcond cut, the two give the same A^+ r to about kappa eps,
  // without squaring kappa as the normal equations do. The work arrays are members (sized once per size). Plain
  // loops on the columns of V; each dot product sums as Eigen's dynamic-size reduction does (small::dot).
  struct SmallQR {
    Mat V;                       // n x m: A^T, then R above the diagonal and the reflectors' vectors below
    Vec rdiag, beta;             // R's diagonal, the reflectors' 2 / |v|^2
    double prod = 1.0;
    int m = 0, n = 0;
    bool ok = false;

    void compute(const MRef &A) {
      m = (int)A.rows();
      n = (int)A.cols();
      ok = false;
      if (m == 0 || m > n) return;
      V.resize(n, m);
      rdiag.resize(m);
      beta.resize(m);
      double *v = V.data();
      const double *a = A.data();
      const Eigen::Index lda = A.outerStride();
      for (int c = 0; c < n; ++c)
        for (int i = 0; i < m; ++i) v[c + i * n] = a[i + c * lda];
      prod = 1.0;
      for (int k = 0; k < m; ++k) {
        double *x = v + k * n + k;  // V.col(k).tail(n - k)
        const int len = n - k;
        const double norm = std::sqrt(small::dot(x, x, len));
        if (!(norm > 0.0)) return;
        const double alpha = x[0] > 0.0 ? -norm : norm;  // H x = alpha e_1, v = x - alpha e_1 (no cancellation)
        x[0] -= alpha;
        const double vv = small::dot(x, x, len);
        beta[k] = 2.0 / vv;
        rdiag[k] = alpha;
        prod *= std::abs(alpha);
        for (int j = k + 1; j < m; ++j) {  // H_k on the columns to the right: R's row k, and what is left below
          double *c = v + j * n + k;
          small::axpy(-beta[k] * small::dot(x, c, len), x, c, len);
        }
      }
      ok = true;
    }

    // x = A^+ r = Q R^-T r (x sized n: allocates nothing once sized; x must not be r, which it overwrites)
    void solve(const CRef &r, Vec &x) const {
      x.setZero(n);
      double *z = x.data();
      const double *v = V.data();
      for (int i = 0; i < m; ++i) {  // R^T y = r, forward: R_ki = V(k, i) for k < i
        double acc = r[i];
        for (int k = 0; k < i; ++k) acc -= v[k + i * n] * z[k];
        z[i] = acc / rdiag[i];
      }
      for (int k = m - 1; k >= 0; --k) {  // Q [y; 0] = H_0 (H_1 (... H_{m-1} [y; 0]))
        const double *vk = v + k * n + k;
        double *t = z + k;
        const int len = n - k;
        small::axpy(-beta[k] * small::dot(vk, t, len), vk, t, len);
      }
    }
  };

  // Whether a QR factor may replace the SVD for the paper law's J~ where the normal equations may not (below
  // sigma0, or k2 above kappa2_max): the Cholesky factor of J~ J~^T exists (no pivot lost) and its bound on kappa^2,
  // k2 = trace(G) trace(G^-1) (over by at most m^2), is at most qr_kappa2_max = 1e6, so kappa <= 1e3: the QR's and
  // the SVD's J~^+ r then differ by about kappa eps <= 2e-13 relative, below the stage tests' tolerance, and every
  // singular value is at least 1e-3 of the largest, twelve orders above the SVD's rcond cut of 1e-15, which can
  // then drop none. Nearer rank loss the law takes the SVD, as before.
  static bool qr_ok(const SmallChol &c) { return c.ok && c.k2 <= qr_kappa2_max; }
  static constexpr double qr_kappa2_max = 1e6;

  // Whether the normal equations of `c` may replace the SVD (the paper law's J~^+ r and w, and its v):
  //   (1) with sigma0 > 0 (J~: sp.sigma0, dls's threshold, singular.DampedRNS.sigma0): t sigma0^2 <= 1, so
  //       s_min >= sigma0: no singular value is near the threshold where dls would start damping, and none
  //       anywhere near numpy's rcond 1e-15 cut, so the SVD path would drop none and compute the same
  //       J~^+ r = J~^T (J~ J~^T)^-1 r (sigma0 = 0, for v: only the product is used, no threshold);
  //   (2) k2 <= kappa2_max = 1e4: forming G squares the condition number, so the normal equations' error is
  //       about kappa^2 eps relative against the SVD's kappa eps (det G's too: its relative condition is
  //       trace(G^-1 dG) <= m kappa^2 eps); capping the bound on kappa^2 at 1e4 keeps the difference at
  //       rounding level, below the stage tests' 1e-12 (measured on the presets' swings: k2 up to 9e3,
  //       J~^+ r within 1e-14 of the exact value in rational arithmetic, as the SVD's; det within 7e-15).
  // Otherwise (near a singularity, a tall or rank-deficient matrix) the law takes the SVD, as before.
  static bool normal_ok(const SmallChol &c, double sigma0) {
    return c.ok && c.k2 <= kappa2_max && c.t * sigma0 * sigma0 <= 1.0;
  }
  static constexpr double kappa2_max = 1e4;

  // w of the dynamics (H_sm, J_m) at perturbed joints: the law's computation of w, on its own work arrays, with
  // Eigen's products where the law uses small::mm (the same bits on the presets' shapes, see small; elsewhere a
  // difference at rounding level, which the gradient divides by h: about 1e-16 / h, far below its own error).
  double w_at(const Mat &Hsm, const Mat &Jm) {
    if (!ns) {
      svd_We.compute(Jm, false);
      return svd_We.product();
    }
    Hhat_e.noalias() = sp.S * Hsm;
    svd_He.compute(Hhat_e, true);
    svd_He.pinv(1e-12, Hpinv_e);
    JmHp_e.noalias() = Jm * Hpinv_e;
    Jt_e = Jm;
    Jt_e.noalias() -= JmHp_e * Hhat_e;
    svd_We.compute(Jt_e, false);
    return svd_We.product();
  }

  // GradientRNS's forward-difference gradient of w over the joints (step h, the dynamics at q with
  // phi_j + h: CRBA's H_sm and the tip Jacobian, as ControlInput.evaluate gives them; the root
  // coordinates as in q, the held ones or the floating ones), in `grad`. w at q is the law's own.
  void w_gradient(const Vec &q) {
    to_pin(q, qe);
    for (int j = 0; j < n; ++j) {
      const int col = nx + inv[j];
      const double s = isign[j];
      qe[col] = s * (q[nx + j] + sp.h);  // canonical q[nx + j] += h
      if (gen) {
        gen_terms(qe, ve, data_eval, J6e, R_e, p_e);
      } else {
        pin::crba(model, data_eval, qe, pin::Convention::LOCAL);
        pin::computeFrameJacobian(model, data_eval, qe, frames[1], pin::LOCAL_WORLD_ALIGNED, J6e);
      }
      qe[col] = s * q[nx + j];
      const Mat &M = data_eval.M;
      for (int k = 0; k < n; ++k) {
        const int c = nx + inv[k];
        const double sk = isign[k];
        for (int i = 0; i < nx; ++i) H_sm_e(i, k) = sk * M(i, c);  // rows < nx: the upper triangle
        for (int i = 0; i < nr; ++i) J_m_e(i, k) = sk * J6e(sp.rows[i], c);
      }
      grad[j] = (w_at(H_sm_e, J_m_e) - w) / sp.h;
    }
  }

  // phid_d += k_w N2 grad w, N2 = R_rns - J~^+ J~ (rcond 1e-10), the motion scaled to max |.| <= max_rate.
  void climb_w(const Vec &q) {
    w_gradient(q);
    extra = grad;  // R_rns grad
    if (ns) project(extra);
    rate_t.noalias() = Jt * grad;  // J~^+ J~ grad
    svd_T.solve(rate_t, 1e-10, extra_t);
    extra -= extra_t;
    extra *= sp.k_w;
    const double norm = extra.cwiseAbs().maxCoeff();
    if (norm > sp.max_rate) extra *= sp.max_rate / norm;
    phid_d += extra;
  }

  // x <- R_rns x = x - Hpinv (Hhat x)
  void project(Vec &x) {
    small::mv(Hhat, x, tmp_s);        // Hhat x
    small::mv(Hpinv, tmp_s, x, true);  // x -= Hpinv (Hhat x)
  }

  // The qp law's sizes and work arrays (reactionless.qp.GripQP.problem): the grip's rows with a finite bound,
  // then one row per joint's rate; the equalities of the held axis.
  void qp_setup() {
    const int m = (int)sp.qp_C.rows();
    if (sp.qp_C.cols() != nx || sp.qp_lo.size() != m || sp.qp_hi.size() != m ||
        (sp.qp_limits.rows() && (sp.qp_limits.rows() != n || sp.qp_limits.cols() != 2)))
      throw std::invalid_argument("spatial spec: qp_C, qp_lo, qp_hi or qp_limits of the wrong size");
    if (!(sp.qp_mu > 0) || !(sp.qp_horizon > 0) || !(sp.qp_rate_fraction > 0))
      throw std::invalid_argument("spatial spec: qp_mu, qp_horizon and qp_rate_fraction must be > 0");
    qp_rows.clear();
    for (int i = 0; i < m; ++i)
      if (std::isfinite(sp.qp_lo[i]) || std::isfinite(sp.qp_hi[i])) qp_rows.push_back(i);
    qp_neq = sp.qp_hold ? ns : 0;
    const int nin = (int)qp_rows.size() + n;
    qP = Mat::Zero(n, n), qAeq = Mat::Zero(qp_neq, n), qA = Mat::Zero(nin, n), qGH = Mat::Zero(m, n);
    qq = Vec::Zero(n), qbeq = Vec::Zero(qp_neq), qlo = Vec::Zero(nin), qhi = Vec::Zero(nin), qx = Vec::Zero(n);
    qbase = Vec::Zero(m), qstat = Vec::Zero(m), qres = Vec::Zero(nin), qres_eq = Vec::Zero(qp_neq);
    qsolver = std::make_unique<reactionless::DenseQP>(n, qp_neq, nin, sp.qp_eps_abs, sp.qp_eps_primal_inf);
  }

  // Stage: the qp law (reactionless.qp.GripQP) on the servo's acceleration of the nominal law, phidd_c: the
  // QP's answer replaces it, or phidd_c stays when it already meets every constraint (it is then the QP's
  // unique minimiser: QPProblem.feasible, the same rule). False: the QP has no answer (qp_status says why).
  bool qp_filter(const CRef &phi, const CRef &phid) {
    constexpr double big = 1e20;  // ProxQP's "no bound" (QPProblem._proxqp's)
    if (!phidd_c.allFinite()) return true;  // the nominal law failed: the run ends diverged, as that law's would
    const int ng = (int)qp_rows.size();
    qP.noalias() = J_m.transpose() * J_m;
    qP.diagonal().array() += sp.qp_mu;
    qP *= 2.0;
    qq.noalias() = -qP * phidd_c;
    if (qp_neq) {  // S (H_sm a + c_s) + km Hhat phid = 0
      qAeq = Hhat;
      qbeq.noalias() = sp.S * c_s;
      if (weighs) qbeq.noalias() -= sp.S * weight_s;  // beyond the weight (control.swing_bias)
      tmp_s.noalias() = Hhat * phid;
      qbeq += sp.km * tmp_s;
      qbeq = -qbeq;
    }
    qGH.noalias() = sp.qp_C * H_sm;
    qbase.noalias() = sp.qp_C * c_s;
    const bool beyond = sp.spring && weighs;
    if (beyond) qstat.noalias() = sp.qp_C * weight_s;
    for (int i = 0; i < ng; ++i) {
      const int g = qp_rows[i];
      qA.row(i) = qGH.row(g);
      if (beyond) {
        const double st = qstat[g];
        const double peak = sp.qp_step * st;  // a new grip's spring overshoots the load it takes at once
        const double half = std::min(sp.qp_hi[g] * sp.qp_gain - std::max(0.0, peak),
                                     std::min(0.0, peak) - sp.qp_lo[g] * sp.qp_gain) / sp.qp_gain;
        qlo[i] = st - half - qbase[g];
        qhi[i] = st + half - qbase[g];
      } else {
        qlo[i] = sp.qp_lo[g] - qbase[g];
        qhi[i] = sp.qp_hi[g] - qbase[g];
      }
    }
    const double rmax = sp.qp_rate_fraction * sp.max_joint_rate;
    for (int j = 0; j < n; ++j) {
      double lo = -rmax, hi = rmax;
      if (sp.qp_limits.rows()) {
        // the velocity damper, never asking a joint already past its aim to move back (GripQP.problem)
        lo = std::max(lo, std::min(0.0, (sp.qp_limits(j, 0) - phi[j]) / sp.qp_horizon));
        hi = std::min(hi, std::max(0.0, (sp.qp_limits(j, 1) - phi[j]) / sp.qp_horizon));
      }
      qA.row(ng + j).setZero();
      qA(ng + j, j) = sp.dt;
      qlo[ng + j] = lo - phid[j];
      qhi[ng + j] = hi - phid[j];
    }
    // the nominal acceleration when it meets every constraint (QPProblem.feasible)
    qres.noalias() = qA * phidd_c;
    bool feasible = ((qres - qlo).array() >= 0.0).all() && ((qhi - qres).array() >= 0.0).all();
    if (feasible && qp_neq) {
      qres_eq.noalias() = qAeq * phidd_c;
      for (int i = 0; i < qp_neq && feasible; ++i) {
        const double scale = std::abs(qbeq[i]) + (qAeq.row(i).cwiseAbs() * phidd_c.cwiseAbs()).value();
        feasible = std::abs(qres_eq[i] - qbeq[i]) <= 1e-12 * scale;
      }
    }
    if (feasible) {
      phid_d = phid + sp.dt * phidd_c;  // the rate it commands: one step ahead (GripQP's phid_d)
      return true;
    }
    for (int i = 0; i < qlo.size(); ++i) {
      if (qlo[i] > qhi[i]) {  // an empty row (a static load beyond a limit): infeasible as posed (QPProblem.solve)
        qp_status = 2;        // ProxQP's PROXQP_PRIMAL_INFEASIBLE
        return false;
      }
      qlo[i] = std::max(qlo[i], -big);  // an infinite bound: ProxQP's large one
      qhi[i] = std::min(qhi[i], big);
    }
    qp_status = qsolver->solve(qP, qq, qAeq, qbeq, qA, qlo, qhi, qx);
    if (qp_status != 0) return false;
    if (!qx.allFinite()) {
      qp_status = -1;
      return false;
    }
    phidd_c = qx;
    phid_d = phid + sp.dt * phidd_c;
    return true;
  }

  // Stage: the servo (control.ComputedTorqueServo) after `law`: the commanded phidd (in phidd_c, projected
  // with reactionless control; the qp law's answer with law QP) and tau (eq. 2; F_s null: the rigid grip).
  // False: the qp law has no answer (qp_status; tau is not computed).
  bool servo(const CRef &phi, const CRef &phid, const Vec *Fs) {
    phidd_c = sp.kv * (phid_d - phid);
    if (sp.reactionless && sp.project && ns) {  // phidd = R phidd_c - Hpinv (S c_s + km Hhat phid)
      // small::mv's sums, each product's sum formed first and then added, as Eigen's matrix-vector kernel adds it
      small::mv(Hhat, phidd_c, tmp_s);
      small::mv(sp.S, c_s, tmp_s2);
      tmp_s += tmp_s2;
      if (weighs) {  // the reaction beyond the weight (control.swing_bias)
        small::mv(sp.S, weight_s, tmp_s2);
        tmp_s -= tmp_s2;
      }
      small::mv(Hhat, phid, tmp_s2);
      tmp_s += sp.km * tmp_s2;
      small::mv(Hpinv, tmp_s, phidd_c, true);
    }
    if (qp_on && !qp_filter(phi, phid)) return false;
    // tau = H_m phidd + c_m, in Pinocchio's order on CRBA's upper triangle
    joints_to_pin(phidd_c, phidd_p);
    tau_p.noalias() = data.M.bottomRightCorner(n, n).selfadjointView<Eigen::Upper>() * phidd_p;
    tau_p += data.nle.tail(n);
    joints_from_pin(tau_p, tau);
    if (Fs) {  // + H_sm^T H_s^-1 (F_s - H_sm phidd - c_s): eq. 2 with the spring
      Mat6 Hs = data.M.topLeftCorner(nx, nx).selfadjointView<Eigen::Upper>();
      Vec6d g = *Fs - c_s;
      g.noalias() -= H_sm * phidd_c;
      hs_llt.compute(Hs);
      const Vec6d z = hs_llt.solve(g);
      tau.noalias() += H_sm.transpose() * z;
    }
    return true;
  }

  // Stage: one RK4 step of the held plant, state y = [phi, phid], torque held; k1a: the
  // accelerations at y if known (the log's), else computed.
  // RK4 runs on the state in Pinocchio's order and signs: the map is exact (a permutation and sign flips) and each
  // of RK4's sums is per coordinate, with rounding symmetric in sign, so y's bits are those of RK4 in canonical
  // order, up to the sign of an exact zero (a sum cancelling to +0 comes back -0 through a sign flip: the same
  // number), with two maps of the state each way instead of four per stage.
  void step(Vec &y, const CRef &tq, const Vec *k1a) {
    joints_to_pin(y.head(n), yp.head(n));
    joints_to_pin(y.tail(n), yp.tail(n));
    joints_to_pin(tq, tf);
    if (k1a) joints_to_pin(*k1a, k1p);
    rk4(yp, [&](const CRef &q, const CRef &v, Eigen::Ref<Vec> a) { pin_fixed_accel(q, v, tf, a); }, k1a ? &k1p : nullptr,
        n, sp.dt);
    joints_from_pin(yp.head(n), y.head(n));
    joints_from_pin(yp.tail(n), y.tail(n));
  }

  // Stage: one RK4 step of the spring plant, state y = [x_s, phi, xd_s, phid], torque held.
  void spring_step(Vec &y, const CRef &tq, const Vec *k1a) {
    rk4(y, [&](const CRef &q, const CRef &v, Eigen::Ref<Vec> a) { spring_accel(q, v, tq, a); }, k1a, nv, sp.dt);
  }

  // The gear's torque on the links, tau_j = k delta + d deltad from the twist delta = theta - phi
  // (reactionless.flexible.joint_torque).
  void joint_torque(const CRef &twist, const CRef &twist_rate) {
    tau_j = sp.fk.cwiseProduct(twist) + sp.fd.cwiseProduct(twist_rate);
  }

  // Stage: accelerations of the flexible plant (reactionless.sim.phase.flexible_rates), positions
  // [(x_s,) phi, delta], rates likewise, delta = theta - phi the gears' twists, motor torque tm: the links
  // under the gear's torque, the rotors under tm less it, so the twists at thetadd - phidd.
  void flex_accel(const CRef &qh, const CRef &vh, const CRef &tm, Eigen::Ref<Vec> a) {
    joint_torque(qh.tail(n), vh.tail(n));
    if (sp.spring) spring_accel(qh.head(nv), vh.head(nv), tau_j, a.head(nv));
    else fixed_accel(qh.head(n), vh.head(n), tau_j, a.head(n));
    a.tail(n) = (tm - tau_j).cwiseQuotient(sp.fB) - a.segment(nq - n, n);
  }

  // Stage: one control period of the flexible plant, `substeps` RK4 steps, the motor torque held.
  void flex_step(Vec &y, const CRef &tm) {
    const double h = sp.dt / sp.substeps;
    for (int i = 0; i < sp.substeps; ++i)
      rk4(y, [&](const CRef &q, const CRef &v, Eigen::Ref<Vec> a) { flex_accel(q, v, tm, a); }, nullptr, half, h);
  }

  // One RK4 step of a plant whose state y is [positions, rates], `half` of each: `accel(q, v, a)`
  // writes the accelerations; k1a: those at y if known, else computed.
  template <class Accel>
  void rk4(Vec &y, Accel accel, const Vec *k1a, int half, double h) {
    for (Vec *k : {&k1, &k2, &k3, &k4, &yt}) k->resize(2 * half);
    auto f = [&](const Vec &z, Vec &d) {
      d.head(half) = z.tail(half);
      accel(z.head(half), z.tail(half), d.tail(half));
    };
    if (k1a) {
      k1.head(half) = y.tail(half);
      k1.tail(half) = *k1a;
    } else {
      f(y, k1);
    }
    yt = y + 0.5 * h * k1;
    f(yt, k2);
    yt = y + 0.5 * h * k2;
    f(yt, k3);
    yt = y + h * k3;
    f(yt, k4);
    y += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
  }

  void pose_error(const Vec3 &p_d, const Mat3 &R_d, Vec &err) const {
    Vec6 e6;
    e6.head<3>() = p_d - tip_p;
    e6.tail<3>() = pin::log3(Mat3(R_d * tip_R.transpose()));
    for (int i = 0; i < nr; ++i) err[i] = e6[sp.rows[i]];
  }

  // The Python loop's checks, in its order: rates (simulation.rate_verdict), the grip's limits
  // (reaction.GripLimits.exceeded), w and the joint limits (simulation.posture_verdict), the reach target.
  bool rate_fails(const CRef &phid) const {
    return phid.cwiseAbs().maxCoeff() > sp.max_joint_rate || phid_d.cwiseAbs().maxCoeff() > sp.max_joint_rate;
  }
  bool posture_fails(double w_, const CRef &phi) const {
    if (w_ < sp.min_w) return true;
    for (int j = 0; j < sp.limits.rows(); ++j)
      if (phi[j] < sp.limits(j, 0) || phi[j] > sp.limits(j, 1)) return true;
    return false;
  }
  // planar (t, n, m), or spatial (t1, t2, n, m1, m2, mn) with round limits: the norms of the tangential force and
  // of the moment (GripLimits._parts)
  bool grip_exceeded(const Vec6d &F) const {
    if (nx == 3)
      return std::abs(F[0]) > sp.grip_limits[0] || -F[1] > sp.grip_limits[1] || std::abs(F[2]) > sp.grip_limits[2];
    return std::hypot(F[0], F[1]) > sp.grip_limits[0] || -F[2] > sp.grip_limits[1] ||
           std::hypot(std::hypot(F[3], F[4]), F[5]) > sp.grip_limits[2];
  }
  bool at_target(double t, const Vec3 &p, const Mat3 &R) const {
    if (t < sp.reach_t_from - 1e-12) return false;
    if ((sp.reach_p - p).norm() > sp.reach_pos_tol) return false;
    return pin::log3(Mat3(sp.reach_R * R.transpose())).norm() <= sp.reach_ang_tol;
  }

  // A generalised force on the root -> the world wrench at the grip (W6) and its surface components.
  void wrench(const Vec &F, Vec6 &W6, Vec6d &comp) {
    Vec6d W = root_lu.solve(F);
    if (sp.planar) {
      W6 << W[0], W[1], 0.0, 0.0, 0.0, W[2];
      const Vec3 f = sp.surface.transpose() * W6.head<3>(), m = sp.surface.transpose() * W6.tail<3>();
      comp.resize(3);
      comp << f[0], f[1], m[2];
    } else {
      W6 = W;
      comp.noalias() = surfaceT * W6;
    }
  }

  SpatialOut run() {
    SpatialOut out;
    const int N = sp.N + 1;
    auto z = [&](RowMat &m, int cols) { m = RowMat::Zero(N, cols); };
    z(out.t, 1); z(out.phi, n); z(out.phid, n); z(out.tau, n); z(out.phid_d, n); z(out.x_s, nx); z(out.xd_s, nx);
    z(out.reaction, nx); z(out.reaction_spring, nx); z(out.reaction_world, 6); z(out.reaction_axis, 1);
    z(out.tip_position, 3); z(out.tip_rotation, 9); z(out.desired_position, 3); z(out.desired_rotation, 9);
    z(out.u, 1); z(out.v_m, 1); z(out.w, 1); z(out.theta, n); z(out.thetad, n);
    const bool spring = sp.spring, flex = sp.flexible, motor = flex && sp.motor_sensing;
    // state, positions then rates: [phi, phid] held, [x_s, phi, xd_s, phid] on the spring; with flexible
    // joints the motors' angles follow the positions and their rates the rates (the Python loop's layout)
    Vec y(2 * half);
    if (spring) {
      y.head(nx) = sp.x_s;
      y.segment(half, nx) = sp.xd_s0;
    }
    y.segment(nq - n, n) = sp.phi0;
    y.segment(half + nq - n, n) = sp.phid0;
    if (flex) {  // the twists theta - phi
      y.segment(nq, n) = sp.theta0 - sp.phi0;
      y.tail(n) = sp.thetad0 - sp.phid0;
    }
    Vec q(nv), vel(nv), acc(spring ? nv : n), F(nx);
    q.head(nx) = sp.x_s;
    vel.head(nx).setZero();
    Vec3 p_d;
    Mat3 R_d;
    Vec6 twist, W6;
    Vec6d comp;
    J6.setZero();
    for (int k = 0; k < N; ++k) {
      const double t = sp.t0 + k * sp.dt;
      if (!small::finite(y)) {
        out.code = NONFINITE_STATE;
        out.t_stop = t;
        break;
      }
      if (spring) {
        q = y.head(nv);
        vel = y.segment(half, nv);
      } else {
        q.tail(n) = y.head(n);
        vel.tail(n) = y.segment(half, n);
      }
      const auto phi = q.tail(n), phid = vel.tail(n);
      if (flex) {
        th = phi + y.segment(nq, n);
        thd = phid + y.tail(n);
      }
      // what the controller reads: the links, or the motors (then the links' terms are kept for the log)
      if (motor) {
        terms(q, vel);
        H_sm_t = H_sm;
        c_s_t = c_s;
        tip_p_t = tip_p;
        tip_R_t = tip_R;
        qc = q;
        vc = vel;
        qc.tail(n) = th;
        vc.tail(n) = thd;
      }
      const Vec &qs = motor ? qc : q, &vs = motor ? vc : vel;
      terms(qs, vs);
      desired(t, p_d, R_d, twist);
      pose_error(p_d, R_d, e);
      for (int i = 0; i < nr; ++i) xd_d[i] = twist[sp.rows[i]];
      law(H_sm, J_m, e, xd_d, &qs);
      if (spring) spring_force(q.head(nx), vel.head(nx), F_s);
      if (!servo(qs.tail(n), vs.tail(n), spring ? &F_s : nullptr)) {
        out.code = INFEASIBLE;
        out.t_stop = t;
        out.qp_status = qp_status;
        break;
      }
      if (flex) tau += sp.fB.cwiseProduct(phidd_c);  // the rigid model's torque with the rotors' inertia
      if (!small::finite(tau) || !small::finite(phid_d)) {
        out.code = NONFINITE_CONTROL;
        out.t_stop = t;
        out.w_stop = w;
        break;
      }
      // the accelerations under tau (with flexible joints: the gear's torque): the log's, and the first RK4 stage
      const Vec *tq = &tau;
      if (flex) {
        joint_torque(y.segment(nq, n), y.tail(n));
        tq = &tau_j;
      }
      if (spring) spring_accel(q, vel, *tq, acc);
      else fixed_accel(phi, phid, *tq, acc);
      small::mv(motor ? H_sm_t : H_sm, acc.tail(n), F);  // F = c_s + H_sm phidd (the sum formed, then added)
      F += motor ? c_s_t : c_s;
      wrench(F, W6, comp);
      out.t(k, 0) = t;
      out.phi.row(k) = phi;
      out.phid.row(k) = phid;
      out.tau.row(k) = tau;
      out.phid_d.row(k) = phid_d;
      out.x_s.row(k) = q.head(nx);
      out.xd_s.row(k) = vel.head(nx);
      out.reaction.row(k) = comp;
      out.reaction_world.row(k) = W6;
      if (ns) {
        small::mv(sp.S, F, tmp_s);
        out.reaction_axis(k, 0) = tmp_s.norm();
      }
      if (spring) {
        wrench(F_s, W6, comp);
        out.reaction_spring.row(k) = comp;
      }
      const Vec3 &tp_log = motor ? tip_p_t : tip_p;
      const Mat3 &tR_log = motor ? tip_R_t : tip_R;
      out.tip_position.row(k) = tp_log;
      out.desired_position.row(k) = p_d;
      if (flex) {  // (no temporary vector: the step allocates nothing)
        out.theta.row(k) = th;
        out.thetad.row(k) = thd;
      } else {
        out.theta.row(k) = phi;
        out.thetad.row(k) = phid;
      }
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
          out.tip_rotation(k, 3 * i + j) = tR_log(i, j);
          out.desired_rotation(k, 3 * i + j) = R_d(i, j);
        }
      out.u(k, 0) = u;
      out.v_m(k, 0) = v;
      out.w(k, 0) = w;
      out.samples = k + 1;
      if (rate_fails(phid)) {
        out.code = CHECK_FAILED;
        break;
      }
      if (sp.grip_limited && grip_exceeded(comp)) {  // the force the grip transmits: the spring's, or the rigid one
        out.code = DETACHED;
        break;
      }
      if (posture_fails(w, phi)) {
        out.code = CHECK_FAILED;
        break;
      }
      if (sp.reach && at_target(t, tp_log, tR_log)) {
        out.reached = true;
        break;
      }
      if (k == N - 1) break;
      if (flex) flex_step(y, tau);
      else if (spring) spring_step(y, tau, &acc);
      else step(y, tau, &acc);
    }
    if (out.samples < N)  // the series end at the last sample logged
      for (RowMat *m : {&out.t, &out.phi, &out.phid, &out.tau, &out.phid_d, &out.x_s, &out.xd_s, &out.reaction,
                        &out.reaction_spring, &out.reaction_world, &out.reaction_axis, &out.tip_position,
                        &out.tip_rotation, &out.desired_position, &out.desired_rotation, &out.u, &out.v_m, &out.w,
                        &out.theta, &out.thetad})
        m->conservativeResize(out.samples, m->cols());
    return out;
  }

  // The floor: Pinocchio's own calls that one step needs (CRBA, bias, the tip Jacobian, four ABA of the
  // plant: the welded tree, or the gripping one on the spring) and nothing else, in microseconds per step.
  double floor_us(int steps) {
    return time_calls(steps, [&](const Vec &qpin, const Vec &vpin, const Vec &tpin, const Vec &qj, const Vec &vj,
                                 const Vec &tj) {
      pin::crba(model, data, qpin, pin::Convention::LOCAL);
      pin::nonLinearEffects(model, data, qpin, vpin);
      pin::computeFrameJacobian(model, data, qpin, frames[1], pin::LOCAL_WORLD_ALIGNED, J6);
      for (int s = 0; s < 4; ++s) {
        if (sp.spring) pin::aba(model, data_plant, qpin, vpin, tpin, pin::Convention::LOCAL);
        else pin::aba(fixed, fdata, qj, vj, tj, pin::Convention::LOCAL);
      }
    });
  }

  // The same calls as floor_us, on the generated library (the engine's own, loaded: `generated` true): terms
  // once (M, the bias, the tip's Jacobian and pose, moved to the phase's origin as a step moves them) and four
  // ABA, at the same state. floor_us over this is the most the generated dynamics can speed a step up, whatever
  // the rest of the step costs (the law, the servo, the log and the checks cost the same on either engine).
  double generated_floor_us(int steps) {
    if (!gen) throw std::invalid_argument("generated_floor_us: the engine runs without generated dynamics");
    return time_calls(steps, [&](const Vec &qpin, const Vec &vpin, const Vec &tpin, const Vec &qj, const Vec &vj,
                                 const Vec &tj) {
      gen_terms(qpin, vpin, data, J6, tip_R, tip_p);
      for (int s = 0; s < 4; ++s) {
        if (sp.spring) gen->aba.call({qpin.data(), vpin.data(), tpin.data()}, {data_plant.ddq.data()});
        else gen->aba_fixed.call({qj.data(), vj.data(), tj.data()}, {fdata.ddq.data()});
      }
    });
  }

  // Microseconds per call of calls(qpin, vpin, tpin, qj, vj, tj), `steps` times, at the phase's initial state in
  // Pinocchio's order (tau 1e-3 on every coordinate; qj, vj, tj the joints' part, for the welded tree).
  template <class Calls>
  double time_calls(int steps, Calls calls) {
    Vec q(nv), v(nv);
    q << sp.x_s, sp.phi0;
    v << Vec::Zero(nx), sp.phid0;
    Vec qpin(nv), vpin(nv), tpin = Vec::Constant(nv, 1e-3);
    to_pin(q, qpin);
    to_pin(v, vpin);
    const Vec qj = qpin.tail(n), vj = vpin.tail(n), tj = tpin.tail(n);
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i) calls(qpin, vpin, tpin, qj, vj, tj);
    const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    return us / steps;
  }

  SpatialSpec sp;
  Model model, fixed, weight;
  Data data, data_plant, fdata, data_eval, wdata;
  bool weighs = false;  // gravity: the weight model's generalised gravity g (Pinocchio's order), weight_s its root rows
  Vec g_pin, g_q, weight_s;  // data_eval: w-gradient's dynamics at perturbed joints
  std::vector<pin::FrameIndex> frames, fixed_frames;
  int n = 0, nx = 6, nv = 6, nr = 6, ns = 0;  // joints, root, both; task rows; reactionless rows
  std::vector<int> inv;                       // canonical joint j is Pinocchio's joint coordinate nx + inv[j]
  Vec isign;                                  // ... times isign[j]
  // terms
  Data::Matrix6x J6;
  Mat H_sm, J_m;
  Vec c_s, c_m;
  Mat3 tip_R = Mat3::Identity();
  Vec3 tip_p = Vec3::Zero();
  // law
  Mat Hhat, Hpinv, JmHp, Jt;
  Vec r, e, xd_d, phid_d, tmp_s, tmp_s2;
  double u = 1.0, v = 1.0, w = 1.0, lam = 0.0;  // lam: the damping of the last law (info["damping"])
  SmallSVD svd_H, svd_J, svd_T;
  SmallChol chol_J, chol_T;  // the paper law's normal equations (J_m J_m^T for v, J~ J~^T for w and J~^+)
  SmallChol chol_H;          // every law's Hhat Hhat^T (Hhat's pseudo-inverse and u), where normal_ok
  SmallQR qr_T;              // the paper law's J~^T, where qr_ok but not normal_ok
  enum { T_NORMAL = 0, T_QR = 1, T_SVD = 2 };
  int t_path = T_SVD;        // how the last law stage took J~ (the paper law; the others: always the SVD)
  bool svd_always = false;   // the laws on the SVD at every step (tests, timing)
  // w-gradient: the dynamics at perturbed joints, their w, the gradient and the motion it adds
  Vec qe, grad, extra, extra_t, rate_t;
  Data::Matrix6x J6e;
  Mat H_sm_e, J_m_e, Hhat_e, Hpinv_e, JmHp_e, Jt_e;
  SmallSVD svd_He, svd_We;
  // servo and plants
  Vec phidd_c, phidd_p, tau_p, tau, F_s, F_sa;
  // the qp law: on, its kept grip rows, equalities, work arrays and solver, and the last solve's status
  bool qp_on = false;
  std::vector<int> qp_rows;
  int qp_neq = 0, qp_status = 0;
  Mat qP, qAeq, qA, qGH;
  Vec qq, qbeq, qlo, qhi, qx, qbase, qstat, qres, qres_eq;
  std::unique_ptr<reactionless::DenseQP> qsolver;
  Eigen::LLT<Mat6> hs_llt;
  Vec qp, vp, tp, qf, vf, tf, tw, yp, k1p, k1, k2, k3, k4, yt;  // yp, k1p: step's state and k1 in Pinocchio's order
  // flexible joints: the state's halves (nq links' positions, half in all), the gear's torque, the motors,
  // the controller's state with motor sensing and the links' terms kept for the log
  int nq = 0, half = 0;
  Vec tau_j, th, thd, qc, vc, c_s_t;
  Mat H_sm_t;
  Vec3 tip_p_t = Vec3::Zero();
  Mat3 tip_R_t = Mat3::Identity();
  // reaction
  Eigen::PartialPivLU<Mat6> root_lu;
  Mat surfaceT;
  // generated dynamics (null: Pinocchio's generic algorithms); the phase's origin; w-gradient's zero rates
  std::shared_ptr<GeneratedDynamics> gen;
  Mat3 origin_R = Mat3::Identity(), R_gen = Mat3::Identity(), R_e = Mat3::Identity();
  Vec3 origin_p = Vec3::Zero(), p_gen = Vec3::Zero(), p_e = Vec3::Zero();
  bool origin_identity = true;
  // the swing's plane and rotation (sp.origin, rotvec, basis, R0) at fixed size: the desired pose's products
  // then need no heap (a dynamic matrix times a fixed one makes a dynamic temporary)
  Vec3 traj_origin = Vec3::Zero(), traj_rotvec = Vec3::Zero();
  Mat3 traj_basis = Mat3::Identity(), traj_R0 = Mat3::Identity();
  Vec ve;
};

// The stage bindings check their arguments' sizes (the stages themselves index without checks).
static void need(Eigen::Index rows, Eigen::Index cols, int want_rows, int want_cols, const char *what) {
  if (rows != want_rows || cols != want_cols)
    throw std::invalid_argument(std::string(what) + ": expected " + std::to_string(want_rows) + " x " +
                                std::to_string(want_cols) + ", got " + std::to_string(rows) + " x " +
                                std::to_string(cols));
}
static void need(const Vec &x, int size, const char *what) { need(x.size(), 1, size, 1, what); }

void bind_spatial(nb::module_ &m) {
  // the law codes, so that Python's registry (reactionless.laws) is tested against them, not kept equal by hand
  nb::enum_<Law>(m, "Law")
      .value("PAPER", PAPER)
      .value("NO_RNS", NO_RNS)
      .value("DLS", DLS)
      .value("SR_TP", SR_TP)
      .value("W_GRADIENT", W_GRADIENT)
      .value("QP", QP);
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
      .def_rw("spring", &SpatialSpec::spring)
      .def_rw("kp", &SpatialSpec::kp)
      .def_rw("kc", &SpatialSpec::kc)
      .def_rw("anchor", &SpatialSpec::anchor)
      .def_rw("xd_s0", &SpatialSpec::xd_s0)
      .def_rw("a", &SpatialSpec::a)
      .def_rw("b", &SpatialSpec::b)
      .def_rw("psi", &SpatialSpec::psi)
      .def_rw("rx", &SpatialSpec::rx)
      .def_rw("ry", &SpatialSpec::ry)
      .def_rw("theta1", &SpatialSpec::theta1)
      .def_rw("theta2", &SpatialSpec::theta2)
      .def_rw("traj_t0", &SpatialSpec::traj_t0)
      .def_rw("traj_duration", &SpatialSpec::traj_duration)
      .def_rw("traj_min_jerk", &SpatialSpec::traj_min_jerk)
      .def_rw("origin", &SpatialSpec::origin)
      .def_rw("rotvec", &SpatialSpec::rotvec)
      .def_rw("basis", &SpatialSpec::basis)
      .def_rw("R0", &SpatialSpec::R0)
      .def_rw("law", &SpatialSpec::law)
      .def_rw("sigma0", &SpatialSpec::sigma0)
      .def_rw("lambda_max", &SpatialSpec::lambda_max)
      .def_rw("k_w", &SpatialSpec::k_w)
      .def_rw("h", &SpatialSpec::h)
      .def_rw("max_rate", &SpatialSpec::max_rate)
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
      .def_rw("limits", &SpatialSpec::limits)
      .def_rw("grip_limited", &SpatialSpec::grip_limited)
      .def_rw("grip_limits", &SpatialSpec::grip_limits)
      .def_rw("reach", &SpatialSpec::reach)
      .def_rw("reach_p", &SpatialSpec::reach_p)
      .def_rw("reach_R", &SpatialSpec::reach_R)
      .def_rw("reach_pos_tol", &SpatialSpec::reach_pos_tol)
      .def_rw("reach_ang_tol", &SpatialSpec::reach_ang_tol)
      .def_rw("reach_t_from", &SpatialSpec::reach_t_from)
      .def_rw("flexible", &SpatialSpec::flexible)
      .def_rw("motor_sensing", &SpatialSpec::motor_sensing)
      .def_rw("fk", &SpatialSpec::fk)
      .def_rw("fd", &SpatialSpec::fd)
      .def_rw("fB", &SpatialSpec::fB)
      .def_rw("theta0", &SpatialSpec::theta0)
      .def_rw("thetad0", &SpatialSpec::thetad0)
      .def_rw("substeps", &SpatialSpec::substeps)
      .def_rw("generated", &SpatialSpec::generated)
      .def_rw("weight", &SpatialSpec::weight)
      .def_rw("gravity", &SpatialSpec::gravity)
      .def_rw("gen_R", &SpatialSpec::gen_R)
      .def_rw("gen_p", &SpatialSpec::gen_p)
      .def_rw("qp_hold", &SpatialSpec::qp_hold)
      .def_rw("qp_mu", &SpatialSpec::qp_mu)
      .def_rw("qp_eps_abs", &SpatialSpec::qp_eps_abs)
      .def_rw("qp_eps_primal_inf", &SpatialSpec::qp_eps_primal_inf)
      .def_rw("qp_horizon", &SpatialSpec::qp_horizon)
      .def_rw("qp_rate_fraction", &SpatialSpec::qp_rate_fraction)
      .def_rw("qp_C", &SpatialSpec::qp_C)
      .def_rw("qp_lo", &SpatialSpec::qp_lo)
      .def_rw("qp_hi", &SpatialSpec::qp_hi)
      .def_rw("qp_gain", &SpatialSpec::qp_gain)
      .def_rw("qp_step", &SpatialSpec::qp_step)
      .def_rw("qp_limits", &SpatialSpec::qp_limits);
  nb::class_<SpatialOut>(m, "SpatialOut")
      .def_ro("code", &SpatialOut::code)
      .def_ro("samples", &SpatialOut::samples)
      .def_ro("reached", &SpatialOut::reached)
      .def_ro("t_stop", &SpatialOut::t_stop)
      .def_ro("w_stop", &SpatialOut::w_stop)
      .def_ro("qp_status", &SpatialOut::qp_status)
      .def_ro("t", &SpatialOut::t)
      .def_ro("phi", &SpatialOut::phi)
      .def_ro("phid", &SpatialOut::phid)
      .def_ro("tau", &SpatialOut::tau)
      .def_ro("phid_d", &SpatialOut::phid_d)
      .def_ro("x_s", &SpatialOut::x_s)
      .def_ro("xd_s", &SpatialOut::xd_s)
      .def_ro("reaction", &SpatialOut::reaction)
      .def_ro("reaction_spring", &SpatialOut::reaction_spring)
      .def_ro("reaction_world", &SpatialOut::reaction_world)
      .def_ro("reaction_axis", &SpatialOut::reaction_axis)
      .def_ro("tip_position", &SpatialOut::tip_position)
      .def_ro("tip_rotation", &SpatialOut::tip_rotation)
      .def_ro("desired_position", &SpatialOut::desired_position)
      .def_ro("desired_rotation", &SpatialOut::desired_rotation)
      .def_ro("u", &SpatialOut::u)
      .def_ro("v_m", &SpatialOut::v_m)
      .def_ro("w", &SpatialOut::w)
      .def_ro("theta", &SpatialOut::theta)
      .def_ro("thetad", &SpatialOut::thetad);
  nb::class_<SpatialEngine>(m, "SpatialEngine")
      .def(nb::init<const SpatialSpec &>(), nb::arg("spec"))
      .def("terms", [](SpatialEngine &e, const Vec &q, const Vec &v) {
        need(q, e.nv, "terms: q");
        need(v, e.nv, "terms: v");
        e.terms(q, v);
        return std::make_tuple(e.full_H(), e.full_c(), e.full_J(), Mat(e.tip_R), Vec(e.tip_p));
      }, nb::arg("q"), nb::arg("v"), "Stage: (H, c, J_tip, tip R, tip p), canonical order.")
      .def("fixed_accel", [](SpatialEngine &e, const Vec &phi, const Vec &phid, const Vec &tau) {
        if (e.sp.spring) throw std::invalid_argument("fixed_accel: this engine's gripper is on the spring");
        need(phi, e.n, "fixed_accel: phi");
        need(phid, e.n, "fixed_accel: phid");
        need(tau, e.n, "fixed_accel: tau");
        Vec a(e.n);
        e.fixed_accel(phi, phid, tau, a);
        return a;
      }, nb::arg("phi"), nb::arg("phid"), nb::arg("tau"), "Stage: joint accelerations, the gripper held.")
      .def("spring_accel", [](SpatialEngine &e, const Vec &q, const Vec &v, const Vec &tau) {
        if (!e.sp.spring) throw std::invalid_argument("spring_accel: this engine's gripper is held rigidly");
        need(q, e.nv, "spring_accel: q");
        need(v, e.nv, "spring_accel: v");
        need(tau, e.n, "spring_accel: tau");
        Vec a(e.nv);
        e.spring_accel(q, v, tau, a);
        return a;
      }, nb::arg("q"), nb::arg("v"), nb::arg("tau"),
           "Stage: accelerations [xdd_s, phidd] on the spring-damper grip, F_s from (q, v)'s root part.")
      .def("desired", [](const SpatialEngine &e, double t) {
        Vec3 p;
        Mat3 R;
        Vec6 tw;
        e.desired(t, p, R, tw);
        return std::make_tuple(Vec(p), Mat(R), Vec(tw));
      }, nb::arg("t"), "Stage: desired (p, R, twist).")
      .def("law", [](SpatialEngine &e, const Mat &H_sm, const Mat &J_m, const Vec &err, const Vec &xd_d,
                     std::optional<Vec> q) {
        need(H_sm.rows(), H_sm.cols(), e.nx, e.n, "law: H_sm");
        need(J_m.rows(), J_m.cols(), e.nr, e.n, "law: J_m");
        need(err, e.nr, "law: error");
        need(xd_d, e.nr, "law: xd_d");
        if (q) need(*q, e.nv, "law: q");
        e.law(H_sm, J_m, err, xd_d, q ? &*q : nullptr);
        const int n = e.n;
        Mat R = Mat::Identity(n, n), Hp = Mat::Zero(n, 0);
        if (e.sp.reactionless && e.ns) {
          R.noalias() -= e.Hpinv * e.Hhat;
          Hp = e.Hpinv;
        }
        return std::make_tuple(e.phid_d, R, Hp, e.u, e.v, e.w, e.lam);
      }, nb::arg("H_sm"), nb::arg("J_m"), nb::arg("error"), nb::arg("xd_d"), nb::arg("q") = nb::none(),
           "Stage: (phid_d, R_rns, Hhat^+, u, v, w, damping); q (canonical [x_s, phi]): where w-gradient "
           "evaluates the dynamics at perturbed joints (needed by it alone).")
      .def("servo", [](SpatialEngine &e, const Vec &q, const Vec &v, const Mat &H_sm, const Mat &J_m, const Vec &err,
                       const Vec &xd_d, std::optional<Vec> F_s) {
        need(q, e.nv, "servo: q");
        need(v, e.nv, "servo: v");
        need(H_sm.rows(), H_sm.cols(), e.nx, e.n, "servo: H_sm");
        need(J_m.rows(), J_m.cols(), e.nr, e.n, "servo: J_m");
        need(err, e.nr, "servo: error");
        need(xd_d, e.nr, "servo: xd_d");
        if (F_s) need(*F_s, e.nx, "servo: F_s");
        e.terms(q, v);
        e.law(H_sm, J_m, err, xd_d, &q);
        if (!e.servo(q.tail(e.n), v.tail(e.n), F_s ? &*F_s : nullptr))
          throw std::runtime_error("servo: the qp law's QP has no answer (ProxQP status " +
                                   std::to_string(e.qp_status) + ")");
        return std::make_tuple(e.phidd_c, e.tau);
      }, nb::arg("q"), nb::arg("v"), nb::arg("H_sm"), nb::arg("J_m"), nb::arg("error"), nb::arg("xd_d"),
           nb::arg("F_s") = nb::none(),
           "Stage: (phidd, tau) of the servo after the law at (q, v); F_s: the spring's force (None: rigid grip).")
      .def("step", [](SpatialEngine &e, const Vec &y, const Vec &tau) {
        if (e.sp.spring) throw std::invalid_argument("step: this engine's gripper is on the spring");
        need(y, 2 * e.n, "step: y");
        need(tau, e.n, "step: tau");
        Vec out = y;
        e.step(out, tau, nullptr);
        return out;
      }, nb::arg("y"), nb::arg("tau"), "Stage: one RK4 step of [phi, phid], the gripper held.")
      .def("spring_step", [](SpatialEngine &e, const Vec &y, const Vec &tau) {
        if (!e.sp.spring) throw std::invalid_argument("spring_step: this engine's gripper is held rigidly");
        need(y, 2 * e.nv, "spring_step: y");
        need(tau, e.n, "spring_step: tau");
        Vec out = y;
        e.spring_step(out, tau, nullptr);
        return out;
      }, nb::arg("y"), nb::arg("tau"), "Stage: one RK4 step of [x_s, phi, xd_s, phid] on the spring-damper grip.")
      .def("flex_step", [](SpatialEngine &e, const Vec &y, const Vec &tau) {
        if (!e.sp.flexible) throw std::invalid_argument("flex_step: this engine's joints are rigid");
        need(y, 2 * e.half, "flex_step: y");
        need(tau, e.n, "flex_step: tau");
        Vec out = y;
        e.flex_step(out, tau);
        return out;
      }, nb::arg("y"), nb::arg("tau"),
           "Stage: one control period of the flexible plant, y = [(x_s,) phi, delta, (xd_s,) phid, deltad], "
           "delta = theta - phi.")
      .def("run", &SpatialEngine::run, "The whole phase.")
      .def_prop_ro("generated", [](const SpatialEngine &e) { return (bool)e.gen; },
                   "True if the engine calls the robot's generated dynamics (reactionless.generated).")
      .def("floor_us", &SpatialEngine::floor_us, nb::arg("steps"),
           "Microseconds per step of Pinocchio's own calls for one step (the floor).")
      .def("generated_floor_us", &SpatialEngine::generated_floor_us, nb::arg("steps"),
           "Microseconds per step of the same calls on the generated library (the engine must be generated).")
      .def_prop_ro("t_path", [](const SpatialEngine &e) { return e.t_path; },
                   "How the last law stage took J~: 0 the normal equations, 1 a QR factor, 2 the SVD.")
      .def_rw("svd_always", &SpatialEngine::svd_always,
              "Every pseudo-inverse by the SVD at every step (False: Hhat's, and the paper law's J~^+, by Cholesky "
              "of A A^T where safe).");
}

}  // namespace reactionless

NB_MODULE(_engine, m) {
  m.doc() = "Compiled simulation loop of reactionless (see reactionless.sim.compiled)";
  reactionless::bind_spatial(m);
}
