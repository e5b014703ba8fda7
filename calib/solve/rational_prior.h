// A weak prior that makes the rational model's parameters unique (private to
// calib).
//
// radtan8's radial factor is N(s) / D(s), cubics in s = r^2 with N(0) = D(0) =
// 1. Multiplying both by the same (1 + a s) changes no projection, so a lens
// that N and D of lower degree describe (k3 = k6 = 0, any radtan5 lens, a
// pinhole) sits on a curve of parameters that fit every corner alike, and the
// normal matrix is singular along it. Levenberg-Marquardt then wanders down
// that valley (k1 and k4 in the thousands, the iteration limit, fx pulled off
// with them), parks the common root of N and D wherever it stops, next to a
// corner if need be, and once its damping has shrunk Eigen's dense Cholesky
// of the reduced system fails ("Unable to perform dense Cholesky
// factorization").
//
// The prior pulls each radial term towards 0, the harder the higher its
// degree, so that such a lens comes out at its own lower degree with any
// common factor pushed out to s = infinity. k1 and k4 get the lightest pull:
// pulling them moves that root to s = 2 / (k1 + k4), which can be inside the
// image. The weights are pixels of residual per unit of the term, far below
// what the corners say about any term they do determine.
#pragma once

#include <ceres/sized_cost_function.h>

#include <algorithm>
#include <array>

#include "iris/geometry/camera_models.h"

namespace iris::calib {

// Residuals weight * term for k1 k2 k3 k4 k5 k6 of radtan8 intrinsics
// (fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6).
class RationalPrior : public ceres::SizedCostFunction<6, geometry::RadTan8::kNumParams> {
 public:
  bool Evaluate(const double* const* parameters, double* residuals,
                double** jacobians) const override {
    for (size_t i = 0; i < kTerms.size(); ++i) {
      residuals[i] = kWeightsPx[i] * parameters[0][kTerms[i]];
    }
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      constexpr int kCols = geometry::RadTan8::kNumParams;
      std::fill(jacobians[0], jacobians[0] + kTerms.size() * kCols, 0.0);
      for (size_t i = 0; i < kTerms.size(); ++i) {
        jacobians[0][i * kCols + size_t(kTerms[i])] = kWeightsPx[i];
      }
    }
    return true;
  }

 private:
  // k1 k2 k3 of N, then k4 k5 k6 of D, by index into the intrinsics.
  static constexpr std::array<int, 6> kTerms = {4, 5, 8, 9, 10, 11};
  // Degree 1, 2, 3 in s, for N and for D.
  static constexpr std::array<double, 6> kWeightsPx = {0.01, 0.03, 1.0, 0.01, 0.03, 1.0};
};

// The prior that makes `model`'s parameters unique, or nullptr when they
// already are.
inline ceres::CostFunction* MakeUniquenessPrior(geometry::ModelId model) {
  return model == geometry::ModelId::kRadTan8 ? new RationalPrior : nullptr;
}

}  // namespace iris::calib
