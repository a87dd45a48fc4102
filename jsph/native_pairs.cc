// jsph's compiled pair sums: the summation density (eq. 6), the momentum (eq. 5) with
// Monaghan's artificial viscosity (eqs. 9-11) and the energy (eq. 8), each one loop over a
// row's listed pairs; the continuity density's rate (eq. 7, with delta-SPH's diffusion); the
// Lennard-Jones wall force (eq. 12); the generalised wall's extrapolation;
// grad-h's own-h density and momentum (density_own, momentum_gradh); and the cell search that
// builds those lists (grid_build).
//
// The same equations as jsph/physics.py (geometry, summation_density, pressure_term,
// viscosity, momentum_rate), for a dense neighbour list idx[R, K] (M marks an empty slot)
// over M points.  Called from jsph/native.py through XLA's FFI; the gradients are those of
// the JAX functions (jax.custom_vjp), so this file holds forward passes only.
//
// Why: XLA's CPU backend evaluates the pair terms as about 25 separate loops over [R, K]
// arrays (it will not repeat a division or a square root for two consumers), about 1 ns per
// element per loop; here each pair's terms stay in registers.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <type_traits>
#include <vector>

#include <omp.h>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

enum KernelId : int64_t { CUBIC = 0, QUINTIC = 1, WENDLAND = 2 };

template <typename T, int KER, int D>
struct Kern {
  // f(q) and df/dq of jsph/kernels.py (sigma and the powers of h applied by the caller)
  static inline void f_df(T q, T& f, T& df) {
    if constexpr (KER == CUBIC) {
      T a = std::max(T(2) - q, T(0)), b = std::max(T(1) - q, T(0));
      f = T(0.25) * a * a * a - b * b * b;
      df = T(-0.75) * a * a + T(3) * b * b;
    } else if constexpr (KER == QUINTIC) {
      T a = std::max(T(3) - q, T(0)), b = std::max(T(2) - q, T(0)),
        c = std::max(T(1) - q, T(0));
      T a2 = a * a, b2 = b * b, c2 = c * c;
      T a4 = a2 * a2, b4 = b2 * b2, c4 = c2 * c2;
      f = a4 * a - T(6) * b4 * b + T(15) * c4 * c;
      df = T(-5) * (a4 - T(6) * b4 + T(15) * c4);
    } else {  // Wendland C2, u = (1 - q/2)_+
      T u = std::max(T(1) - T(0.5) * q, T(0));
      if constexpr (D == 1) {
        f = u * u * u * (T(1) + T(1.5) * q);
        df = T(-1.5) * u * u * (T(1) + T(1.5) * q) + T(1.5) * u * u * u;
      } else {
        T u3 = u * u * u;
        f = u3 * u * (T(1) + T(2) * q);
        df = T(-2) * u3 * (T(1) + T(2) * q) + T(2) * u3 * u;
      }
    }
  }
};

template <typename T, int D>
inline T ipow(T h) {  // h^D
  if constexpr (D == 1) return h;
  if constexpr (D == 2) return h * h;
  return h * h * h;
}

// |x_a - x_b| (|dx| in 1D: no square root)
template <typename T, int D>
inline T distance(const T* pa, const T* pb) {
  if constexpr (D == 1) {
    return std::fabs(pa[0] - pb[0]);
  } else {
    T r2 = 0;
    for (int d = 0; d < D; ++d) {
      const T dx = pa[d] - pb[d];
      r2 += dx * dx;
    }
    return std::sqrt(r2);
  }
}

// x_ab (into dx), v_ab . x_ab (into vx; the velocities follow the positions) and |x_ab|
template <typename T, int D>
inline T separation(const T* pa, const T* pb, T* dx, T& vx) {
  T r2 = 0;
  vx = 0;
  for (int d = 0; d < D; ++d) {
    dx[d] = pa[d] - pb[d];
    r2 += dx[d] * dx[d];
    vx += (pa[D + d] - pb[D + d]) * dx[d];
  }
  if constexpr (D == 1) {
    return std::fabs(dx[0]);
  } else {
    return std::sqrt(r2);
  }
}

// the row's slots up to its last listed one (lists are mostly left-packed: the empty tail of
// a row is skipped, whatever the order of the slots before it)
inline int64_t listed_prefix(const int32_t* row, int64_t K, int64_t M) {
  int64_t n = K;
  while (n > 0 && row[n - 1] >= M) --n;
  return n;
}

// Pi_ab of a pair in the sums that approaches (v_ab . x_ab < 0; else 0), and its -phi_ab
// (else 0) for the time step                                                 # eqs. (9), (10)
template <typename T>
inline T monaghan(T vx, T r, T hab, T cab, T rab, T alpha, T beta, T e2, bool on, T& neg_phi) {
  const T phi = hab * vx / (r * r + e2 * hab * hab);
  const bool in = on & (vx < T(0));
  neg_phi = in ? -phi : T(0);
  return in ? (-alpha * cab * phi + beta * phi * phi) / rab : T(0);
}

// rho_a = m_a W(0, h_a) + sum_b m_b W(r_ab, h_ab)                 # eq. (6)
// pts[M, D + 3]: x (D), h, m, include -- one row per point, so a neighbour is one load
template <typename T, int KER, int D>
void density(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T sigma,
             T* rho) {
  constexpr int W = D + 3;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    T f0, df0;
    Kern<T, KER, D>::f_df(T(0), f0, df0);
    const T* pa = pts + a * W;
    const T ha = pa[D];
    T s = pa[D + 1] * (sigma / ipow<T, D>(ha) * f0);
    const int32_t* row = idx + a * K;
    // no branch in the loop, so that it runs in SIMD lanes: an empty or excluded slot reads
    // point 0 and is weighted by 0
    const int64_t n = listed_prefix(row, K, M);
#pragma omp simd reduction(+ : s)
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      const bool listed = b < M;
      const T* pb = pts + int64_t(listed ? b : 0) * W;
      const T on = (listed & (pb[D + 2] != T(0))) ? T(1) : T(0);
      const T r = distance<T, D>(pa, pb);
      const T hab = T(0.5) * (ha + pb[D]);
      T f, df;
      Kern<T, KER, D>::f_df(r / hab, f, df);
      s += on * pb[D + 1] * (sigma / ipow<T, D>(hab) * f);
    }
    rho[a] = s;
  }
}

