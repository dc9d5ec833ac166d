#include "qp_solve.hpp"

#include <proxsuite/proxqp/dense/dense.hpp>

namespace reactionless {

struct DenseQP::Impl {
  proxsuite::proxqp::dense::QP<double> qp;
  int n_eq, n_in;
  Impl(int n, int e, int i, double eps_abs, double eps_primal_inf) : qp(n, e, i), n_eq(e), n_in(i) {
    qp.settings.eps_abs = eps_abs;  // reactionless.qp's EPS_ABS and EPS_PRIMAL_INF, handed over in the spec
    qp.settings.eps_rel = 0.0;
    qp.settings.eps_primal_inf = eps_primal_inf;
  }
};

DenseQP::DenseQP(int n, int n_eq, int n_in, double eps_abs, double eps_primal_inf)
    : impl(std::make_unique<Impl>(n, n_eq, n_in, eps_abs, eps_primal_inf)) {}
DenseQP::~DenseQP() = default;

int DenseQP::solve(const Eigen::MatrixXd &P, const Eigen::VectorXd &q, const Eigen::MatrixXd &A_eq,
                   const Eigen::VectorXd &b_eq, const Eigen::MatrixXd &A, const Eigen::VectorXd &lo,
                   const Eigen::VectorXd &hi, Eigen::VectorXd &x) {
  auto &qp = impl->qp;
  using proxsuite::nullopt;
  if (impl->n_eq && impl->n_in) qp.init(P, q, A_eq, b_eq, A, lo, hi);
  else if (impl->n_eq) qp.init(P, q, A_eq, b_eq, nullopt, nullopt, nullopt);
  else if (impl->n_in) qp.init(P, q, nullopt, nullopt, A, lo, hi);
  else qp.init(P, q, nullopt, nullopt, nullopt, nullopt, nullopt);
  qp.solve();
  const int status = static_cast<int>(qp.results.info.status);
  if (status == static_cast<int>(proxsuite::proxqp::QPSolverOutput::PROXQP_SOLVED)) x = qp.results.x;
  return status;
}

}  // namespace reactionless
