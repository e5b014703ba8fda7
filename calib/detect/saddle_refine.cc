#include "saddle_refine.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <opencv2/core/hal/intrin.hpp>
#include <vector>

namespace iris::calib {
namespace {

// One row of the half disc: offsets (u, v) for u in [u_begin, u_end].
struct DiscRow {
  int v, u_begin, u_end;
};

// One of each pair (v, -v) in the disc |v| < half, row by row, with weight
// (1 - r^2/h^2)^2 for each offset in that order: smooth to zero at the rim,
// so the integer grid's asymmetry about a non-integer centre does not bias
// the fit.
struct HalfDisc {
  double half = 0;
  std::vector<DiscRow> rows;
  std::vector<float> weights;

  void Build(double half_px) {
    half = half_px;
    rows.clear();
    weights.clear();
    const int n = int(std::ceil(half));
    for (int v = 0; v <= n; ++v) {
      DiscRow row{v, 0, -1};
      bool any = false;
      for (int u = v == 0 ? 1 : -n; u <= n; ++u) {
        const double r2 = double(u * u + v * v) / (half * half);
        if (r2 >= 1) continue;
        if (!any) row.u_begin = u;
        any = true;
        row.u_end = u;
        weights.push_back(float((1 - r2) * (1 - r2)));
      }
      if (any) rows.push_back(row);
    }
  }
};

// What one fit needs besides the image, kept across the corners of a board
// so that neither the disc nor the buffers are rebuilt for each.
struct Workspace {
  HalfDisc disc;
  double kernel_sigma = std::numeric_limits<double>::quiet_NaN();  // none built yet
  std::vector<float> kernel;                                       // 2 margin + 1 taps, normalised
  std::vector<cv::v_float32x4> kernel_lanes;  // taps 0 .. margin, each in every lane
  std::vector<float> source, rows;
  cv::Mat patch;
};

void BuildKernel(double sigma, Workspace* work) {
  work->kernel_sigma = sigma;
  work->kernel.clear();
  const int margin = sigma > 0 ? int(std::ceil(3 * sigma)) : 0;
  double sum = 0;
  std::vector<double> taps;
  for (int j = -margin; j <= margin; ++j) {
    taps.push_back(sigma > 0 ? std::exp(-0.5 * j * j / (sigma * sigma)) : 1);
    sum += taps.back();
  }
  for (const double tap : taps) work->kernel.push_back(float(tap / sum));
  work->kernel_lanes.clear();
  for (int j = 0; j <= margin; ++j) {
    work->kernel_lanes.push_back(cv::v_setall_f32(work->kernel[size_t(j)]));
  }
}

// work->patch = the grey levels of `rect` as float, smoothed by the
// separable kernel, without the margin of kernel.size() / 2 the smoothing
// eats on each side: a square of rect.width - 2 margin pixels (rows padded to
// whole SIMD blocks). cv::GaussianBlur took ~5 us on the 47x47 patch of a
// 16 px window, mostly setting up its filter and more than the fit itself;
// this takes ~1.5 us.
void SmoothPatch(const cv::Mat& grey, const cv::Rect& rect, Workspace* work) {
  using cv::v_float32x4;
  constexpr int kLanes = v_float32x4::nlanes;
  const std::vector<float>& kernel = work->kernel;
  const int margin = int(kernel.size() / 2);
  const int size = rect.width - 2 * margin;
  const int padded = (size + kLanes - 1) / kLanes * kLanes;
  // The source as float, each row padded so that the last block's loads stay
  // inside it.
  const int source_stride = padded + 2 * margin;
  work->source.resize(size_t(rect.height * source_stride));
  for (int y = 0; y < rect.height; ++y) {
    const uint8_t* in = grey.ptr<uint8_t>(rect.y + y) + rect.x;
    float* out = work->source.data() + y * source_stride;
    int x = 0;
    // Eight pixels a step: v_load_expand_q would read four bytes as an int
    // at any address, a misaligned load (UBSan); v_load_expand's 8-byte
    // load has no alignment requirement.
    for (; x + 2 * kLanes <= rect.width; x += 2 * kLanes) {
      cv::v_uint32x4 low, high;
      cv::v_expand(cv::v_load_expand(in + x), low, high);
      cv::v_store(out + x, cv::v_cvt_f32(cv::v_reinterpret_as_s32(low)));
      cv::v_store(out + x + kLanes, cv::v_cvt_f32(cv::v_reinterpret_as_s32(high)));
    }
    for (; x < rect.width; ++x) out[x] = in[x];
    for (; x < source_stride; ++x) out[x] = 0;
  }
  // A symmetric kernel: the taps at -j and +j share a multiply.
  const cv::v_float32x4* k = work->kernel_lanes.data();
  // Along the rows, every source row.
  work->rows.resize(size_t(rect.height * padded));
  for (int y = 0; y < rect.height; ++y) {
    const float* in = work->source.data() + y * source_stride;
    float* out = work->rows.data() + y * padded;
    for (int x = 0; x < padded; x += kLanes, in += kLanes) {
      v_float32x4 sum = k[margin] * cv::v_load(in + margin);
      for (int j = 0; j < margin; ++j) {
        sum = cv::v_muladd(k[j], cv::v_load(in + j) + cv::v_load(in + 2 * margin - j), sum);
      }
      cv::v_store(out + x, sum);
    }
  }
  // Down the columns.
  work->patch.create(size, padded, CV_32F);
  for (int y = 0; y < size; ++y) {
    const float* in = work->rows.data() + y * padded;
    float* out = work->patch.ptr<float>(y);
    for (int x = 0; x < padded; x += kLanes) {
      const float* column = in + x;
      v_float32x4 sum = k[margin] * cv::v_load(column + margin * padded);
      for (int j = 0; j < margin; ++j) {
        sum = cv::v_muladd(
            k[j], cv::v_load(column + j * padded) + cv::v_load(column + (2 * margin - j) * padded),
            sum);
      }
      cv::v_store(out + x, sum);
    }
  }
}

// The rows that the samples c + (u, v) and c - (u, v) of one disc row read,
// for c in pixel (x0, y0): y0 + v and y0 + v + 1 on the plus side, y0 - v
// and y0 - v + 1 on the minus side, each from column x0.
struct MirroredRows {
  MirroredRows(const cv::Mat& patch, int x0, int y0, int v)
      : plus0(patch.ptr<float>(y0 + v) + x0),
        plus1(patch.ptr<float>(y0 + v + 1) + x0),
        minus0(patch.ptr<float>(y0 - v) + x0),
        minus1(patch.ptr<float>(y0 - v + 1) + x0) {}
  const float *plus0, *plus1, *minus0, *minus1;
};

// I(c + v) - I(c - v) at each of the four bilinear neighbours, and the
// gradient dr/dc of the interpolated difference r they give.
template <typename T>
struct PairDifferences {
  T d00, d01, d10, d11;
  T Jx(T fy, T one_fy) const { return one_fy * (d01 - d00) + fy * (d11 - d10); }
  T Jy(T fx, T one_fx) const { return one_fx * (d10 - d00) + fx * (d11 - d01); }
};

// Offsets u .. u + 3 of the row: the minus side runs backwards.
PairDifferences<cv::v_float32x4> DifferencesAt4(const MirroredRows& rows, int u) {
  return {cv::v_load(rows.plus0 + u) - cv::v_reverse(cv::v_load(rows.minus0 - u - 3)),
          cv::v_load(rows.plus0 + u + 1) - cv::v_reverse(cv::v_load(rows.minus0 - u - 2)),
          cv::v_load(rows.plus1 + u) - cv::v_reverse(cv::v_load(rows.minus1 - u - 3)),
          cv::v_load(rows.plus1 + u + 1) - cv::v_reverse(cv::v_load(rows.minus1 - u - 2))};
}

PairDifferences<float> DifferencesAt(const MirroredRows& rows, int u) {
  return {rows.plus0[u] - rows.minus0[-u], rows.plus0[u + 1] - rows.minus0[1 - u],
          rows.plus1[u] - rows.minus1[-u], rows.plus1[u + 1] - rows.minus1[1 - u]};
}

// The bilinear interpolant's weights at a fractional position (fx, fy): every
// sample c + v and c - v of one estimate c shares them.
struct BilinearWeights {
  float w00, w01, w10, w11;  // of pixels (x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)
  float fx, fy;
  explicit BilinearWeights(float x, float y)
      : w00((1 - x) * (1 - y)), w01(x * (1 - y)), w10((1 - x) * y), w11(x * y), fx(x), fy(y) {}
};

// The Gauss-Newton normal equations of the fit at c (patch coordinates):
// H = sum w J^T J and g = sum w J^T r over the half disc, with
// r = I(c + v) - I(c - v) and J = dr/dc. c + v and c - v fall at the same
// fraction of a pixel, so one set of bilinear weights, applied to the
// differences of the two sides, gives r and J; 4 offsets at a time.
void NormalEquations(const cv::Mat& patch, const HalfDisc& disc, const cv::Point2d& c, double* h00,
                     double* h01, double* h11, double* g0, double* g1) {
  using cv::v_float32x4;
  constexpr int kLanes = v_float32x4::nlanes;
  const int x0 = int(std::floor(c.x)), y0 = int(std::floor(c.y));
  const BilinearWeights w(float(c.x - x0), float(c.y - y0));
  const v_float32x4 w00 = cv::v_setall_f32(w.w00), w01 = cv::v_setall_f32(w.w01);
  const v_float32x4 w10 = cv::v_setall_f32(w.w10), w11 = cv::v_setall_f32(w.w11);
  const v_float32x4 fx = cv::v_setall_f32(w.fx), fy = cv::v_setall_f32(w.fy);
  const v_float32x4 one_fx = cv::v_setall_f32(1 - w.fx), one_fy = cv::v_setall_f32(1 - w.fy);
  const float* weight = disc.weights.data();
  for (const DiscRow& row : disc.rows) {
    const MirroredRows rows(patch, x0, y0, row.v);
    // This row's share of h00 .. g1.
    v_float32x4 s00 = cv::v_setzero_f32(), s01 = s00, s11 = s00, t0 = s00, t1 = s00;
    int u = row.u_begin;
    for (; u + kLanes - 1 <= row.u_end; u += kLanes, weight += kLanes) {
      const PairDifferences<v_float32x4> d = DifferencesAt4(rows, u);
      const v_float32x4 r = w00 * d.d00 + w01 * d.d01 + w10 * d.d10 + w11 * d.d11;
      const v_float32x4 jx = d.Jx(fy, one_fy);
      const v_float32x4 jy = d.Jy(fx, one_fx);
      const v_float32x4 wt = cv::v_load(weight);
      const v_float32x4 wjx = wt * jx, wjy = wt * jy;
      s00 = cv::v_muladd(wjx, jx, s00);
      s01 = cv::v_muladd(wjx, jy, s01);
      s11 = cv::v_muladd(wjy, jy, s11);
      t0 = cv::v_muladd(wjx, r, t0);
      t1 = cv::v_muladd(wjy, r, t1);
    }
    float e00 = 0, e01 = 0, e11 = 0, f0 = 0, f1 = 0;  // the offsets left over
    for (; u <= row.u_end; ++u, ++weight) {
      const PairDifferences<float> d = DifferencesAt(rows, u);
      const float r = w.w00 * d.d00 + w.w01 * d.d01 + w.w10 * d.d10 + w.w11 * d.d11;
      const float jx = d.Jx(w.fy, 1 - w.fy);
      const float jy = d.Jy(w.fx, 1 - w.fx);
      const float wjx = *weight * jx, wjy = *weight * jy;
      e00 += wjx * jx;
      e01 += wjx * jy;
      e11 += wjy * jy;
      f0 += wjx * r;
      f1 += wjy * r;
    }
    *h00 += double(cv::v_reduce_sum(s00)) + e00;
    *h01 += double(cv::v_reduce_sum(s01)) + e01;
    *h11 += double(cv::v_reduce_sum(s11)) + e11;
    *g0 += double(cv::v_reduce_sum(t0)) + f0;
    *g1 += double(cv::v_reduce_sum(t1)) + f1;
  }
}

// The moments CorrectForBentEdges needs at c: over the half disc,
// h = sum w J J^T and m[k] = sum w J J^T x^2, x y, y^2 (k = 0, 1, 2), each
// symmetric 2x2 kept as (00, 01, 11). A bend q(v) moves the minimum of the
// fit, whose residuals pair c + v with c - v + q(v) and c - v with
// c + v + q(v), by -1/2 h^-1 sum w J J^T q(v) to first order.
void BendMoments(const cv::Mat& patch, const HalfDisc& disc, const cv::Point2d& c,
                 std::array<double, 3>* h, std::array<std::array<double, 3>, 3>* m) {
  using cv::v_float32x4;
  constexpr int kLanes = v_float32x4::nlanes;
  static_assert(kLanes == 4);
  const int x0 = int(std::floor(c.x)), y0 = int(std::floor(c.y));
  const BilinearWeights w(float(c.x - x0), float(c.y - y0));
  const v_float32x4 fx = cv::v_setall_f32(w.fx), fy = cv::v_setall_f32(w.fy);
  const v_float32x4 one_fx = cv::v_setall_f32(1 - w.fx), one_fy = cv::v_setall_f32(1 - w.fy);
  const v_float32x4 lane_offsets(0, 1, 2, 3);
  const float* weight = disc.weights.data();
  for (const DiscRow& row : disc.rows) {
    // Every other row: h and m are smooth across the rows (an edge's profile
    // spans ~5 of them), and the correction moves by < 0.0001 px on average
    // on the simulator's views, in half the time.
    if (row.v % 2 != 0) {
      weight += row.u_end - row.u_begin + 1;
      continue;
    }
    const MirroredRows rows(patch, x0, y0, row.v);
    // This row's sum w J J^T times 1, x and x^2 (y is the row's).
    std::array<v_float32x4, 3> s0, s1, s2;
    for (size_t i = 0; i < 3; ++i) s0[i] = s1[i] = s2[i] = cv::v_setzero_f32();
    std::array<double, 3> e0{}, e1{}, e2{};  // the offsets left over
    int u = row.u_begin;
    for (; u + kLanes - 1 <= row.u_end; u += kLanes, weight += kLanes) {
      const PairDifferences<v_float32x4> d = DifferencesAt4(rows, u);
      const v_float32x4 jx = d.Jx(fy, one_fy);
      const v_float32x4 jy = d.Jy(fx, one_fx);
      const v_float32x4 x = cv::v_setall_f32(float(u)) + lane_offsets;
      const v_float32x4 wt = cv::v_load(weight);
      const std::array<v_float32x4, 3> jj = {wt * jx * jx, wt * jx * jy, wt * jy * jy};
      for (size_t i = 0; i < 3; ++i) {
        const v_float32x4 xjj = x * jj[i];
        s0[i] += jj[i];
        s1[i] += xjj;
        s2[i] = cv::v_muladd(x, xjj, s2[i]);
      }
    }
    for (; u <= row.u_end; ++u, ++weight) {
      const PairDifferences<float> d = DifferencesAt(rows, u);
      const double jx = d.Jx(w.fy, 1 - w.fy);
      const double jy = d.Jy(w.fx, 1 - w.fx);
      const std::array<double, 3> jj = {*weight * jx * jx, *weight * jx * jy, *weight * jy * jy};
      for (size_t i = 0; i < 3; ++i) {
        e0[i] += jj[i];
        e1[i] += u * jj[i];
        e2[i] += double(u) * u * jj[i];
      }
    }
    const double y = row.v;
    for (size_t i = 0; i < 3; ++i) {
      const double t0 = cv::v_reduce_sum(s0[i]) + e0[i];
      (*h)[i] += t0;
      (*m)[0][i] += cv::v_reduce_sum(s2[i]) + e2[i];
      (*m)[1][i] += y * (cv::v_reduce_sum(s1[i]) + e1[i]);
      (*m)[2][i] += y * y * t0;
    }
  }
}

// Weighted second moments of the pairs (a, b) = (I(c + v), I(c - v)) over
// the half disc, about their common mean.
struct Moments {
  double w = 0, aa = 0, bb = 0, ab = 0;
};

Moments PairMoments(const cv::Mat& patch, const HalfDisc& disc, const cv::Point2d& c) {
  using cv::v_float32x4;
  constexpr int kLanes = v_float32x4::nlanes;
  const int x0 = int(std::floor(c.x)), y0 = int(std::floor(c.y));
  const BilinearWeights w(float(c.x - x0), float(c.y - y0));
  const v_float32x4 w00 = cv::v_setall_f32(w.w00), w01 = cv::v_setall_f32(w.w01);
  const v_float32x4 w10 = cv::v_setall_f32(w.w10), w11 = cv::v_setall_f32(w.w11);
  // Levels are taken relative to one near the centre, so that the float
  // sums do not cancel when the moments are centred.
  const float reference = patch.at<float>(y0, x0);
  const v_float32x4 ref = cv::v_setall_f32(reference);
  double sum_w = 0, sum_a = 0, sum_b = 0, sum_aa = 0, sum_bb = 0, sum_ab = 0;
  const float* weight = disc.weights.data();
  for (const DiscRow& row : disc.rows) {
    const MirroredRows rows(patch, x0, y0, row.v);
    v_float32x4 sw = cv::v_setzero_f32(), sa = sw, sb = sw, saa = sw, sbb = sw, sab = sw;
    int u = row.u_begin;
    for (; u + kLanes - 1 <= row.u_end; u += kLanes, weight += kLanes) {
      const v_float32x4 a =
          w00 * cv::v_load(rows.plus0 + u) + w01 * cv::v_load(rows.plus0 + u + 1) +
          w10 * cv::v_load(rows.plus1 + u) + w11 * cv::v_load(rows.plus1 + u + 1) - ref;
      const v_float32x4 b = cv::v_reverse(w00 * cv::v_load(rows.minus0 - u - 3) +
                                          w01 * cv::v_load(rows.minus0 - u - 2) +
                                          w10 * cv::v_load(rows.minus1 - u - 3) +
                                          w11 * cv::v_load(rows.minus1 - u - 2)) -
                            ref;
      const v_float32x4 wt = cv::v_load(weight);
      const v_float32x4 wa = wt * a, wb = wt * b;
      sw += wt;
      sa += wa;
      sb += wb;
      saa = cv::v_muladd(wa, a, saa);
      sbb = cv::v_muladd(wb, b, sbb);
      sab = cv::v_muladd(wa, b, sab);
    }
    for (; u <= row.u_end; ++u, ++weight) {
      const double a = w.w00 * rows.plus0[u] + w.w01 * rows.plus0[u + 1] + w.w10 * rows.plus1[u] +
                       w.w11 * rows.plus1[u + 1] - reference;
      const double b = w.w00 * rows.minus0[-u] + w.w01 * rows.minus0[1 - u] +
                       w.w10 * rows.minus1[-u] + w.w11 * rows.minus1[1 - u] - reference;
      sum_w += *weight;
      sum_a += *weight * a;
      sum_b += *weight * b;
      sum_aa += *weight * a * a;
      sum_bb += *weight * b * b;
      sum_ab += *weight * a * b;
    }
    sum_w += cv::v_reduce_sum(sw);
    sum_a += cv::v_reduce_sum(sa);
    sum_b += cv::v_reduce_sum(sb);
    sum_aa += cv::v_reduce_sum(saa);
    sum_bb += cv::v_reduce_sum(sbb);
    sum_ab += cv::v_reduce_sum(sab);
  }
  const double mean = (sum_a + sum_b) / (2 * sum_w);
  return {sum_w, sum_aa - 2 * mean * sum_a + mean * mean * sum_w,
          sum_bb - 2 * mean * sum_b + mean * mean * sum_w,
          sum_ab - mean * (sum_a + sum_b) + mean * mean * sum_w};
}

std::optional<SaddleFit> Refine(const cv::Mat& grey, const cv::Point2d& start,
                                double half_window_px, const SaddleRefineOptions& options,
                                Workspace* work) {
  CV_Assert(grey.type() == CV_8UC1);
  if (!(half_window_px >= 1) || !std::isfinite(start.x) || !std::isfinite(start.y)) {
    return std::nullopt;
  }
  if (work->disc.half != half_window_px) work->disc.Build(half_window_px);
  if (work->disc.weights.size() < 8) return std::nullopt;
  if (work->kernel_sigma != options.presmooth_sigma) BuildKernel(options.presmooth_sigma, work);

  // A patch around the start holding every sample the fit can reach, plus a
  // margin so that the smoothing does not see the patch's edge.
  const int smooth_margin = int(work->kernel.size() / 2);
  const int reach = int(std::ceil(half_window_px + options.max_shift_px)) + 2;
  const int radius = reach + smooth_margin;
  const int cx = int(std::lround(start.x)), cy = int(std::lround(start.y));
  const cv::Rect rect(cx - radius, cy - radius, 2 * radius + 1, 2 * radius + 1);
  if (rect.x < 0 || rect.y < 0 || rect.x + rect.width > grey.cols ||
      rect.y + rect.height > grey.rows) {
    return std::nullopt;
  }
  SmoothPatch(grey, rect, work);
  const cv::Mat& patch = work->patch;

  // The estimate in patch coordinates.
  const cv::Point2d origin(rect.x + smooth_margin, rect.y + smooth_margin);
  const cv::Point2d begin = start - origin;
  cv::Point2d c = begin;
  bool converged = false;
  for (int iteration = 0; iteration < options.max_iterations; ++iteration) {
    double h00 = 0, h01 = 0, h11 = 0, g0 = 0, g1 = 0;
    NormalEquations(patch, work->disc, c, &h00, &h01, &h11, &g0, &g1);
    const double det = h00 * h11 - h01 * h01;
    if (!(det > 1e-12 * (h00 + h11) * (h00 + h11))) return std::nullopt;
    cv::Point2d step(-(h11 * g0 - h01 * g1) / det, -(h00 * g1 - h01 * g0) / det);
    const double length = std::hypot(step.x, step.y);
    if (!std::isfinite(length)) return std::nullopt;
    if (length > 1) step *= 1 / length;  // Gauss-Newton can overshoot far from the junction
    c += step;
    if (std::hypot(c.x - begin.x, c.y - begin.y) > options.max_shift_px) return std::nullopt;
    if (length < 1e-3) {
      converged = true;
      break;
    }
  }
  if (!converged) return std::nullopt;

  // How symmetric the window is about the result.
  const Moments m = PairMoments(patch, work->disc, c);
  const double contrast = std::sqrt(std::max(0.0, m.aa + m.bb) / (2 * m.w));
  if (!(contrast >= options.min_contrast)) return std::nullopt;
  const double symmetry = m.ab / std::sqrt(m.aa * m.bb);
  if (!(symmetry >= options.min_symmetry)) return std::nullopt;
  SaddleFit fit{c + origin, symmetry};
  if (options.bend_response) {
    std::array<double, 3> h{};
    std::array<std::array<double, 3>, 3> moments{};
    BendMoments(patch, work->disc, c, &h, &moments);
    const cv::Matx22d h_inverse = cv::Matx22d(h[0], h[1], h[1], h[2]).inv();
    for (size_t k = 0; k < 3; ++k) {
      const std::array<double, 3>& mk = moments[k];
      fit.bend_response[k] = -0.5 * h_inverse * cv::Matx22d(mk[0], mk[1], mk[1], mk[2]);
    }
  }
  return fit;
}

}  // namespace

std::optional<SaddleFit> RefineSaddlePoint(const cv::Mat& grey, const cv::Point2d& start,
                                           double half_window_px,
                                           const SaddleRefineOptions& options) {
  Workspace work;
  return Refine(grey, start, half_window_px, options, &work);
}

cv::Point2d CorrectForBentEdges(const SaddleFit& fit, const EdgeBend& bend) {
  const cv::Vec2d shift = fit.bend_response[0] * cv::Vec2d(bend.xx.x, bend.xx.y) +
                          fit.bend_response[1] * cv::Vec2d(bend.xy.x, bend.xy.y) +
                          fit.bend_response[2] * cv::Vec2d(bend.yy.x, bend.yy.y);
  return fit.pixel + cv::Point2d(shift[0], shift[1]);
}

std::vector<std::optional<SaddleFit>> RefineSaddlePoints(const cv::Mat& grey,
                                                         std::vector<cv::Point2f>* corners,
                                                         const std::vector<double>& half_windows_px,
                                                         const SaddleRefineOptions& options) {
  CV_Assert(half_windows_px.size() == corners->size());
  std::vector<std::optional<SaddleFit>> fits(corners->size());
  Workspace work;
  for (size_t k = 0; k < corners->size(); ++k) {
    fits[k] = Refine(grey, cv::Point2d((*corners)[k]), half_windows_px[k], options, &work);
    if (fits[k]) (*corners)[k] = cv::Point2f(fits[k]->pixel);
  }
  return fits;
}

}  // namespace iris::calib