// dv_a = -sum_b m_b t_ab grad_a W_ab, t_ab = q_a + q_b + Pi_ab, q = P / rho^2  # eqs. (5), (11)
// Pi_ab = (-alpha c_ab phi_ab + beta phi_ab^2) / rho_ab when v_ab . x_ab < 0     # eq. (9)
// phi_ab = h_ab v_ab . x_ab / (r_ab^2 + (eps h_ab)^2)                          # eq. (10)
// Also mu_a = max_b (-phi_ab) over approaching pairs (0 if none), for the time step, and
// the energy's pair factors s_ab = m_b t^e_ab (dW/dr)_ab / r_ab (t^e = t, or 2 q_a + Pi_ab:
// "own"), so that de_a/dt = 1/2 sum_b s_ab v_ab . x_ab (eq. 8) with any velocities.
// The viscosity is evaluated for every pair and selected, not branched on: whether a pair
// approaches is close to random across a row, and a mispredicted branch costs more.
template <typename T, int KER, int D>
void momentum(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T sigma,
              T alpha, T beta, T eps, bool viscous, bool own, T* acc, T* mu_out, T* se) {
  // pts[M, 2 D + 6]: x (D), v (D), h, m, q = P / rho^2, rho, c, include
  constexpr int W = 2 * D + 6, H = 2 * D;
  const T e2 = eps * eps;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    T acc_a[D] = {};
    T mu = 0;
    const T* pa = pts + a * W;
    const T ha = pa[H], qa = pa[H + 2], ra = pa[H + 3], ca = pa[H + 4];
    const int32_t* row = idx + a * K;
    T* s_row = se + a * K;
    T ax = 0, ay = 0, az = 0;  // acc_a, one scalar per axis (SIMD reductions)
    // no branch in the loop, so that it runs in SIMD lanes: an empty or excluded slot reads
    // point 0, at a safe distance, and is weighted by 0
    const int64_t n = listed_prefix(row, K, M);
    for (int64_t k = n; k < K; ++k) s_row[k] = T(0);
#pragma omp simd reduction(+ : ax, ay, az) reduction(max : mu)
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      const bool listed = b < M;
      const T* pb = pts + int64_t(listed ? b : 0) * W;
      const bool on = listed & (pb[H + 5] != T(0));
      T dx[D], vx;
      T r = separation<T, D>(pa, pb, dx, vx);
      r = on ? r : T(1);
      const T hab = T(0.5) * (ha + pb[H]), qb = pb[H + 2];
      T f, df;
      Kern<T, KER, D>::f_df(r / hab, f, df);
      const T dwdr = sigma / (ipow<T, D>(hab) * hab) * df;
      T t = qa + qb;
      if (viscous) {
        const T cab = T(0.5) * (ca + pb[H + 4]);
        const T rab = T(0.5) * (ra + pb[H + 3]);
        T neg_phi;
        t += monaghan(vx, r, hab, cab, rab, alpha, beta, e2, on, neg_phi);
        mu = std::max(mu, neg_phi);
      }
      const T te = own ? (t - qb + qa) : t;
      const T s = on ? dwdr / r * pb[H + 1] : T(0);  // m_b (dW/dr) / r, 0 off the list
      ax -= s * t * dx[0];
      if constexpr (D > 1) ay -= s * t * dx[1];
      if constexpr (D > 2) az -= s * t * dx[2];
      s_row[k] = te * s;
    }
    acc_a[0] = ax;
    if constexpr (D > 1) acc_a[1] = ay;
    if constexpr (D > 2) acc_a[2] = az;
    for (int d = 0; d < D; ++d) acc[a * D + d] = acc_a[d];
    mu_out[a] = mu;
  }
}

// de_a/dt = 1/2 sum_b s_ab u_ab . x_ab with the factors s of momentum()        # eq. (8)
// pts[M, 2 D]: x (D), u (D)
template <typename T, int D>
void heating(const T* pts, const int32_t* idx, const T* se, int64_t R, int64_t K, int64_t M,
             T* de) {
  constexpr int W = 2 * D;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    const T* pa = pts + a * W;
    const int32_t* row = idx + a * K;
    const T* s_row = se + a * K;
    const int64_t n = listed_prefix(row, K, M);
    T sum = 0;
#pragma omp simd reduction(+ : sum)
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      const T* pb = pts + int64_t(b < M ? b : 0) * W;
      T ux = 0;
      for (int d = 0; d < D; ++d) ux += (pa[D + d] - pb[D + d]) * (pa[d] - pb[d]);
      sum += s_row[k] * ux;  // s is 0 off the list
    }
    de[a] = T(0.5) * sum;
  }
}

// drho_a/dt = sum_b m_b v_ab . grad_a W_ab                                     # eq. (7)
//   + 2 delta h_ab c_ab sum_b (m_b / rho_b) (rho_a - rho_b) x_ab . grad_a W_ab
//                                / (r_ab^2 + 0.01 h_ab^2)     (delta-SPH, with `diffuse`)
// grad_a W_ab = (dW/dr)_ab x_ab / r_ab, so v_ab . grad_a W_ab = (dW/dr) / r v_ab . x_ab and
// x_ab . grad_a W_ab = (dW/dr) r_ab.  The equations of physics.continuity_rate and
// physics.density_diffusion.  pts[M, 2 D + 5]: x (D), v (D), h, m, rho, c, include
template <typename T, int KER, int D>
void continuity(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T sigma,
                T delta, bool diffuse, T* out) {
  constexpr int W = 2 * D + 5, H = 2 * D;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    const T* pa = pts + a * W;
    const T ha = pa[H], ra = pa[H + 2], ca = pa[H + 3];
    const int32_t* row = idx + a * K;
    const int64_t n = listed_prefix(row, K, M);
    T s = 0, sd = 0;
    // no branch in the loop (SIMD lanes): an empty or excluded slot reads point 0, weight 0
#pragma omp simd reduction(+ : s, sd)
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      const bool listed = b < M;
      const T* pb = pts + int64_t(listed ? b : 0) * W;
      const bool on = listed & (pb[H + 4] != T(0));
      T dx[D], vx;
      T r = separation<T, D>(pa, pb, dx, vx);
      r = on ? r : T(1);
      const T hab = T(0.5) * (ha + pb[H]);
      T f, df;
      Kern<T, KER, D>::f_df(r / hab, f, df);
      const T dwdr = on ? sigma / (ipow<T, D>(hab) * hab) * df : T(0);
      const T mb = pb[H + 1];
      s += mb * dwdr / r * vx;
      if (diffuse) {
        const T rb = pb[H + 2], cab = T(0.5) * (ca + pb[H + 3]);
        sd += hab * cab * mb / rb * (ra - rb) * dwdr * r / (r * r + T(0.01) * hab * hab);
      }
    }
    out[a] = s + T(2) * delta * sd;
  }
}

// The wall force of eq. (12) on the rows, from their listed wall neighbours, and each row's
// highest rate in it (for the time step), as jsph/boundaries.py's lj_acceleration and
// lj_frequency:
//   f_ab = D [(r0/r)^n1 - (r0/r)^n2] x_ab / r^2  for r < r0                     # eq. (12)
//   omega_a^2 = max_b max(k_ab, (n1 w_ab / r0)^2), k_ab = D [(n1+1) q^n1 - (n2+1) q^n2] / r^2
//   (r < r0), w_ab = max(0, -v_ab . x_ab / r) (r < 2 r0);  omega_a >= 1e-150
// pts[M, 2 D + 1]: x (D), v (D), wall (1: a wall particle)
template <typename T>
inline T ipow_n(T q, int64_t n) {
  T out = 1;
  for (int64_t i = 0; i < n; ++i) out *= q;
  return out;
}

