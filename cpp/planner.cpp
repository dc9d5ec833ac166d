// The swing planner's SLSQP callbacks and its check of each answer, compiled (reactionless._planner;
// docs/benchmarks.md).
//
// The same objective and constraints as reactionless.trajectory._Model (the reference, kept in Python):
// the arc length by the 48-point Gauss-Legendre rule and its gradient, and the inequality rows (end
// directions, semi-axes, clearance above the polyline surface) with their jacobian, in the normalised
// variables z = (w_x, w_y, alpha). Each formula follows the Python one operation for operation; the only
// differences are the order of the sums (numpy's dot products go through BLAS), so the two agree to
// round-off (tests/test_trajectory.py compares them at random points and on whole plans).
//
// check(z) is the twin of _Model.to_ellipse, Ellipse.arc_length and trajectory._metrics (the numbers that
// trajectory._verdict judges): the world ellipse of z (its 2x2 SVD in closed form, so its tilt may differ
// from numpy's by pi, the same ellipse), its arc length, the end errors and the clearance profile on 400
// uniform samples plus the crossings of the verticals through the surface's vertices.
//
// No Eigen and no Pinocchio here: this module compiles in seconds.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace nb = nanobind;

namespace {

using Vec = nb::ndarray<const double, nb::ndim<1>, nb::device::cpu>;
using Out1 = nb::ndarray<nb::numpy, double, nb::ndim<1>>;
using Out2 = nb::ndarray<nb::numpy, double, nb::ndim<2>>;

std::vector<double> to_vector(const Vec& a) {
  std::vector<double> out(a.shape(0));
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = a(i);
  return out;
}

std::array<double, 2> to_pair(const Vec& a, const char* name) {
  if (a.shape(0) != 2) throw std::invalid_argument(std::string(name) + ": expected 2 values");
  return {a(0), a(1)};
}

Out1 new_array1(std::size_t n, double** data) {
  double* buf = new double[n];
  nb::capsule owner(buf, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  *data = buf;
  return Out1(buf, {n}, owner);
}

Out2 new_array2(std::size_t n, std::size_t m, double** data) {
  double* buf = new double[n * m];
  nb::capsule owner(buf, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  *data = buf;
  return Out2(buf, {n, m}, owner);
}

// Velocity M (-sin phi, cos phi) at phi = -+alpha and its jacobian (2 x 3, row-major).
struct EndVelocity {
  double v[2];
  double jac[2][3];
};

class EllipseModel {
 public:
  EllipseModel(Vec D, Vec d0, Vec d1, double sin_e0, double sin_ed, double mb, double mx, double L, Vec start,
               Vec gl_s, Vec gl_w, Vec xs, Vec ys, Vec slopes, Vec target, double clearance, double sink0,
               double sink1, double tol_clearance, int n_dense, Vec arc_s, Vec arc_w)
      : D_(to_pair(D, "D")), d0_(to_pair(d0, "d0")), d1_(to_pair(d1, "d1")), sin_e0_(sin_e0), sin_ed_(sin_ed),
        mb_(mb), mx_(mx), L_(L), start_(to_pair(start, "start")), gl_s_(to_vector(gl_s)), gl_w_(to_vector(gl_w)),
        xs_(to_vector(xs)), ys_(to_vector(ys)), slopes_(to_vector(slopes)), target_(to_pair(target, "target")),
        clearance_(clearance), sink0_(sink0), sink1_(sink1), tol_clearance_(tol_clearance), n_dense_(n_dense),
        arc_s_(to_vector(arc_s)), arc_w_(to_vector(arc_w)) {
    if (gl_s_.size() != gl_w_.size()) throw std::invalid_argument("gl_s, gl_w: different lengths");
    if (arc_s_.size() != arc_w_.size()) throw std::invalid_argument("arc_s, arc_w: different lengths");
    if (n_dense_ < 1) throw std::invalid_argument("n_dense: must be at least 1");
    if (!xs_.empty() && (xs_.size() < 2 || ys_.size() != xs_.size() || slopes_.size() + 1 != xs_.size()))
      throw std::invalid_argument("xs, ys, slopes: a polyline needs n >= 2 vertices and n - 1 slopes");
    Dperp_ = {D_[1], -D_[0]};
  }

  void set_samples(Vec s, Vec req) {
    if (s.shape(0) != req.shape(0)) throw std::invalid_argument("s, req: different lengths");
    s_ = to_vector(s);
    req_ = to_vector(req);
    have_rows_ = false;
  }

  std::size_t n_rows() const { return 10 + (xs_.empty() ? 0 : s_.size()); }

  std::tuple<double, Out1> objective(Vec zin) {
    double* g;
    Out1 grad = new_array1(3, &g);
    const double f = objective_into(read_z(zin), g);
    return {f, grad};
  }

  // The arc length at z into g's gradient, cached by z: SLSQP asks for the value and then the gradient at one point.
  double objective_into(const std::array<double, 3>& z, double* g) {
    if (!have_obj_ || !(z == obj_z_)) {
      obj_f_ = arc_length_and_gradient(z, obj_g_.data());
      obj_z_ = z;
      have_obj_ = true;
    }
    std::copy(obj_g_.begin(), obj_g_.end(), g);
    return obj_f_;
  }

 private:
  double arc_length_and_gradient(const std::array<double, 3>& z, double* g) {
    const double w0 = z[0], w1 = z[1], al = z[2];
    const double sa = std::sin(al), ca = std::cos(al);
    const double e20 = D_[0] / (2.0 * sa), e21 = D_[1] / (2.0 * sa);
    double len = 0.0, g0 = 0.0, g1 = 0.0, ga = 0.0;
    for (std::size_t i = 0; i < gl_s_.size(); ++i) {
      const double phi = al * (2.0 * gl_s_[i] - 1.0);
      const double sp = std::sin(phi), cp = std::cos(phi);
      const double v0 = -sp * w0 + cp * e20, v1 = -sp * w1 + cp * e21;
      const double nv = std::max(std::hypot(v0, v1), 1e-300);
      const double u0 = v0 / nv, u1 = v1 / nv;
      const double wt = gl_w_[i];
      len += wt * nv;
      g0 += (wt * -sp) * u0;
      g1 += (wt * -sp) * u1;
      const double c = -(cp * ca / (2.0 * sa * sa));  // dv/dalpha at fixed phi = c D
      ga += wt * (u0 * (c * D_[0]) + u1 * (c * D_[1]));
    }
    const auto& ends = end_velocities(z);
    g[0] = 2.0 * al * g0;
    g[1] = 2.0 * al * g1;
    g[2] = std::hypot(ends[0].v[0], ends[0].v[1]) + std::hypot(ends[1].v[0], ends[1].v[1]) + 2.0 * al * ga;
    return 2.0 * al * len;
  }

 public:
  Out1 ineq(Vec zin) {
    rows(read_z(zin));
    double* out;
    Out1 a = new_array1(val_.size(), &out);
    std::copy(val_.begin(), val_.end(), out);
    return a;
  }

  Out2 ineq_jac(Vec zin) {
    rows(read_z(zin));
    double* out;
    Out2 a = new_array2(val_.size(), 3, &out);
    std::copy(jac_.begin(), jac_.end(), out);
    return a;
  }

  // SLSQP's two requests, written into its own arrays (trajectory._slsqp): the objective, with the
  // constraint rows into d; the gradient into g, with the rows' jacobian into C (Fortran order, m x 3).
  double fc(Vec zin, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> d) {
    const auto z = read_z(zin);
    double grad[3];
    const double f = objective_into(z, grad);
    rows(z);
    if (d.shape(0) != val_.size()) throw std::invalid_argument("d: expected one value per constraint row");
    std::copy(val_.begin(), val_.end(), d.data());
    return f;
  }

  void gc(Vec zin, nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> g,
          nb::ndarray<double, nb::ndim<2>, nb::f_contig, nb::device::cpu> C) {
    const auto z = read_z(zin);
    if (g.shape(0) != 3) throw std::invalid_argument("g: expected 3 values");
    rows(z);
    const std::size_t m = val_.size();
    if (C.shape(0) != m || C.shape(1) != 3) throw std::invalid_argument("C: expected one row per constraint, 3 columns");
    objective_into(z, g.data());  // after the checks: a refused call writes nothing
    double* c = C.data();
    for (std::size_t i = 0; i < m; ++i)
      for (std::size_t j = 0; j < 3; ++j) c[j * m + i] = jac_[3 * i + j];
  }

  // None for a degenerate ellipse (as _Model.to_ellipse raises), else the tuple
  // (a, b, psi, rx, ry, theta1, theta2, arc_length, e0, e1, dep, arr, min_clearance, margin,
  //  height_k, required_k, x_k, bad_s) of trajectory._metrics; the last four are NaN / empty without a surface.
  nb::object check(Vec zin) const {
    World w;
    if (!world(read_z(zin), w)) return nb::none();
    const Arc& e = w.arc;
    // arc length: the composite Gauss-Legendre rule of Ellipse.arc_length (16 panels)
    const double span = w.th2 - w.th1;
    double sum = 0.0;
    for (int k = 0; k < 16; ++k) {
      const double e0 = w.th1 + k * (span / 16.0);
      const double e1 = k == 15 ? w.th2 : w.th1 + (k + 1) * (span / 16.0);
      for (std::size_t j = 0; j < arc_s_.size(); ++j) {
        const double th = e0 + (e1 - e0) * arc_s_[j];
        sum += arc_w_[j] * std::hypot(e.a * std::sin(th), e.b * std::cos(th));
      }
    }
    const double length = std::fabs(span) / 16.0 * sum;
    // the ends
    const double *ps = w.start, *pe = w.end;
    const double err0 = std::hypot(ps[0] - start_[0], ps[1] - start_[1]);
    const double err1 = std::hypot(pe[0] - target_[0], pe[1] - target_[1]);
    const double dir = w.th2 > w.th1 ? 1.0 : -1.0;
    const double dep = e.direction_error(w.th1, dir, d0_), arr = e.direction_error(w.th2, dir, d1_);
    const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
    double min_cl = inf, margin = inf, hk = nan, reqk = nan, xk = nan;
    std::vector<double> bad;
    if (!xs_.empty()) {
      Profile pr;
      fill_profile(w, pr);
      const auto& sv = pr.s;
      std::vector<double> gap(sv.size());
      std::size_t k = 0;
      for (std::size_t i = 0; i < sv.size(); ++i) {
        const double h = pr.height[i];
        const double req = clearance_ * 4.0 * sv[i] * (1.0 - sv[i]) + sink0_ * (1.0 - sv[i]) + sink1_ * sv[i];
        gap[i] = h - req;
        min_cl = std::min(min_cl, h);
        if (gap[i] < gap[k]) k = i;
        if (i == k) {
          hk = h;
          reqk = req;
        }
      }
      margin = gap[k];
      xk = pr.x[k];
      // the worst violations, at most one per 1/40 of the arc and 8 in all (trajectory._metrics)
      std::vector<std::size_t> viol;
      for (std::size_t i = 0; i < sv.size(); ++i)
        if (gap[i] < -tol_clearance_) viol.push_back(i);
      std::stable_sort(viol.begin(), viol.end(), [&](std::size_t x, std::size_t y) { return gap[x] < gap[y]; });
      for (const std::size_t i : viol) {
        bool far = true;
        for (const double q : bad) far = far && std::fabs(sv[i] - q) > 0.025;
        if (far) bad.push_back(sv[i]);
        if (bad.size() == 8) break;
      }
    }
    double* out;
    Out1 bad_s = new_array1(bad.size(), &out);
    std::copy(bad.begin(), bad.end(), out);
    return nb::make_tuple(e.a, e.b, w.psi, e.cx, e.cy, w.th1, w.th2, length, err0, err1, dep, arr, min_cl, margin,
                          hk, reqk, xk, bad_s);
  }

  // The clearance profile of z's ellipse, the twin of trajectory._clearance_profile: (s, x, height) in its
  // order (the uniform samples, then the vertex crossings); None for a degenerate ellipse or without a surface.
  nb::object profile(Vec zin) const {
    World w;
    if (xs_.empty() || !world(read_z(zin), w)) return nb::none();
    Profile pr;
    fill_profile(w, pr);
    double *s, *x, *h;
    Out1 as = new_array1(pr.s.size(), &s), ax = new_array1(pr.s.size(), &x), ah = new_array1(pr.s.size(), &h);
    std::copy(pr.s.begin(), pr.s.end(), s);
    std::copy(pr.x.begin(), pr.x.end(), x);
    std::copy(pr.height.begin(), pr.height.end(), h);
    return nb::make_tuple(as, ax, ah);
  }

 private:
  // an ellipse of semi-axes a, b, tilt (cos, sin) = (cp, sp) and centre (cx, cy): trajectory.ellipse_point
  struct Arc {
    double a, b, cp, sp, cx, cy;
    void point(double th, double* out) const {
      const double ex = a * std::cos(th), ey = b * std::sin(th);
      out[0] = cp * ex - sp * ey + cx;
      out[1] = sp * ex + cp * ey + cy;
    }
    // trajectory._direction_error of the unit direction of motion at th
    double direction_error(double th, double dir, const std::array<double, 2>& d) const {
      const double ex = -a * std::sin(th), ey = b * std::cos(th);
      const double t0 = cp * ex - sp * ey, t1 = sp * ex + cp * ey;
      const double nt = std::hypot(t0, t1);
      const double m0 = dir * t0 / nt, m1 = dir * t1 / nt;
      return std::fabs(std::atan2(m0 * d[1] - m1 * d[0], m0 * d[0] + m1 * d[1]));
    }
  };

  static double pymod(double x, double y) {  // numpy.mod: the remainder with the sign of y
    double r = std::fmod(x, y);
    if (r != 0.0 && ((r < 0.0) != (y < 0.0))) r += y;
    return r;
  }

  struct World {  // the world ellipse of z (_Model.to_ellipse) and its end points
    Arc arc;
    double psi, th1, th2;
    double start[2], end[2];
  };

  bool world(const std::array<double, 3>& z, World& w) const {
    const double al = z[2];
    const double sa = std::sin(al), ca = std::cos(al);
    // M = L [w, D / (2 sin alpha)], c = start - M (cos alpha, -sin alpha)
    const double m00 = L_ * z[0], m10 = L_ * z[1];
    const double m01 = L_ * (D_[0] / (2.0 * sa)), m11 = L_ * (D_[1] / (2.0 * sa));
    const double cx = start_[0] - (m00 * ca + m01 * -sa), cy = start_[1] - (m10 * ca + m11 * -sa);
    const double det = m00 * m11 - m01 * m10;
    if (!(std::isfinite(m00) && std::isfinite(m01) && std::isfinite(m10) && std::isfinite(m11)) ||
        !(std::fabs(det) > 1e-300))
      return false;
    // M M^T = [[p, q], [q, r]]: its principal axis is the tilt, its eigenvalues the squared semi-axes
    const double p = m00 * m00 + m01 * m01, q = m00 * m10 + m01 * m11, r = m10 * m10 + m11 * m11;
    const double a = std::sqrt(0.5 * (p + r) + std::hypot(0.5 * (p - r), q));
    const double b = std::min(std::fabs(det) / a, a);  // a circle's |det| / a may round 1 ulp above a
    w.psi = 0.5 * std::atan2(2.0 * q, p - r);
    const double cp = std::cos(w.psi), sp = std::sin(w.psi);
    const double lx = cp * (start_[0] - cx) + sp * (start_[1] - cy);  // rot(-psi) (start - c)
    const double ly = -sp * (start_[0] - cx) + cp * (start_[1] - cy);
    w.th1 = std::atan2(ly / b, lx / a);
    w.th2 = w.th1 + std::copysign(2.0 * al, det);
    w.arc = Arc{a, b, cp, sp, cx, cy};
    w.arc.point(w.th1, w.start);
    w.arc.point(w.th2, w.end);
    return true;
  }

  struct Profile {
    std::vector<double> s, x, height;
  };

  // _clearance_profile: uniform samples, then the crossings of the verticals through the vertices
  void fill_profile(const World& w, Profile& pr) const {
    const Arc& e = w.arc;
    const double span = w.th2 - w.th1;
    const double *ps = w.start, *pe = w.end;
    const int n = n_dense_;
    std::vector<double> py;
    pr.s.reserve(n + 16);
    double lo = std::min(ps[0], pe[0]), hi = std::max(ps[0], pe[0]);
    for (int i = 1; i <= n; ++i) {
      const double s = i / (n + 1.0);
      double pt[2];
      e.point(w.th1 + s * span, pt);
      pr.s.push_back(s);
      pr.x.push_back(pt[0]);
      py.push_back(pt[1]);
      lo = std::min(lo, pt[0]);
      hi = std::max(hi, pt[0]);
    }
    const std::ptrdiff_t nv = static_cast<std::ptrdiff_t>(xs_.size());
    const std::ptrdiff_t i0 = std::lower_bound(xs_.begin(), xs_.end(), lo) - xs_.begin();
    const std::ptrdiff_t i1 = std::lower_bound(xs_.begin(), xs_.end(), hi) - xs_.begin();
    const double A = e.a * e.cp, B = -e.b * e.sp;
    const double R = std::hypot(A, B), delta = std::atan2(B, A);
    std::vector<double> acos_ok;
    for (std::ptrdiff_t i = std::max<std::ptrdiff_t>(i0 - 1, 0); i < std::min(i1 + 1, nv); ++i) {
      const double ratio = (xs_[i] - e.cx) / R;
      if (std::fabs(ratio) <= 1.0) acos_ok.push_back(std::acos(ratio));
    }
    const double two_pi = 2.0 * 3.141592653589793, sgn = std::copysign(1.0, span), aspan = std::fabs(span);
    for (int side = 0; side < 2; ++side) {
      for (const double ac : acos_ok) {
        const double th = side == 0 ? delta + ac : delta - ac;
        const double s = pymod((th - w.th1) * sgn, two_pi) / aspan;
        if (s > 1e-12 && s < 1.0 - 1e-12) {
          double pt[2];
          e.point(w.th1 + s * span, pt);
          pr.s.push_back(s);
          pr.x.push_back(pt[0]);
          py.push_back(pt[1]);
        }
      }
    }
    pr.height.resize(pr.s.size());
    for (std::size_t i = 0; i < pr.s.size(); ++i) {
      const std::size_t seg = segment(pr.x[i]);
      pr.height[i] = py[i] - (ys_[seg] + slopes_[seg] * (pr.x[i] - xs_[seg]));
    }
  }

  static std::array<double, 3> read_z(const Vec& z) {
    if (z.shape(0) != 3) throw std::invalid_argument("z: expected 3 values (w_x, w_y, alpha)");
    return {z(0), z(1), z(2)};
  }

  const std::array<EndVelocity, 2>& end_velocities(const std::array<double, 3>& z) {
    if (!have_ends_ || !(z == ends_z_)) {
      const double sa = std::sin(z[2]), ca = std::cos(z[2]);
      for (int end = 0; end < 2; ++end) {
        const double sgn = end == 0 ? 1.0 : -1.0;
        EndVelocity& e = ends_[end];
        for (int r = 0; r < 2; ++r) {
          e.v[r] = sgn * sa * z[r] + (ca / (2.0 * sa)) * D_[r];
          e.jac[r][0] = r == 0 ? sgn * sa : 0.0;
          e.jac[r][1] = r == 1 ? sgn * sa : 0.0;
          e.jac[r][2] = sgn * ca * z[r] - D_[r] / (2.0 * sa * sa);
        }
      }
      ends_z_ = z;
      have_ends_ = true;
    }
    return ends_;
  }

  void push(double value, double j0, double j1, double j2) {
    val_.push_back(value);
    jac_.push_back(j0);
    jac_.push_back(j1);
    jac_.push_back(j2);
  }

  std::size_t segment(double x) const {  // numpy.searchsorted(xs, x, side="right") - 1, clipped
    const auto it = std::upper_bound(xs_.begin(), xs_.end(), x);
    const std::ptrdiff_t i = (it - xs_.begin()) - 1;
    return static_cast<std::size_t>(std::min<std::ptrdiff_t>(std::max<std::ptrdiff_t>(i, 0),
                                                             static_cast<std::ptrdiff_t>(xs_.size()) - 2));
  }

  void rows(const std::array<double, 3>& z) {
    if (have_rows_ && z == rows_z_) return;
    val_.clear();
    jac_.clear();
    val_.reserve(n_rows());
    jac_.reserve(3 * n_rows());
    const auto& ends = end_velocities(z);
    const std::array<double, 2>* dirs[2] = {&d0_, &d1_};
    const double ses[2] = {sin_e0_, sin_ed_};
    for (int end = 0; end < 2; ++end) {
      const EndVelocity& e = ends[end];
      const auto& d = *dirs[end];
      const double nv = std::hypot(e.v[0], e.v[1]);
      const double m0 = e.v[0] / nv, m1 = e.v[1] / nv;
      const double P[2][2] = {{1.0 - m0 * m0, 0.0 - m0 * m1}, {0.0 - m1 * m0, 1.0 - m1 * m1}};
      double dm[2][3];
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 3; ++c) dm[r][c] = (P[r][0] * e.jac[0][c] + P[r][1] * e.jac[1][c]) / nv;
      const double cross = m0 * d[1] - m1 * d[0];
      double dcross[3], ddot[3];
      for (int c = 0; c < 3; ++c) {
        dcross[c] = dm[0][c] * d[1] - dm[1][c] * d[0];
        ddot[c] = d[0] * dm[0][c] + d[1] * dm[1][c];
      }
      push(m0 * d[0] + m1 * d[1], ddot[0], ddot[1], ddot[2]);
      push(ses[end] - cross, -dcross[0], -dcross[1], -dcross[2]);
      push(ses[end] + cross, dcross[0], dcross[1], dcross[2]);
    }
    // semi-axes: mb <= sigma_min(M), sigma_max(M) <= mx, via 2x2 PSD tests
    const double w0 = z[0], w1 = z[1], al = z[2];
    const double sa = std::sin(al), ca = std::cos(al);
    const double F = (w0 * w0 + w1 * w1) + 1.0 / (4.0 * sa * sa);
    const double dF[3] = {2.0 * w0, 2.0 * w1, -ca / (2.0 * std::pow(sa, 3.0))};
    const double det = (w0 * Dperp_[0] + w1 * Dperp_[1]) / (2.0 * sa);
    const double ddet[3] = {Dperp_[0] / (2.0 * sa), Dperp_[1] / (2.0 * sa), -det * ca / sa};
    const double mb2 = std::pow(mb_, 2.0), mx2 = std::pow(mx_, 2.0);
    push(F - 2.0 * mb2, dF[0], dF[1], dF[2]);
    {
      double j[3];
      for (int c = 0; c < 3; ++c) j[c] = 2.0 * det * ddet[c] / mb2 - dF[c];
      push(det * det / mb2 - F + mb2, j[0], j[1], j[2]);
    }
    push(2.0 * mx2 - F, -dF[0], -dF[1], -dF[2]);
    {
      double j[3];
      for (int c = 0; c < 3; ++c) j[c] = 2.0 * det * ddet[c] / mx2 - dF[c];
      push(mx2 - F + det * det / mx2, j[0], j[1], j[2]);
    }
    if (!xs_.empty()) {
      for (std::size_t i = 0; i < s_.size(); ++i) {  // the clearance rows (_Model.points)
        const double u = 2.0 * s_[i] - 1.0;
        const double phi = al * u;
        const double sp = std::sin(phi), cp = std::cos(phi);
        const double f = cp - ca;
        const double g = (sp + sa) / (2.0 * sa);
        const double df = -u * sp + sa;
        const double dg = ((u * cp + ca) * sa - (sp + sa) * ca) / (2.0 * sa * sa);
        const double px = f * w0 + g * D_[0], py = f * w1 + g * D_[1];
        const double ja0 = df * w0 + dg * D_[0], ja1 = df * w1 + dg * D_[1];
        const double x = start_[0] + L_ * px, y = start_[1] + L_ * py;
        const std::size_t k = segment(x);
        const double above = y - (ys_[k] + slopes_[k] * (x - xs_[k]));
        const double slope = slopes_[k];
        push(above / L_ - req_[i], 0.0 - slope * f, f - slope * 0.0, ja1 - slope * ja0);
      }
    }
    rows_z_ = z;
    have_rows_ = true;
  }

  std::array<double, 2> D_, d0_, d1_;
  double sin_e0_, sin_ed_, mb_, mx_, L_;
  std::array<double, 2> start_, Dperp_;
  std::vector<double> gl_s_, gl_w_, xs_, ys_, slopes_;
  std::array<double, 2> target_;
  double clearance_, sink0_, sink1_, tol_clearance_;
  int n_dense_;
  std::vector<double> arc_s_, arc_w_, s_, req_;
  std::array<double, 3> ends_z_{}, rows_z_{};
  std::array<EndVelocity, 2> ends_{};
  bool have_ends_ = false, have_rows_ = false, have_obj_ = false;
  std::array<double, 3> obj_z_{}, obj_g_{};
  double obj_f_ = 0.0;
  std::vector<double> val_, jac_;
};

}  // namespace

NB_MODULE(_planner, m) {
  m.doc() = "The swing planner's SLSQP callbacks, compiled (see reactionless.trajectory._Model)";
  nb::class_<EllipseModel>(m, "EllipseModel")
      .def(nb::init<Vec, Vec, Vec, double, double, double, double, double, Vec, Vec, Vec, Vec, Vec, Vec, Vec,
                    double, double, double, double, int, Vec, Vec>(),
           nb::arg("D"), nb::arg("d0"), nb::arg("d1"), nb::arg("sin_e0"), nb::arg("sin_ed"), nb::arg("mb"),
           nb::arg("mx"), nb::arg("L"), nb::arg("start"), nb::arg("gl_s"), nb::arg("gl_w"), nb::arg("xs"),
           nb::arg("ys"), nb::arg("slopes"), nb::arg("target"), nb::arg("clearance"), nb::arg("sink0"),
           nb::arg("sink1"), nb::arg("tol_clearance"), nb::arg("n_dense"), nb::arg("arc_s"), nb::arg("arc_w"))
      .def("set_samples", &EllipseModel::set_samples, nb::arg("s"), nb::arg("req"))
      .def("objective", &EllipseModel::objective, nb::arg("z"))
      .def("ineq", &EllipseModel::ineq, nb::arg("z"))
      .def("ineq_jac", &EllipseModel::ineq_jac, nb::arg("z"))
      // noconvert: an array of another layout or type would be copied, and the values written into the copy lost
      .def("fc", &EllipseModel::fc, nb::arg("z"), nb::arg("d").noconvert())
      .def("gc", &EllipseModel::gc, nb::arg("z"), nb::arg("g").noconvert(), nb::arg("C").noconvert())
      .def("check", &EllipseModel::check, nb::arg("z"))
      .def("profile", &EllipseModel::profile, nb::arg("z"));
}
