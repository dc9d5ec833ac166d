// Numerics shared by the planar engine (engine.cpp) and the general one (spatial.cpp).
#pragma once

#include <Eigen/Dense>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>

namespace reactionless {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;

// pinv with numpy's rule: keep singular values > rcond * largest. Returns the
// product of all singular values in *prod (sqrt det(A A^T) for a wide A).
inline Mat pinv_and_prod(const Mat &A, double rcond, double *prod) {
  if (A.rows() == 0 || A.cols() == 0) {
    if (prod) *prod = 1.0;
    return Mat::Zero(A.cols(), A.rows());
  }
  if (A.rows() == 1) {  // a row: its singular value is its norm, its pinv A^T / |A|^2
    const double s = A.norm();
    if (prod) *prod = s;
    if (!(s > 0.0)) return Mat::Zero(A.cols(), 1);
    return A.transpose() / (s * s);
  }
  Eigen::JacobiSVD<Mat> svd(A, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vec &sv = svd.singularValues();
  const double cutoff = rcond * sv[0];
  Vec inv(sv.size());
  double p = 1.0;
  for (int i = 0; i < sv.size(); ++i) {
    inv[i] = sv[i] > cutoff ? 1.0 / sv[i] : 0.0;
    p *= sv[i];
  }
  if (prod) *prod = p;
  return svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose();
}

inline double prod_sv(const Mat &A) {
  if (A.rows() == 0) return 1.0;
  if (A.rows() == 1) return A.norm();  // the one singular value of a row
  Eigen::JacobiSVD<Mat> svd(A);
  return svd.singularValues().prod();
}


}  // namespace reactionless