template <typename T, int D>
void lj(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T d, T r0,
        int64_t n1, int64_t n2, T* acc, T* rate) {
  constexpr int W = 2 * D + 1;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    const T* pa = pts + a * W;
    const int32_t* row = idx + a * K;
    const int64_t n = listed_prefix(row, K, M);
    T f[D] = {};
    T kmax = 0;
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      if (b >= M) continue;
      const T* pb = pts + int64_t(b) * W;
      if (pb[2 * D] == T(0)) continue;  // only wall neighbours push
      T dx[D], vx;
      const T r = separation<T, D>(pa, pb, dx, vx);
      if (r < T(2) * r0) {
        const T w = std::max(-vx / r, T(0)) * T(n1) / r0;
        kmax = std::max(kmax, w * w);
      }
      if (r < r0) {
        const T q = r0 / r, q1 = ipow_n(q, n1), q2 = ipow_n(q, n2);
        const T mag = d * (q1 - q2) / (r * r);
        for (int i = 0; i < D; ++i) f[i] += mag * dx[i];
        kmax = std::max(kmax, d * (T(n1 + 1) * q1 - T(n2 + 1) * q2) / (r * r));
      }
    }
    for (int i = 0; i < D; ++i) acc[a * D + i] = f[i];
    rate[a] = std::sqrt(std::max(kmax, T(1e-300)));
  }
}

// The generalised wall's extrapolation (Adami, Hu & Adams 2012, eqs. 22, 27) as
// jsph/physics.py's wall_extrapolation: each source row a scatters onto its listed target
// columns w the sums S_w = sum_a W_wa [1, f_a (F fields), rho_a (x_w - x_a) . g], into
// per-thread buffers (static schedule: reproducible sums) added after the loop.
// pts[M, D + 4 + F]: x (D), h, source, target, rho, f (F);  out[M, F + 2]: S (0 off target)
template <typename T, int KER, int D>
void extrapolate(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, int64_t F,
                 T sigma, const T* g, T* out) {
  const int64_t W = D + 4 + F, A = F + 2;
  const int nt = omp_get_max_threads();
  std::vector<T> buf(size_t(nt) * M * A, T(0));
#pragma omp parallel
  {
    T* mine = buf.data() + size_t(omp_get_thread_num()) * M * A;
#pragma omp for schedule(static, 64)
    for (int64_t a = 0; a < R; ++a) {
      const T* pa = pts + a * W;
      if (pa[D + 1] == T(0)) continue;  // not a source row
      const T ha = pa[D], rho_a = pa[D + 3];
      const int32_t* row = idx + a * K;
      const int64_t n = listed_prefix(row, K, M);
      for (int64_t k = 0; k < n; ++k) {
        const int32_t b = row[k];
        if (b >= M) continue;
        const T* pb = pts + int64_t(b) * W;
        if (pb[D + 2] == T(0)) continue;  // not a target column
        T xg = 0, r2 = 0;
        for (int d = 0; d < D; ++d) {
          const T dx = pb[d] - pa[d];  // x_w - x_a
          r2 += dx * dx;
          xg += dx * g[d];
        }
        const T r = D == 1 ? std::fabs(pb[0] - pa[0]) : std::sqrt(r2);
        const T hab = T(0.5) * (ha + pb[D]);
        T f, df;
        Kern<T, KER, D>::f_df(r / hab, f, df);
        const T w = sigma / ipow<T, D>(hab) * f;
        T* to = mine + int64_t(b) * A;
        to[0] += w;
        for (int64_t i = 0; i < F; ++i) to[1 + i] += w * pa[D + 4 + i];
        to[F + 1] += w * rho_a * xg;
      }
    }
#pragma omp for schedule(static)
    for (int64_t b = 0; b < M; ++b) {
      for (int64_t i = 0; i < A; ++i) {
        T sum = 0;
        for (int t = 0; t < nt; ++t) sum += buf[(size_t(t) * M + b) * A + i];
        out[b * A + i] = sum;
      }
    }
  }
}

// grad-h (Springel & Hernquist 2002): each particle's own kernel W(r, h_a).
// rho_a(h_a) = m_a W(0, h_a) + sum_b m_b W(r_ab, h_a) and d rho_a / d h_a, for the Newton
// solve of rho_a = m_a (eta / h_a)^d (jsph/physics.py, own_h_sums); pts as density()'s
template <typename T, int KER, int D>
void density_own(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T sigma,
                 T* rho, T* drho) {
  constexpr int W = D + 3;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    T f0, df0;
    Kern<T, KER, D>::f_df(T(0), f0, df0);
    const T* pa = pts + a * W;
    const T ha = pa[D], ma = pa[D + 1];
    const T w = sigma / ipow<T, D>(ha), wh = w / ha;  // W = w f(q), dW/dh = -wh (D f + q f')
    T s = ma * w * f0, sh = -ma * wh * (T(D) * f0);
    const int32_t* row = idx + a * K;
    const int64_t n = listed_prefix(row, K, M);
#pragma omp simd reduction(+ : s, sh)
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      const bool listed = b < M;
      const T* pb = pts + int64_t(listed ? b : 0) * W;
      const T mb = (listed & (pb[D + 2] != T(0))) ? pb[D + 1] : T(0);
      const T q = distance<T, D>(pa, pb) / ha;
      T f, df;
      Kern<T, KER, D>::f_df(q, f, df);
      s += mb * w * f;
      sh -= mb * wh * (T(D) * f + q * df);
    }
    rho[a] = s;
    drho[a] = sh;
  }
}

