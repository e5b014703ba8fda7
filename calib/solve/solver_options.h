// The Levenberg-Marquardt settings every calibration solve shares.
#pragma once

#include <ceres/solver.h>

namespace iris::calib {

// Tight tolerances (a calibration is small; the last digits are cheap) and
// DENSE_SCHUR: with the board poses eliminated, the reduced system is the
// cameras' parameters alone, a few dozen at most, dense.
inline ceres::Solver::Options SchurSolverOptions(int max_iterations) {
  ceres::Solver::Options solver;
  solver.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  solver.linear_solver_type = ceres::DENSE_SCHUR;
  solver.max_num_iterations = max_iterations;
  solver.function_tolerance = 1e-12;
  solver.gradient_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-12;
  solver.logging_type = ceres::SILENT;
  return solver;
}

}  // namespace iris::calib
