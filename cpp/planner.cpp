// The swing planner's SLSQP callbacks, compiled (reactionless._planner; docs/benchmarks.md).
//
// The same objective and constraints as reactionless.trajectory._Model (the reference, kept in Python):
// the arc length by the 48-point Gauss-Legendre rule and its gradient, and the inequality rows (end
// directions, semi-axes, clearance above the polyline surface) with their jacobian, in the normalised
// variables z = (w_x, w_y, alpha). Each formula follows the Python one operation for operation; the only
// differences are the order of the sums (numpy's dot products go through BLAS), so the two agree to
// round-off (tests/test_trajectory.py compares them at random points and on whole plans).
//
// No Eigen and no Pinocchio here: this module compiles in seconds.

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/tuple.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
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
               Vec gl_s, Vec gl_w, Vec xs, Vec ys, Vec slopes)
      : D_(to_pair(D, "D")), d0_(to_pair(d0, "d0")), d1_(to_pair(d1, "d1")), sin_e0_(sin_e0), sin_ed_(sin_ed),
        mb_(mb), mx_(mx), L_(L), start_(to_pair(start, "start")), gl_s_(to_vector(gl_s)), gl_w_(to_vector(gl_w)),
        xs_(to_vector(xs)), ys_(to_vector(ys)), slopes_(to_vector(slopes)) {
    if (gl_s_.size() != gl_w_.size()) throw std::invalid_argument("gl_s, gl_w: different lengths");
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
    const auto z = read_z(zin);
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
    double* g;
    Out1 grad = new_array1(3, &g);
    g[0] = 2.0 * al * g0;
    g[1] = 2.0 * al * g1;
    g[2] = std::hypot(ends[0].v[0], ends[0].v[1]) + std::hypot(ends[1].v[0], ends[1].v[1]) + 2.0 * al * ga;
    return {2.0 * al * len, grad};
  }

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

 private:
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
  std::vector<double> gl_s_, gl_w_, xs_, ys_, slopes_, s_, req_;
  std::array<double, 3> ends_z_{}, rows_z_{};
  std::array<EndVelocity, 2> ends_{};
  bool have_ends_ = false, have_rows_ = false;
  std::vector<double> val_, jac_;
};

}  // namespace

NB_MODULE(_planner, m) {
  m.doc() = "The swing planner's SLSQP callbacks, compiled (see reactionless.trajectory._Model)";
  nb::class_<EllipseModel>(m, "EllipseModel")
      .def(nb::init<Vec, Vec, Vec, double, double, double, double, double, Vec, Vec, Vec, Vec, Vec, Vec>(),
           nb::arg("D"), nb::arg("d0"), nb::arg("d1"), nb::arg("sin_e0"), nb::arg("sin_ed"), nb::arg("mb"),
           nb::arg("mx"), nb::arg("L"), nb::arg("start"), nb::arg("gl_s"), nb::arg("gl_w"), nb::arg("xs"),
           nb::arg("ys"), nb::arg("slopes"))
      .def("set_samples", &EllipseModel::set_samples, nb::arg("s"), nb::arg("req"))
      .def("objective", &EllipseModel::objective, nb::arg("z"))
      .def("ineq", &EllipseModel::ineq, nb::arg("z"))
      .def("ineq_jac", &EllipseModel::ineq_jac, nb::arg("z"));
}