// dv_a = -sum_b m_b [q_a dW_a + q_b dW_b + Pi_ab (dW_a + dW_b) / 2] x_ab / r_ab, with
// dW_a = (dW/dr)(r_ab, h_a) and q = P / (Omega rho^2); Pi_ab as momentum()'s, at the
// pair mean of the h the list was searched with (hv)            # eqs. (5), (9)-(11), grad-h
// mu_a as momentum()'s, and the energy's pair factors
// s_ab = m_b [2 q_a dW_a + Pi_ab (dW_a + dW_b) / 2] / r_ab: de_a/dt = 1/2 sum_b s_ab
// v_ab . x_ab (eq. 8 in the own-pressure form grad-h conserves energy with)
template <typename T, int KER, int D>
void momentum_gradh(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T sigma,
                    T alpha, T beta, T eps, bool viscous, T* acc, T* mu_out, T* se) {
  // pts[M, 2 D + 7]: x (D), v (D), h, m, q = P / (Omega rho^2), rho, c, include, hv
  constexpr int W = 2 * D + 7, H = 2 * D;
  const T e2 = eps * eps;
#pragma omp parallel for schedule(static)
  for (int64_t a = 0; a < R; ++a) {
    const T* pa = pts + a * W;
    const T ha = pa[H], qa = pa[H + 2], ra = pa[H + 3], ca = pa[H + 4], hva = pa[H + 6];
    const T wa = sigma / (ipow<T, D>(ha) * ha);
    const int32_t* row = idx + a * K;
    T* s_row = se + a * K;
    T ax = 0, ay = 0, az = 0, mu = 0;
    const int64_t n = listed_prefix(row, K, M);
    for (int64_t k = n; k < K; ++k) s_row[k] = T(0);
#pragma omp simd reduction(+ : ax, ay, az) reduction(max : mu)
    for (int64_t k = 0; k < n; ++k) {
      const int32_t b = row[k];
      const bool listed = b < M;
      const T* pb = pts + int64_t(listed ? b : 0) * W;
      const bool on = listed & (pb[H + 5] != T(0));
      T dx[D], vx;
      T r = separation<T, D>(pa, pb, dx, vx);
      r = on ? r : T(1);
      const T hb = pb[H];
      T f, dfa, dfb;
      Kern<T, KER, D>::f_df(r / ha, f, dfa);
      Kern<T, KER, D>::f_df(r / hb, f, dfb);
      const T dwa = wa * dfa, dwb = sigma / (ipow<T, D>(hb) * hb) * dfb;
      T pi = 0;
      if (viscous) {
        const T hvab = T(0.5) * (hva + pb[H + 6]);
        const T cab = T(0.5) * (ca + pb[H + 4]);
        const T rab = T(0.5) * (ra + pb[H + 3]);
        T neg_phi;
        pi = monaghan(vx, r, hvab, cab, rab, alpha, beta, e2, on, neg_phi);
        mu = std::max(mu, neg_phi);
      }
      const T visc = T(0.5) * pi * (dwa + dwb);
      const T g = on ? pb[H + 1] / r : T(0);  // m_b / r, 0 off the list
      const T t = g * (qa * dwa + pb[H + 2] * dwb + visc);
      ax -= t * dx[0];
      if constexpr (D > 1) ay -= t * dx[1];
      if constexpr (D > 2) az -= t * dx[2];
      s_row[k] = g * (T(2) * qa * dwa + visc);
    }
    acc[a * D] = ax;
    if constexpr (D > 1) acc[a * D + 1] = ay;
    if constexpr (D > 2) acc[a * D + 2] = az;
    mu_out[a] = mu;
  }
}

// The sorted cell search of jsph/neighbours.py (GridNeighbours._build), compiled.  Points are
// binned by a stable counting sort over cells (the last axis fastest; a point beyond the box
// by more than `reach` joins no cell); row a reads the cells within k of its own, column by
// column along the last axis, and keeps b != a when |x_ab|^2 < ((R_a + R_b) / 2 + skin)^2,
// left-packed into K slots (M fills the rest).  The same rows, in the same order, as the JAX
// build, but for pairs at the search radius itself, which either side may round in or out
// (XLA's and this loop's sums of squares differ in the last bit; such a pair is beyond the
// kernel's support by the skin, so it cannot interact before the list is rebuilt).
// stats = (the largest count, the largest column run read).
template <typename T, int D>
void grid_build(const T* x, const T* rad, int64_t M, int64_t R, int64_t K, const double* lo,
                const double* hi, const int64_t* shape, double cell, int64_t k, double skin,
                double reach, int32_t* idx, int32_t* stats) {
  int64_t ncell = 1;
  for (int d = 0; d < D; ++d) ncell *= shape[d];
  const T tcell = T(cell), tskin = T(skin);
  auto coords = [&](const T* p, int64_t* c) {  // the point's cell, clipped into the grid
    for (int d = 0; d < D; ++d) {
      T f = std::floor((p[d] - T(lo[d])) / tcell);
      f = std::min(std::max(f, T(0)), T(shape[d] - 1));
      c[d] = int64_t(f);
    }
  };
  std::vector<int64_t> cid(M);
  std::vector<int64_t> first(ncell + 2, 0);  // cell c's points: sorted[first[c], first[c+1])
  for (int64_t i = 0; i < M; ++i) {
    int64_t c[D], lin = 0;
    bool absent = false;
    coords(x + i * D, c);
    for (int d = 0; d < D; ++d) {
      const T xd = x[i * D + d];
      absent |= (xd < T(lo[d]) - T(reach)) | (xd > T(hi[d]) + T(reach));
      lin = lin * shape[d] + c[d];
    }
    cid[i] = absent ? ncell : lin;
    ++first[cid[i] + 1];
  }
  for (int64_t c = 0; c <= ncell; ++c) first[c + 1] += first[c];
  std::vector<int32_t> sorted(M);
  {
    std::vector<int64_t> fill(first.begin(), first.end() - 1);
    for (int64_t i = 0; i < M; ++i) sorted[fill[cid[i]]++] = int32_t(i);  // stable
  }
  const int64_t sz = shape[D - 1];
  int32_t max_count = 0, max_run = 0;
#pragma omp parallel for schedule(dynamic, 256) reduction(max : max_count, max_run)
  for (int64_t a = 0; a < R; ++a) {
    int64_t c[D];
    coords(x + a * D, c);
    const T* xa = x + a * D;
    const T ra = rad[a];
    int32_t* row = idx + a * K;
    int64_t n = 0;
    constexpr int L = D - 1;  // leading axes: each offset of theirs is one column
    int64_t span = 1;
    for (int d = 0; d < L; ++d) span *= 2 * k + 1;
    const int64_t zl = std::max<int64_t>(c[L] - k, 0), zh = std::min<int64_t>(c[L] + k, sz - 1);
    for (int64_t o = 0; o < span; ++o) {  // the first leading axis slowest (meshgrid "ij")
      int64_t col = 0, rest = o;
      bool ok = true;
      int64_t lead[L > 0 ? L : 1];
      for (int d = L - 1; d >= 0; --d) {
        lead[d] = c[d] + rest % (2 * k + 1) - k;
        rest /= 2 * k + 1;
      }
      for (int d = 0; d < L; ++d) {
        ok &= (lead[d] >= 0) & (lead[d] < shape[d]);
        col = col * shape[d] + lead[d];
      }
      if (!ok) continue;
      const int64_t s = first[col * sz + zl], e = first[col * sz + zh + 1];
      max_run = std::max(max_run, int32_t(e - s));
      for (int64_t p = s; p < e; ++p) {
        const int32_t b = sorted[p];
        const T* xb = x + int64_t(b) * D;
        T r2 = 0;
        for (int d = 0; d < D; ++d) {
          const T dx = xb[d] - xa[d];
          r2 += dx * dx;
        }
        const T rch = T(0.5) * (rad[b] + ra) + tskin;
        if ((r2 < rch * rch) & (b != a)) {
          if (n < K) row[n] = b;
          ++n;
        }
      }
    }
    for (int64_t j = n; j < K; ++j) row[j] = int32_t(M);
    max_count = std::max(max_count, int32_t(n));
  }
  stats[0] = max_count;
  stats[1] = max_run;
}

