// The qp law's QP solve (reactionless.qp.QPProblem._proxqp), in its own translation unit: ProxSuite's dense
// ProxQP from the proxsuite wheel's headers, built once per phase with the QP's sizes. Kept apart from the
// engine so that ProxSuite's templates compile in parallel with it.
#pragma once

#include <Eigen/Dense>
#include <memory>

namespace reactionless {

class DenseQP {
 public:
  // n variables, n_eq equalities, n_in two-sided inequalities (fixed for the phase); ProxQP's absolute
  // tolerance and that of its primal-infeasibility test
  DenseQP(int n, int n_eq, int n_in, double eps_abs, double eps_primal_inf);
  ~DenseQP();
  DenseQP(const DenseQP &) = delete;
  DenseQP &operator=(const DenseQP &) = delete;
  // min 1/2 x^T P x + q^T x s.t. A_eq x = b_eq, lo <= A x <= hi, solved cold with the Python law's settings
  // (eps_abs and eps_primal_inf as constructed, eps_rel 0, the preconditioner computed); returns ProxQP's status (QPSolverOutput:
  // 0 solved, 2 primal infeasible, ...) and the answer in x when solved
  int solve(const Eigen::MatrixXd &P, const Eigen::VectorXd &q, const Eigen::MatrixXd &A_eq,
            const Eigen::VectorXd &b_eq, const Eigen::MatrixXd &A, const Eigen::VectorXd &lo,
            const Eigen::VectorXd &hi, Eigen::VectorXd &x);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl;
};

}  // namespace reactionless