// ---- each pair once -------------------------------------------------------------------
// For a list that is symmetric among its R rows (b in row a iff a in row b, for a, b < R;
// the grid search's lists are), each pair is evaluated once, from the row of its lower
// index: row a keeps its entries b > a (every image b >= R among them).  What falls on the
// other point goes into a per-thread buffer of R (+1 for the images' discarded share),
// summed after the loop.  Same equations as density() and momentum(), the sums in another
// order.

// mirror[a, k] = the slot of a in row b = idx[a, k], for b < R and b > a; else -1.
// Returns how many such pairs were missing from b's row (0 for a symmetric list).
// O(R K): each row b's entries a < b are grouped by a (a counting sort), then row a finds
// the slot of each such b through a map of its own row.
inline int64_t mirror_slots(const int32_t* idx, int64_t R, int64_t K, int64_t M,
                            int32_t* mirror) {
  std::vector<int64_t> first(R + 1, 0);
  for (int64_t b = 0; b < R; ++b) {
    const int32_t* row = idx + b * K;
    const int64_t n = listed_prefix(row, K, M);
    for (int64_t j = 0; j < n; ++j)
      if (row[j] < b) ++first[row[j] + 1];
  }
  for (int64_t a = 0; a < R; ++a) first[a + 1] += first[a];
  std::vector<int32_t> from_b(first[R]), slot_j(first[R]);
  {
    std::vector<int64_t> fill(first.begin(), first.end() - 1);
    for (int64_t b = 0; b < R; ++b) {
      const int32_t* row = idx + b * K;
      const int64_t n = listed_prefix(row, K, M);
      for (int64_t j = 0; j < n; ++j) {
        const int32_t a = row[j];
        if (a < b) {
          from_b[fill[a]] = int32_t(b);
          slot_j[fill[a]++] = int32_t(j);
        }
      }
    }
  }
  int64_t missing = 0;
#pragma omp parallel reduction(+ : missing)
  {
    std::vector<int32_t> pos(M, -1);  // this row's slot of each point
#pragma omp for schedule(dynamic, 256)
    for (int64_t a = 0; a < R; ++a) {
      const int32_t* row = idx + a * K;
      int32_t* out = mirror + a * K;
      const int64_t n = listed_prefix(row, K, M);
      for (int64_t k = 0; k < K; ++k) out[k] = -1;
      for (int64_t k = 0; k < n; ++k) pos[row[k]] = int32_t(k);
      for (int64_t r = first[a]; r < first[a + 1]; ++r) {
        const int32_t k = pos[from_b[r]];
        if (k >= 0) out[k] = slot_j[r];
      }
      for (int64_t k = 0; k < n; ++k) {
        const int32_t b = row[k];
        missing += (b > a) & (b < R) & (out[k] < 0);
        pos[b] = -1;
      }
    }
  }
  return missing;
}

// a row's entries b > a: their points and slots, packed (scalar; a row holds ~100)
inline int64_t upper_entries(const int32_t* row, int64_t n, int64_t a, int32_t* hb,
                             int32_t* hk) {
  int64_t m = 0;
  for (int64_t k = 0; k < n; ++k) {
    if (row[k] > a) {
      hb[m] = row[k];
      hk[m++] = int32_t(k);
    }
  }
  return m;
}

// Rows go to threads by a static schedule, so each thread's buffer holds the same shares
// every call and the sums are bitwise reproducible for a given thread count (a restart
// continues the run it interrupted exactly; a dynamic schedule changed the last bit).
template <typename T, int KER, int D>
void density_once(const T* pts, const int32_t* idx, int64_t R, int64_t K, int64_t M, T sigma,
                  T* rho) {
  constexpr int W = D + 3;
  const int nt = omp_get_max_threads();
  std::vector<T> buf(size_t(nt) * (R + 1), T(0));
#pragma omp parallel
  {
    T* mine = buf.data() + size_t(omp_get_thread_num()) * (R + 1);
    std::vector<int32_t> hb(K), hk(K);
    T f0, df0;
    Kern<T, KER, D>::f_df(T(0), f0, df0);
#pragma omp for schedule(static, 64)
    for (int64_t a = 0; a < R; ++a) {
      const T* pa = pts + a * W;
      const T ha = pa[D], ma = pa[D + 1], ina = pa[D + 2] != T(0) ? T(1) : T(0);
      T s = ma * (sigma / ipow<T, D>(ha) * f0);
      const int32_t* row = idx + a * K;
      const int64_t m = upper_entries(row, listed_prefix(row, K, M), a, hb.data(), hk.data());
#pragma omp simd reduction(+ : s)
      for (int64_t j = 0; j < m; ++j) {
        const int32_t b = hb[j];
        const T* pb = pts + int64_t(b) * W;
        const T inb = pb[D + 2] != T(0) ? T(1) : T(0);
        const T r = distance<T, D>(pa, pb);
        const T hab = T(0.5) * (ha + pb[D]);
        T f, df;
        Kern<T, KER, D>::f_df(r / hab, f, df);
        const T w = sigma / ipow<T, D>(hab) * f;
        s += inb * pb[D + 1] * w;
        mine[b < R ? b : R] += ina * ma * w;  // slot R: an image's share, discarded
      }
      mine[a] += s;
    }
#pragma omp for schedule(static)
    for (int64_t a = 0; a < R; ++a) {
      T t = 0;
      for (int i = 0; i < nt; ++i) t += buf[size_t(i) * (R + 1) + a];
      rho[a] = t;
    }
  }
}

template <typename T, int KER, int D>
void momentum_once(const T* pts, const int32_t* idx, const int32_t* mirror, int64_t R,
                   int64_t K, int64_t M, T sigma, T alpha, T beta, T eps, bool viscous,
                   bool own, T* acc, T* mu_out, T* se) {
  constexpr int W = 2 * D + 6, H = 2 * D, A = D + 1;  // per point in a buffer: acc, mu
  const T e2 = eps * eps;
  const int nt = omp_get_max_threads();
  std::vector<T> buf(size_t(nt) * (R + 1) * A, T(0));
#pragma omp parallel
  {
    T* mine = buf.data() + size_t(omp_get_thread_num()) * (R + 1) * A;
    std::vector<int32_t> hb(K), hk(K);
    T trash[1];
#pragma omp for schedule(static, 64)
    for (int64_t a = 0; a < R; ++a) {
      const T* pa = pts + a * W;
      const T ha = pa[H], ma = pa[H + 1], qa = pa[H + 2], ra = pa[H + 3], ca = pa[H + 4];
      const T ina = pa[H + 5] != T(0) ? T(1) : T(0);
      const int32_t* row = idx + a * K;
      const int32_t* mrow = mirror + a * K;
      T* s_row = se + a * K;
      const int64_t n = listed_prefix(row, K, M);
      for (int64_t k = n; k < K; ++k) s_row[k] = T(0);  // the slots b < a: row b writes them
      const int64_t m = upper_entries(row, n, a, hb.data(), hk.data());
      T ax = 0, ay = 0, az = 0, mu = 0;
#pragma omp simd reduction(+ : ax, ay, az) reduction(max : mu)
      for (int64_t j = 0; j < m; ++j) {
        const int32_t b = hb[j];
        const int32_t k = hk[j];
        const T* pb = pts + int64_t(b) * W;
        const T inb = pb[H + 5] != T(0) ? T(1) : T(0);
        T dx[D], vx;
        T r = separation<T, D>(pa, pb, dx, vx);
        const T hab = T(0.5) * (ha + pb[H]), qb = pb[H + 2];
        T f, df;
        Kern<T, KER, D>::f_df(r / hab, f, df);
        const T sdw = sigma / (ipow<T, D>(hab) * hab) * df / r;  // (dW/dr) / r
        T t = qa + qb, phi_in = T(0);
        if (viscous) {
          const T cab = T(0.5) * (ca + pb[H + 4]);
          const T rab = T(0.5) * (ra + pb[H + 3]);
          t += monaghan(vx, r, hab, cab, rab, alpha, beta, e2, true, phi_in);
        }
        const T fa = inb * pb[H + 1] * sdw, fb = ina * ma * sdw;  // m_b, m_a (dW/dr) / r
        ax -= fa * t * dx[0];
        if constexpr (D > 1) ay -= fa * t * dx[1];
        if constexpr (D > 2) az -= fa * t * dx[2];
        mu = std::max(mu, inb * phi_in);
        s_row[k] = fa * (own ? t - qb + qa : t);
        const bool row_b = b < R;
        T* to = mine + int64_t(row_b ? b : R) * A;  // slot R: an image's share, discarded
        for (int d = 0; d < D; ++d) to[d] += fb * t * dx[d];
        to[D] = std::max(to[D], ina * phi_in);
        T* sb = row_b ? se + int64_t(b) * K + mrow[k] : trash;
        *sb = fb * (own ? t - qa + qb : t);
      }
      T* own_a = mine + a * A;
      own_a[0] += ax;
      if constexpr (D > 1) own_a[1] += ay;
      if constexpr (D > 2) own_a[2] += az;
      own_a[D] = std::max(own_a[D], mu);
    }
#pragma omp for schedule(static)
    for (int64_t a = 0; a < R; ++a) {
      T v[D] = {}, u = 0;
      for (int i = 0; i < nt; ++i) {
        const T* p = buf.data() + (size_t(i) * (R + 1) + a) * A;
        for (int d = 0; d < D; ++d) v[d] += p[d];
        u = std::max(u, p[D]);
      }
      for (int d = 0; d < D; ++d) acc[a * D + d] = v[d];
      mu_out[a] = u;
    }
  }
}

template <typename T, int KER, typename... A>
bool density_dim(int64_t dim, bool once, A... args) {
  if (dim == 1) once ? density_once<T, KER, 1>(args...) : density<T, KER, 1>(args...);
  else if (dim == 2) once ? density_once<T, KER, 2>(args...) : density<T, KER, 2>(args...);
  else if (dim == 3) once ? density_once<T, KER, 3>(args...) : density<T, KER, 3>(args...);
  else return false;
  return true;
}

template <typename T, int KER, int D>
void momentum_either(bool once, const T* pts, const int32_t* idx, const int32_t* mirror,
                     int64_t R, int64_t K, int64_t M, T sigma, T alpha, T beta, T eps,
                     bool viscous, bool own, T* acc, T* mu, T* se) {
  if (once)
    momentum_once<T, KER, D>(pts, idx, mirror, R, K, M, sigma, alpha, beta, eps, viscous, own,
                             acc, mu, se);
  else
    momentum<T, KER, D>(pts, idx, R, K, M, sigma, alpha, beta, eps, viscous, own, acc, mu, se);
}

template <typename T, int KER, typename... A>
bool momentum_dim(int64_t dim, A... args) {
  if (dim == 1) momentum_either<T, KER, 1>(args...);
  else if (dim == 2) momentum_either<T, KER, 2>(args...);
  else if (dim == 3) momentum_either<T, KER, 3>(args...);
  else return false;
  return true;
}

// the row width of the packed points: a check that the caller packed for this dim
inline bool width_ok(int64_t w, int64_t dim, int64_t per_dim, int64_t extra) {
  return dim >= 1 && dim <= 3 && w == per_dim * dim + extra;
}

// run(kernel, dimension) with both as compile-time constants (std::integral_constant)
template <typename F>
ffi::Error dispatch(int64_t kernel, int64_t dim, F&& run) {
  auto with_dim = [&](auto ker) {
    if (dim == 1) return run(ker, std::integral_constant<int, 1>{}), true;
    if (dim == 2) return run(ker, std::integral_constant<int, 2>{}), true;
    if (dim == 3) return run(ker, std::integral_constant<int, 3>{}), true;
    return false;
  };
  bool ok = false;
  if (kernel == CUBIC) ok = with_dim(std::integral_constant<int, CUBIC>{});
  if (kernel == QUINTIC) ok = with_dim(std::integral_constant<int, QUINTIC>{});
  if (kernel == WENDLAND) ok = with_dim(std::integral_constant<int, WENDLAND>{});
  if (!ok) return ffi::Error::InvalidArgument("unsupported kernel or dimension");
  return ffi::Error::Success();
}

template <ffi::DataType DT>
ffi::Error DensityImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx,
                       ffi::ResultBuffer<DT> rho, int64_t dim, int64_t kernel, double sigma,
                       bool once) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 1, 3))
    return ffi::Error::InvalidArgument("points must be [M, dim + 3]");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  const T* p = pts.typed_data();
  const int32_t* ix = idx.typed_data();
  T* out = rho->typed_data();
  bool ok = false;
  if (kernel == CUBIC) ok = density_dim<T, CUBIC>(dim, once, p, ix, R, K, M, T(sigma), out);
  if (kernel == QUINTIC) ok = density_dim<T, QUINTIC>(dim, once, p, ix, R, K, M, T(sigma), out);
  if (kernel == WENDLAND)
    ok = density_dim<T, WENDLAND>(dim, once, p, ix, R, K, M, T(sigma), out);
  if (!ok) return ffi::Error::InvalidArgument("unsupported kernel or dimension");
  return ffi::Error::Success();
}

template <ffi::DataType DT>
ffi::Error MomentumImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx,
                        ffi::Buffer<ffi::S32> mirror, ffi::Buffer<DT> coef,
                        ffi::ResultBuffer<DT> acc, ffi::ResultBuffer<DT> mu,
                        ffi::ResultBuffer<DT> se, int64_t dim, int64_t kernel, double sigma,
                        bool viscous, bool own, bool once) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 2, 6))
    return ffi::Error::InvalidArgument("points must be [M, 2 dim + 6]");
  if (coef.element_count() != 3)
    return ffi::Error::InvalidArgument("coef must be (alpha, beta, eps)");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  if (once && mirror.element_count() != R * K)
    return ffi::Error::InvalidArgument("each pair once needs mirror [R, K] like idx");
  const T* cf = coef.typed_data();
  bool ok = false;
#define JSPH_MOMENTUM(KER)                                                                 \
  ok = momentum_dim<T, KER>(dim, once, pts.typed_data(), idx.typed_data(),                 \
                            mirror.typed_data(), R, K, M, T(sigma), cf[0], cf[1], cf[2],   \
                            viscous, own, acc->typed_data(), mu->typed_data(),             \
                            se->typed_data())
  if (kernel == CUBIC) JSPH_MOMENTUM(CUBIC);
  if (kernel == QUINTIC) JSPH_MOMENTUM(QUINTIC);
  if (kernel == WENDLAND) JSPH_MOMENTUM(WENDLAND);
#undef JSPH_MOMENTUM
  if (!ok) return ffi::Error::InvalidArgument("unsupported kernel or dimension");
  return ffi::Error::Success();
}

template <ffi::DataType DT>
ffi::Error HeatingImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx, ffi::Buffer<DT> se,
                       ffi::ResultBuffer<DT> de, int64_t dim) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 2, 0))
    return ffi::Error::InvalidArgument("points must be [M, 2 dim]");
  if (se.element_count() != shape[0] * shape[1])
    return ffi::Error::InvalidArgument("s must be [R, K] like idx");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  const T* p = pts.typed_data();
  const int32_t* ix = idx.typed_data();
  const T* s = se.typed_data();
  T* out = de->typed_data();
  if (dim == 1) heating<T, 1>(p, ix, s, R, K, M, out);
  if (dim == 2) heating<T, 2>(p, ix, s, R, K, M, out);
  if (dim == 3) heating<T, 3>(p, ix, s, R, K, M, out);
  return ffi::Error::Success();
}

template <ffi::DataType DT>
ffi::Error GridImpl(ffi::Buffer<DT> x, ffi::Buffer<DT> rad, ffi::ResultBuffer<ffi::S32> idx,
                    ffi::ResultBuffer<ffi::S32> stats, ffi::Span<const double> lo,
                    ffi::Span<const double> hi, ffi::Span<const int64_t> shape, double cell,
                    int64_t k, double skin, double reach) {
  using T = ffi::NativeType<DT>;
  auto xs = x.dimensions(), is = idx->dimensions();
  if (xs.size() != 2 || xs[1] < 1 || xs[1] > 3)
    return ffi::Error::InvalidArgument("points must be [M, dim], dim 1 to 3");
  const int64_t dim = xs[1], M = xs[0];
  if (lo.size() != size_t(dim) || hi.size() != size_t(dim) || shape.size() != size_t(dim))
    return ffi::Error::InvalidArgument("lo, hi and shape need one entry per axis");
  if (rad.element_count() != M) return ffi::Error::InvalidArgument("radii must be [M]");
  if (is.size() != 2 || is[0] > M) return ffi::Error::InvalidArgument("idx must be [R <= M, K]");
  const T* p = x.typed_data();
  const T* r = rad.typed_data();
  int32_t* out = idx->typed_data();
  int32_t* st = stats->typed_data();
#define JSPH_GRID(D)                                                                       \
  grid_build<T, D>(p, r, M, is[0], is[1], lo.begin(), hi.begin(), shape.begin(), cell, k, \
                   skin, reach, out, st)
  if (dim == 1) JSPH_GRID(1);
  if (dim == 2) JSPH_GRID(2);
  if (dim == 3) JSPH_GRID(3);
#undef JSPH_GRID
  return ffi::Error::Success();
}

template <ffi::DataType DT>
ffi::Error DensityOwnImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx,
                          ffi::ResultBuffer<DT> rho, ffi::ResultBuffer<DT> drho, int64_t dim,
                          int64_t kernel, double sigma) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 1, 3))
    return ffi::Error::InvalidArgument("points must be [M, dim + 3]");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  auto run = [&](auto ker, auto d) {
    density_own<T, decltype(ker)::value, decltype(d)::value>(
        pts.typed_data(), idx.typed_data(), R, K, M, T(sigma), rho->typed_data(),
        drho->typed_data());
  };
  return dispatch(kernel, dim, run);
}

template <ffi::DataType DT>
ffi::Error MomentumGradHImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx,
                             ffi::Buffer<DT> coef, ffi::ResultBuffer<DT> acc,
                             ffi::ResultBuffer<DT> mu, ffi::ResultBuffer<DT> se, int64_t dim,
                             int64_t kernel, double sigma, bool viscous) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 2, 7))
    return ffi::Error::InvalidArgument("points must be [M, 2 dim + 7]");
  if (coef.element_count() != 3)
    return ffi::Error::InvalidArgument("coef must be (alpha, beta, eps)");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  const T* cf = coef.typed_data();
  auto run = [&](auto ker, auto d) {
    momentum_gradh<T, decltype(ker)::value, decltype(d)::value>(
        pts.typed_data(), idx.typed_data(), R, K, M, T(sigma), cf[0], cf[1], cf[2], viscous,
        acc->typed_data(), mu->typed_data(), se->typed_data());
  };
  return dispatch(kernel, dim, run);
}

template <ffi::DataType DT>
ffi::Error ContinuityImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx, ffi::Buffer<DT> coef,
                          ffi::ResultBuffer<DT> drho, int64_t dim, int64_t kernel,
                          double sigma, bool diffuse) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 2, 5))
    return ffi::Error::InvalidArgument("points must be [M, 2 dim + 5]");
  if (coef.element_count() != 1) return ffi::Error::InvalidArgument("coef must be (delta,)");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  const T delta = coef.typed_data()[0];
  auto run = [&](auto ker, auto d) {
    continuity<T, decltype(ker)::value, decltype(d)::value>(
        pts.typed_data(), idx.typed_data(), R, K, M, T(sigma), delta, diffuse,
        drho->typed_data());
  };
  return dispatch(kernel, dim, run);
}

template <ffi::DataType DT>
ffi::Error LjImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx, ffi::Buffer<DT> coef,
                  ffi::ResultBuffer<DT> acc, ffi::ResultBuffer<DT> rate, int64_t dim, int64_t n1,
                  int64_t n2) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || !width_ok(ps[1], dim, 2, 1))
    return ffi::Error::InvalidArgument("points must be [M, 2 dim + 1]");
  if (coef.element_count() != 2) return ffi::Error::InvalidArgument("coef must be (D, r0)");
  if (n1 < 0 || n2 < 0) return ffi::Error::InvalidArgument("exponents must be >= 0");
  const int64_t R = shape[0], K = shape[1], M = ps[0];
  const T* cf = coef.typed_data();
  const T* p = pts.typed_data();
  const int32_t* ix = idx.typed_data();
  T *out = acc->typed_data(), *om = rate->typed_data();
  if (dim == 1) lj<T, 1>(p, ix, R, K, M, cf[0], cf[1], n1, n2, out, om);
  if (dim == 2) lj<T, 2>(p, ix, R, K, M, cf[0], cf[1], n1, n2, out, om);
  if (dim == 3) lj<T, 3>(p, ix, R, K, M, cf[0], cf[1], n1, n2, out, om);
  return ffi::Error::Success();
}

template <ffi::DataType DT>
ffi::Error ExtrapolateImpl(ffi::Buffer<DT> pts, ffi::Buffer<ffi::S32> idx, ffi::Buffer<DT> g,
                           ffi::ResultBuffer<DT> sums, int64_t dim, int64_t kernel,
                           double sigma) {
  using T = ffi::NativeType<DT>;
  auto shape = idx.dimensions(), ps = pts.dimensions(), os = sums->dimensions();
  if (shape.size() != 2) return ffi::Error::InvalidArgument("idx must be [R, K]");
  if (ps.size() != 2 || dim < 1 || dim > 3 || ps[1] < dim + 4)
    return ffi::Error::InvalidArgument("points must be [M, dim + 4 + F]");
  const int64_t R = shape[0], K = shape[1], M = ps[0], F = ps[1] - dim - 4;
  if (os.size() != 2 || os[0] != M || os[1] != F + 2)
    return ffi::Error::InvalidArgument("sums must be [M, F + 2]");
  if (g.element_count() != dim) return ffi::Error::InvalidArgument("g must have dim entries");
  auto run = [&](auto ker, auto d) {
    extrapolate<T, decltype(ker)::value, decltype(d)::value>(
        pts.typed_data(), idx.typed_data(), R, K, M, F, T(sigma), g.typed_data(),
        sums->typed_data());
  };
  return dispatch(kernel, dim, run);
}

ffi::Error MirrorImpl(ffi::Buffer<ffi::S32> idx, ffi::ResultBuffer<ffi::S32> mirror,
                      ffi::ResultBuffer<ffi::S32> missing, int64_t points) {
  auto shape = idx.dimensions();
  if (shape.size() != 2 || shape[0] > points)
    return ffi::Error::InvalidArgument("idx must be [R <= points, K]");
  missing->typed_data()[0] = int32_t(
      mirror_slots(idx.typed_data(), shape[0], shape[1], points, mirror->typed_data()));
  return ffi::Error::Success();
}

}  // namespace

#define JSPH_DENSITY_HANDLER(NAME, DT)                                                     \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, DensityImpl<DT>,                                     \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("kernel")                               \
                                    .Attr<double>("sigma")                                 \
                                    .Attr<bool>("once"));

#define JSPH_MOMENTUM_HANDLER(NAME, DT)                                                    \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, MomentumImpl<DT>,                                    \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("kernel")                               \
                                    .Attr<double>("sigma")                                 \
                                    .Attr<bool>("viscous")                                 \
                                    .Attr<bool>("own")                                     \
                                    .Attr<bool>("once"));

JSPH_DENSITY_HANDLER(JsphDensityF32, ffi::F32)
JSPH_DENSITY_HANDLER(JsphDensityF64, ffi::F64)
JSPH_MOMENTUM_HANDLER(JsphMomentumF32, ffi::F32)
JSPH_MOMENTUM_HANDLER(JsphMomentumF64, ffi::F64)

#define JSPH_HEATING_HANDLER(NAME, DT)                                                     \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, HeatingImpl<DT>,                                     \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim"));

JSPH_HEATING_HANDLER(JsphHeatingF32, ffi::F32)
JSPH_HEATING_HANDLER(JsphHeatingF64, ffi::F64)

#define JSPH_GRID_HANDLER(NAME, DT)                                                        \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, GridImpl<DT>,                                        \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<ffi::S32>>()                          \
                                    .Ret<ffi::Buffer<ffi::S32>>()                          \
                                    .Attr<ffi::Span<const double>>("lo")                   \
                                    .Attr<ffi::Span<const double>>("hi")                   \
                                    .Attr<ffi::Span<const int64_t>>("shape")               \
                                    .Attr<double>("cell")                                  \
                                    .Attr<int64_t>("k")                                    \
                                    .Attr<double>("skin")                                  \
                                    .Attr<double>("reach"));

JSPH_GRID_HANDLER(JsphGridF32, ffi::F32)
JSPH_GRID_HANDLER(JsphGridF64, ffi::F64)

#define JSPH_DENSITY_OWN_HANDLER(NAME, DT)                                                 \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, DensityOwnImpl<DT>,                                  \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("kernel")                               \
                                    .Attr<double>("sigma"));

JSPH_DENSITY_OWN_HANDLER(JsphDensityOwnF32, ffi::F32)
JSPH_DENSITY_OWN_HANDLER(JsphDensityOwnF64, ffi::F64)

#define JSPH_MOMENTUM_GRADH_HANDLER(NAME, DT)                                              \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, MomentumGradHImpl<DT>,                               \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("kernel")                               \
                                    .Attr<double>("sigma")                                 \
                                    .Attr<bool>("viscous"));

JSPH_MOMENTUM_GRADH_HANDLER(JsphMomentumGradHF32, ffi::F32)
JSPH_MOMENTUM_GRADH_HANDLER(JsphMomentumGradHF64, ffi::F64)

#define JSPH_CONTINUITY_HANDLER(NAME, DT)                                                  \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, ContinuityImpl<DT>,                                  \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("kernel")                               \
                                    .Attr<double>("sigma")                                 \
                                    .Attr<bool>("diffuse"));

JSPH_CONTINUITY_HANDLER(JsphContinuityF32, ffi::F32)
JSPH_CONTINUITY_HANDLER(JsphContinuityF64, ffi::F64)

#define JSPH_LJ_HANDLER(NAME, DT)                                                          \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, LjImpl<DT>,                                          \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("n1")                                   \
                                    .Attr<int64_t>("n2"));

JSPH_LJ_HANDLER(JsphLjF32, ffi::F32)
JSPH_LJ_HANDLER(JsphLjF64, ffi::F64)

#define JSPH_EXTRAPOLATE_HANDLER(NAME, DT)                                                 \
  XLA_FFI_DEFINE_HANDLER_SYMBOL(NAME, ExtrapolateImpl<DT>,                                 \
                                ffi::Ffi::Bind()                                           \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Arg<ffi::Buffer<ffi::S32>>()                          \
                                    .Arg<ffi::Buffer<DT>>()                                \
                                    .Ret<ffi::Buffer<DT>>()                                \
                                    .Attr<int64_t>("dim")                                  \
                                    .Attr<int64_t>("kernel")                               \
                                    .Attr<double>("sigma"));

JSPH_EXTRAPOLATE_HANDLER(JsphExtrapolateF32, ffi::F32)
JSPH_EXTRAPOLATE_HANDLER(JsphExtrapolateF64, ffi::F64)

// mirror_slots, for each pair once (integers only: one handler)
XLA_FFI_DEFINE_HANDLER_SYMBOL(JsphMirror, MirrorImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Ret<ffi::Buffer<ffi::S32>>()
                                  .Ret<ffi::Buffer<ffi::S32>>()
                                  .Attr<int64_t>("points"));
