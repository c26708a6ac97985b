"""The exact vector math of ``generated/deltactl_lockstep.c``: glibc's arithmetic, 4 lanes a call.

``XMATH`` (C text, inside ``derive.lockstep_c.PRELUDE``) holds, under ``DELTACTL_XMATH``, sin,
cos (and both of one argument), tanh, exp, asin, atan2, fmax and fmin on 4-lane vectors with the
arithmetic of glibc's FMA variants (and its fmax and fmin: the first operand on a tie), the setter
of glibc's tables and the checks (``lockstep_xmath_check``, ``lockstep_xmath_check2``) that
:mod:`deltactl.simulation.exact_math` runs against the scalar libm before a build is used.
"""

__all__ = ["XMATH"]

XMATH = r"""/* DELTACTL_XMATH (AVX2 and FMA, B a multiple of 4): sin, cos, tanh, exp, asin, atan2
 * 4 lanes at a time, bit for bit glibc's __sin_fma, __cos_fma, tanh on __expm1_fma, __exp_fma,
 * __ieee754_asin_fma and __ieee754_atan2_fma (the variants its ifunc takes on such a CPU): the
 * arithmetic of s_sin.c for |x| < 105414350, of s_tanh.c / s_expm1.c, e_exp.c, e_asin.c for
 * |x| < 0.5 and e_atan2.c, their fused multiply-adds where that binary has them, written out;
 * each lane beyond (and inf, NaN) calls the scalar libm.  The tables (sin and cos of k/128
 * with their tails; atan's and asin's expansion points; exp's constants and 2^(k/128)) are the
 * system libm's own, set by lockstep_xmath_table before any call; the runtime checks
 * lockstep_xmath_check and lockstep_xmath_check2 against the scalar libm before it uses a
 * build. */
#ifndef DELTACTL_XMATH
#define DELTACTL_XMATH 0
#endif
#if DELTACTL_XMATH && ((DELTACTL_LANES % 4 != 0) || !defined(__AVX2__) || !defined(__FMA__))
#error "DELTACTL_XMATH needs AVX2, FMA and DELTACTL_LANES a multiple of 4"
#endif
#if DELTACTL_XMATH
#include <immintrin.h>
typedef long long x4l __attribute__((vector_size(32)));
static double xm_tab[440] __attribute__((aligned(32)));
#define XF(a, b, c) ((v4)_mm256_fmadd_pd((__m256d)(a), (__m256d)(b), (__m256d)(c)))  /* a b + c */
#define XFN(a, b, c) ((v4)_mm256_fnmadd_pd((__m256d)(a), (__m256d)(b), (__m256d)(c))) /* c - a b */
#define XFS(a, b, c) ((v4)_mm256_fmsub_pd((__m256d)(a), (__m256d)(b), (__m256d)(c)))  /* a b - c */
static inline v4 xb(double v) { return (v4){v, v, v, v}; }
static inline v4 xsel(x4l m, v4 a, v4 b) { return (v4)((m & (x4l)a) | (~m & (x4l)b)); }
static inline v4 xabs(v4 x) { return (v4)((x4l)x & 0x7fffffffffffffffLL); }
static inline v4 xsign(v4 m, v4 s) { return (v4)((x4l)xabs(m) | ((x4l)s & (x4l)xb(-0.0))); }
static inline x4l xm_hi(v4 x) { return ((x4l)x >> 32) & 0x7fffffff; }
typedef unsigned long long x4u __attribute__((vector_size(32)));
/* The lanes of mask M (rare: branch on all four at once) get the scalar libm's F(X). */
#define XM_SCALAR(M, R, F, X) do { x4l m_ = (M); \
    if (__builtin_expect(_mm256_movemask_pd((__m256d)m_) != 0, 0)) \
      for (int l = 0; l < 4; ++l) if (m_[l]) (R)[l] = F((X)[l]); } while (0)
#define XM_SCALAR2(M, R, F, Y, X) do { x4l m_ = (M); \
    if (__builtin_expect(_mm256_movemask_pd((__m256d)m_) != 0, 0)) \
      for (int l = 0; l < 4; ++l) if (m_[l]) (R)[l] = F((Y)[l], (X)[l]); } while (0)
static const double xm_big = 0x1.8p45, xm_hp0 = 0x1.921fb54442d18p0, xm_hp1 = 0x1.1a62633145c07p-54;
static const double xm_sn3 = -1.66666666666664880952546298448555E-01;
static const double xm_sn5 = 8.33333214285722277379541354343671E-03;
static const double xm_cs2 = 4.99999999999999999999950396842453E-01;
static const double xm_cs4 = -4.16666666666664434524222570944589E-02;
static const double xm_cs6 = 1.38888874007937613028114285595617E-03;
static const double xm_s1 = -0x1.5555555555555p-3, xm_s2 = 0x1.1111111110ECEp-7;
static const double xm_s3 = -0x1.A01A019DB08B8p-13, xm_s4 = 0x1.71DE27B9A7ED9p-19;
static const double xm_s5 = -0x1.ADDFFC2FCDF59p-26;
/* The table rows (sin k/128, its tail, cos k/128, its tail) of u = big + A, one per lane. */
static inline void xm_look(v4 u, v4 *sn, v4 *ssn, v4 *cs, v4 *ccs) {
  x4l k = ((x4l)u & 0xffffffff) << 2;
  __m256d r0 = _mm256_load_pd(xm_tab + k[0]), r1 = _mm256_load_pd(xm_tab + k[1]);
  __m256d r2 = _mm256_load_pd(xm_tab + k[2]), r3 = _mm256_load_pd(xm_tab + k[3]);
  __m256d t0 = _mm256_unpacklo_pd(r0, r1), t1 = _mm256_unpackhi_pd(r0, r1);
  __m256d t2 = _mm256_unpacklo_pd(r2, r3), t3 = _mm256_unpackhi_pd(r2, r3);
  *sn = (v4)_mm256_permute2f128_pd(t0, t2, 0x20);
  *cs = (v4)_mm256_permute2f128_pd(t0, t2, 0x31);
  *ssn = (v4)_mm256_permute2f128_pd(t1, t3, 0x20);
  *ccs = (v4)_mm256_permute2f128_pd(t1, t3, 0x31);
}
/* s_sin.c's TAYLOR_SIN: sin(a + da) for |a| < 0.126. */
static inline v4 xm_taylor(v4 a, v4 da) {
  v4 xx = a * a;
  v4 p = XF(XF(XF(XF(xb(xm_s5), xx, xb(xm_s4)), xx, xb(xm_s3)), xx, xb(xm_s2)), xx, xb(xm_s1));
  return a + XF(xx, XFS(p, a, xb(0.5) * da), da);
}
/* Both table forms at A = |a| < 0.855469: do_sin's (before its copysign) with the signed tail
 * ds, and do_cos's with the signed tail dc. */
static inline void xm_forms(v4 A, v4 ds, v4 dc, v4 *sinform, v4 *cosform) {
  v4 u = xb(xm_big) + A, y = A - (u - xb(xm_big)), yy = y * y, sn, ssn, cs, ccs;
  xm_look(u, &sn, &ssn, &cs, &ccs);
  v4 s = y + XF(y * yy, XF(yy, xb(xm_sn5), xb(xm_sn3)), ds);
  v4 c = XF(y, ds, yy * XF(yy, XF(yy, xb(xm_cs6), xb(xm_cs4)), xb(xm_cs2)));
  *sinform = sn + XF(s, cs, XFN(c, sn, XF(s, ccs, ssn)));
  v4 z = y + dc, zz = z * z;
  v4 s2 = XF(z * zz, XF(zz, xb(xm_sn5), xb(xm_sn3)), z);
  v4 c2 = zz * XF(zz, XF(zz, xb(xm_cs6), xb(xm_cs4)), xb(xm_cs2));
  *cosform = cs + XFN(s2, sn, XFN(c2, cs, XFN(s2, ssn, ccs)));
}
/* sin and cos (want: 1 sin, 2 cos, 3 both) as s_sin.c's __sin and __cos compute them.
 *   sin: x below 2^-26; do_sin(x, 0) below 0.855469; copysign(do_cos(pi/2 - |x|, pi/2's tail),
 *        x) below 2.426265; do_sin or do_cos of reduce_sincos's a + da (x = n pi/2 + a + da,
 *        pi/2 in four parts) by the quadrant n below 105414350;
 *   cos: 1 below 2^-27; do_cos(x, 0); do_sin of pi/2 - |x| as a + da; the quadrant n + 1.
 * do_sin and do_cos of one argument read one table row, so one table form (xm_forms) serves
 * sin and cos together except between 0.855469 and 2.426265, where cos takes a second.
 * Beyond 105414350, inf and NaN: the scalar libm. */
static const double xm_hpinv = 0x1.45f306dc9c883p-1, xm_toint = 0x1.8p52;
static const double xm_mp1 = 0x1.921fb58p0, xm_mp2 = -0x1.dde973cp-27;
static const double xm_pp3 = -0x1.cb3b398p-55, xm_pp4 = -0x1.d747f23e32ed7p-83;
static inline __attribute__((always_inline)) void xm_trig(v4 x0, v4 *sp, v4 *cp, int want) {
  x4l k0 = xm_hi(x0), huge = k0 >= 0x419921fb;
  v4 x = xsel(huge, xb(0.5), x0), ax = xabs(x);
  x4l near = k0 < 0x3feb6000, mid = ~near & (k0 < 0x400368fd), far = ~near & ~mid & ~huge;
  v4 a = xb(0.5), da = xb(0.0);
  x4l n = (x4l){0, 0, 0, 0};
  if (_mm256_movemask_pd((__m256d)far)) { /* reduce_sincos */
    v4 xr = xsel(far, x, xb(3.0));
    v4 t = XF(xr, xb(xm_hpinv), xb(xm_toint)), xn = t - xb(xm_toint);
    v4 y = XFN(xn, xb(xm_mp2), XFN(xn, xb(xm_mp1), xr));
    v4 t2 = XFN(xn, xb(xm_pp3), y), db = XFN(xn, xb(xm_pp3), y - t2);
    a = XFN(xn, xb(xm_pp4), t2);
    da = db + XFN(xn, xb(xm_pp4), t2 - a);
    n = (x4l)t & 3;
  }
  v4 tm = xb(xm_hp0) - ax, sf, cf;
  v4 arg = xsel(far, a, x), A = xsel(near, ax, xsel(mid, xabs(tm), xabs(a)));
  v4 ds = xsel(far, xsel(a <= 0, -da, da), xsel(x <= 0, xb(-0.0), xb(0.0)));
  v4 dc = xsel(far, xsel(a < 0, -da, da),
               xsel(mid, xsel(tm < 0, xb(-xm_hp1), xb(xm_hp1)), xsel(x < 0, xb(-0.0), xb(0.0))));
  xm_forms(A, ds, dc, &sf, &cf);
  v4 sv = xsel(A < 0.126, xm_taylor(arg, xsel(far, da, xb(0.0))), xsign(sf, arg)); /* do_sin */
  x4l odd = (n & 1) != 0, neg = (n & 2) != 0, cneg = ((n + 1) & 2) != 0;
  if (want & 1) {
    v4 r = xsel(far, xsel(odd, cf, sv), xsel(mid, xsign(cf, x), sv));
    r = xsel(far & neg, -r, r);
    r = xsel(k0 < 0x3e500000, x, r);
    XM_SCALAR(huge, r, sin, x0);
    *sp = r;
  }
  if (want & 2) {
    v4 r = xsel(far, xsel(odd, sv, cf), cf);
    r = xsel(far & cneg, -r, r);
    if (_mm256_movemask_pd((__m256d)mid)) { /* do_sin(pi/2 - |x| as a + da) */
      v4 tmm = xsel(mid, tm, xb(0.5)), am = tmm + xb(xm_hp1), sf2, cf2;
      v4 dam = (tmm - am) + xb(xm_hp1);
      xm_forms(xabs(am), xsel(am <= 0, -dam, dam), xb(0.0), &sf2, &cf2);
      r = xsel(mid, xsel(xabs(am) < 0.126, xm_taylor(am, dam), xsign(sf2, am)), r);
    }
    r = xsel(k0 < 0x3e400000, xb(1.0), r);
    XM_SCALAR(huge, r, cos, x0);
    *cp = r;
  }
}
static inline v4 xm_sin(v4 x) { v4 s; xm_trig(x, &s, 0, 1); return s; }
static inline v4 xm_cos(v4 x) { v4 c; xm_trig(x, 0, &c, 2); return c; }
/* expm1(a) for the arguments tanh gives it (2^-54 <= |a| < 2, and 2 <= a < 44): the arithmetic
 * of glibc's __expm1_fma (fdlibm's s_expm1.c, its fused multiply-adds where that binary has them):
 * k = 0 for |a| <= 0.5 ln2, k = +-1 below 1.5 ln2, else k = trunc(a / ln2 +- 1/2); a = k ln2 + r
 * (hi - lo, and the correction c); the rational form in r; 2^k scaled back by the exponent. */
static const double xm_ln2hi = 0x1.62e42feep-1, xm_ln2lo = 0x1.a39ef35793c76p-33;
static const double xm_invln2 = 0x1.71547652b82fep0;
static const double xm_q1 = -3.33333333333331316428e-02, xm_q2 = 1.58730158725481460165e-03;
static const double xm_q3 = -7.93650757867487942473e-05, xm_q4 = 4.00821782732936239552e-06;
static const double xm_q5 = -2.01099218183624371326e-07;
static inline v4 xm_expm1(v4 a) {
  x4l hx = xm_hi(a), neg = (x4l)a < 0;
  x4l near = hx <= 0x3fd62e42, one_k = ~near & (hx <= 0x3ff0a2b1);
  v4 kd = (v4)_mm256_round_pd((__m256d)(a * xb(xm_invln2) + xsel(neg, xb(-0.5), xb(0.5))),
                              _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC);
  kd = xsel(one_k, xsel(neg, xb(-1.0), xb(1.0)), xsel(near, xb(0.0), kd));
  v4 hi = xsel(one_k, xsel(neg, a + xb(xm_ln2hi), a - xb(xm_ln2hi)), XFN(kd, xb(xm_ln2hi), a));
  v4 lo = xsel(one_k, xsel(neg, xb(-xm_ln2lo), xb(xm_ln2lo)), kd * xb(xm_ln2lo));
  v4 x = hi - lo, c = (hi - x) - lo;
  x = xsel(near, a, x);
  v4 hfx = x * xb(0.5), hxs = x * hfx;
  v4 R2 = XF(hxs, xb(xm_q3), xb(xm_q2)), R3 = XF(hxs, xb(xm_q5), xb(xm_q4));
  v4 h2 = hxs * hxs, R1 = XF(hxs, xb(xm_q1), xb(1.0)), h4 = h2 * h2;
  v4 r1 = XF(h4, R3, XF(h2, R2, R1)), t = XFN(r1, hfx, xb(3.0));
  v4 e = ((r1 - t) / XFN(x, t, xb(6.0))) * hxs;
  v4 r0 = x - XFS(e, x, hxs);                  /* k = 0 */
  v4 e1 = XFS(e - c, x, c) - hxs;
  v4 rm1 = XF(xb(0.5), x - e1, xb(-0.5));      /* k = -1 */
  v4 rp1 = xsel(x < -0.25, (e1 - (x + xb(0.5))) * xb(-2.0), XF(x - e1, xb(2.0), xb(1.0)));
  x4l k = (x4l)_mm256_cvtepi32_epi64(_mm256_cvttpd_epi32((__m256d)kd));
  x4l kexp = (x4l)((x4u)k << 52);              /* k added to a double's exponent */
  v4 y_far = (v4)((x4l)(xb(1.0) - (e1 - x)) + kexp) - xb(1.0);
  v4 t_lo = (v4)((x4l)((x4u)(0x3ff00000 - (0x200000 >> (x4u)(k & 31))) << 32)); /* 1 - 2^-k */
  v4 y_lo = (v4)((x4l)(t_lo - (e1 - x)) + kexp);
  v4 t_hi = (v4)((x4l)((x4u)(0x3ff - k) << 52));                                 /* 2^-k */
  v4 y_hi = (v4)((x4l)((x - (e1 + t_hi)) + xb(1.0)) + kexp);
  v4 r = xsel((k <= -2) | (k > 56), y_far, xsel(k < 20, y_lo, y_hi));
  r = xsel(k == 1, rp1, r);
  r = xsel(k == -1, rm1, r);
  return xsel(k == 0, r0, r);
}
/* tanh: glibc's (fdlibm's s_tanh.c, no fused operations) on the expm1 above: 1 - 2 / (t + 2),
 * t = expm1(2|x|), for |x| >= 1; -t / (t + 2), t = expm1(-2|x|), below; 1 from 22; the sign of
 * x.  0, |x| < 2^-55, inf and NaN: the scalar libm. */
static inline v4 xm_tanh(v4 x) {
  x4l ix = xm_hi(x), big = ix >= 0x3ff00000, one = (ix >= 0x40360000) & (ix < 0x7ff00000);
  if (_mm256_movemask_pd((__m256d)one) == 15) return xsign(xb(1.0), x); /* |x| >= 22: +-1 */
  v4 ax = xabs(x), t = xm_expm1(xsel(big, ax + ax, ax * xb(-2.0)));
  v4 z = xsel(big, xb(1.0) - xb(2.0) / (t + xb(2.0)), (v4)((x4l)t ^ (x4l)xb(-0.0)) / (t + xb(2.0)));
  z = xsel(ix >= 0x40360000, xb(1.0), z);
  z = (v4)((x4l)z ^ ((x4l)x & (x4l)xb(-0.0)));
  XM_SCALAR((ix < 0x3c800000) | (ix >= 0x7ff00000), z, tanh, x);
  return z;
}
/* exp: the arithmetic of glibc's __exp_fma (e_exp.c, the table-driven exp of 2.28 on),
 * its fused multiply-adds where that binary has them: x = k ln2 / 128 + r (k = round(x 128 /
 * ln2) by the shift), 2^(k/128) from the table's entry k mod 128 with its tail, a degree-5
 * polynomial in r.  Its data (the constants and the 128 entries, 270 doubles) is the system
 * libm's own, set by lockstep_xmath_table.  |x| below 2^-54 or from 512, inf, NaN: the scalar
 * libm. */
static double xm_expd[14 + 256] __attribute__((aligned(32)));
static inline v4 xm_exp(v4 x) {
  x4l top = ((x4l)x >> 52) & 0x7ff, odd = (top < 0x3c9) | (top > 0x407);
  const double *E = xm_expd, *T = xm_expd + 14;
  v4 xs = xsel(odd, xb(1.0), x), kd = XF(xs, xb(E[0]), xb(E[7]));
  x4l ki = (x4l)kd, idx = (ki & 0x7f) * 2;
  kd = kd - xb(E[7]);
  v4 r = XF(kd, xb(E[2]), XF(kd, xb(E[1]), xs));
  v4 tail = {T[idx[0]], T[idx[1]], T[idx[2]], T[idx[3]]};
  v4 hi = {T[idx[0] + 1], T[idx[1] + 1], T[idx[2] + 1], T[idx[3] + 1]};
  v4 scale = (v4)((x4l)hi + (x4l)((x4u)ki << 45)), r2 = r * r;
  v4 tmp = XF(r2 * r2, XF(r, xb(E[6]), xb(E[5])), XF(XF(r, xb(E[4]), xb(E[3])), r2, r + tail));
  v4 z = XF(scale, tmp, scale);
  XM_SCALAR(odd, z, exp, x);
  return z;
}
/* asin: the arithmetic of glibc's __ieee754_asin_fma (e_asin.c, IBM's, without its former slow
 * paths), its fused multiply-adds where that binary has them: x below 2^-26; an odd polynomial
 * below 0.125; below 0.5 the expansion about the nearest of its points x0 (rows of 11: x0, the
 * Taylor coefficients, asin x0; 32 rows below 0.25, 64 above), the system libm's own, set by
 * lockstep_xmath_table.  From 0.5, inf and NaN: the scalar libm. */
static double xm_asn[96 * 11] __attribute__((aligned(32)));
static const double xs_f1 = 0x1.55555555554f9p-3, xs_f2 = 0x1.333333336127dp-4;
static const double xs_f3 = 0x1.6db6dae42c0e4p-5, xs_f4 = 0x1.f1c7e04f4ad99p-6;
static const double xs_f5 = 0x1.6e442c822d419p-6, xs_f6 = 0x1.292d80f453c72p-6;
static inline v4 xs_column(x4l n, int col) {
  return (v4){xm_asn[n[0] + col], xm_asn[n[1] + col], xm_asn[n[2] + col], xm_asn[n[3] + col]};
}
static inline v4 xm_asin(v4 x) {
  x4l m = (x4l)x >> 32, k = m & 0x7fffffff, odd = k >= 0x3fe00000, small = k < 0x3fc00000;
  v4 x2 = x * x;
  v4 H = XF(XF(XF(XF(XF(xb(xs_f6), x2, xb(xs_f5)), x2, xb(xs_f4)), x2, xb(xs_f3)), x2, xb(xs_f2)),
            x2, xb(xs_f1));
  v4 r = XF(H, x * x2, x);
  x4l lo = k < 0x3fd00000;
  x4l n = (lo & (11 * ((k >> 15) & 0x1f))) | (~lo & (11 * ((k >> 14) & 0x3f) + 352));
  n &= ~(small | odd);
  v4 ax = xabs(x), xx = ax - xs_column(n, 0);
  v4 h = XF(xx, XF(xx, XF(xx, XF(xx, xs_column(n, 6), xs_column(n, 5)), xs_column(n, 4)),
                   xs_column(n, 3)), xs_column(n, 2));
  v4 t = XF(xx, xs_column(n, 1), XF(xx * xx, h, xs_column(n, 7))) + xs_column(n, 8);
  t = xsel(m > 0, t, -t);
  r = xsel(k < 0x3e500000, x, xsel(small, r, t));
  XM_SCALAR(odd, r, asin, x);
  return r;
}
/* atan2(y, x): the arithmetic of glibc's __ieee754_atan2_fma (e_atan2.c, IBM's, without its
 * former slow paths), its fused multiply-adds where that binary has them.  u = min/max of |x|,
 * |y| with its tail du; below 1/16 an odd polynomial in u; else row i = round(256 u) - 16 of its
 * table (x0, atan x0 and the Taylor coefficients about x0: 241 rows of 7, the system libm's own,
 * set by lockstep_xmath_table), then pi/2 or pi about it by the quadrant.  Zeros, infinities,
 * NaN and extreme exponents (|y/x| beyond 2^+-57, |x| or |y| beyond 2^+-500): the scalar libm. */
static double xm_cij[241 * 7] __attribute__((aligned(32)));
static const double xa_d3 = -0x1.5555555555555p-2, xa_d5 = 0x1.99999999997fdp-3;
static const double xa_d7 = -0x1.24924923f7603p-3, xa_d9 = 0x1.c71c6e5129a3bp-4;
static const double xa_d11 = -0x1.7458022b13c25p-4, xa_d13 = 0x1.375f08b31cbcep-4;
static const double xa_opi = 0x1.921fb54442d18p1, xa_opi1 = 0x1.1a62633145c07p-53;
static const double xa_hpi = 0x1.921fb54442d18p0, xa_hpi1 = 0x1.1a62633145c07p-54;
static inline v4 xa_column(x4l i, int col) {
  return (v4){xm_cij[i[0] * 7 + col], xm_cij[i[1] * 7 + col], xm_cij[i[2] * 7 + col],
              xm_cij[i[3] * 7 + col]};
}
static inline v4 xm_atan2(v4 y, v4 x) {
  x4l ex = ((x4l)x >> 32) & 0x7ff00000, ey = ((x4l)y >> 32) & 0x7ff00000, de = ey - ex;
  v4 ax = xabs(x), ay = xabs(y);
  x4l odd = (ex == 0x7ff00000) | (ey == 0x7ff00000) | (ax == 0) | (ay == 0) | (de >= 59768832) |
            (de <= -59768832) | (ax < 0x1p-500) | (ay < 0x1p-500) | (ax > 0x1p500) | (ay > 0x1p500);
  x4l lt = ay < ax, pos = x > 0, gt = ax < ay;
  x4l first = pos & lt, fourth = ~pos & ~gt, minus = pos | ~gt; /* (i); (iv) about pi; (ii), (iv) */
  v4 num = xsel(lt, ay, ax), den = xsel(odd, xb(1.0), xsel(lt, ax, ay));
  v4 u = num / den, v = den * u, vv = XFS(den, u, v), du = ((num - v) - vv) / den;
  v4 w = u * u, uw = u * w;
  v4 P = XF(w, XF(w, XF(w, XF(w, XF(w, xb(xa_d13), xb(xa_d11)), xb(xa_d9)), xb(xa_d7)), xb(xa_d5)),
            xb(xa_d3));
  v4 base = xsel(fourth, xb(xa_opi), xb(xa_hpi)), base1 = xsel(fourth, xb(xa_opi1), xb(xa_hpi1));
  v4 t2m = base - u, corm = (base - t2m) - u, t2p = base + u, corp = (base - t2p) + u;
  v4 small = xsel(first, u + XF(uw, P, du),
                  xsel(minus, t2m + XFN(uw, P, (base1 + corm) - du),
                       t2p + XF(uw, P, (base1 + corp) + du)));
  x4l near = (u < 0.0625) | odd;
  v4 fi = (xb(0x1p52) + xb(256.0) * u) - xb(0x1p52);
  x4l i = (x4l)xsel(near, xb(16.0), fi);
  i = (x4l)_mm256_cvtepi32_epi64(_mm256_cvttpd_epi32((__m256d)(v4)i)) - 16;
  v4 c0 = xa_column(i, 0), c1 = xa_column(i, 1), c2 = xa_column(i, 2), c3 = xa_column(i, 3);
  v4 c4 = xa_column(i, 4), c5 = xa_column(i, 5), c6 = xa_column(i, 6);
  v4 t3 = u - c0, vi = t3 + du, dvi = (t3 - vi) + du;
  v4 zz = XF(vi, c2, XF(dvi, c2, (vi * vi) * XF(vi, XF(vi, XF(vi, c6, c5), c4), c3)));
  v4 vt = (u - c0) + du, Q = XF(vt, XF(vt, XF(vt, XF(vt, c6, c5), c4), c3), c2);
  v4 table = xsel(first, c1 + zz,
                  xsel(minus, (base - c1) + XFN(vt, Q, base1), (base + c1) + XF(vt, Q, base1)));
  v4 z = xsign(xsel(u < 0.0625, small, table), y);
  XM_SCALAR2(odd, z, atan2, y, x);
  return z;
}
#define DL_XM(NAME) \
  for (int l = 0; l < B; l += 4) { v4 a; memcpy(&a, (double *)&x + l, 32); a = xm_##NAME(a); \
    memcpy((double *)&x + l, &a, 32); }
#define DL_XM2(NAME) \
  for (int l = 0; l < B; l += 4) { v4 a, b; memcpy(&a, (double *)&x + l, 32); \
    memcpy(&b, (double *)&y + l, 32); a = xm_##NAME(a, b); memcpy((double *)&x + l, &a, 32); }
/* glibc's fmax and fmin: the first operand where the second is NaN, else the larger (smaller),
 * the first on a tie (zeros of either sign). */
static inline v4 xm_fmax(v4 x, v4 y) { return xsel((x4l)(y != y), x, xsel((x4l)(x >= y), x, y)); }
static inline v4 xm_fmin(v4 x, v4 y) { return xsel((x4l)(y != y), x, xsel((x4l)(x <= y), x, y)); }
/* The system libm's tables, before any call: sin and cos (440 doubles), atan (241 x 7), exp
 * (270), asin (96 x 11). */
void lockstep_xmath_table(const double *tab, const double *atan_tab, const double *exp_data,
                          const double *asin_tab) {
  memcpy(xm_tab, tab, sizeof xm_tab);
  memcpy(xm_cij, atan_tab, sizeof xm_cij);
  memcpy(xm_expd, exp_data, sizeof xm_expd);
  memcpy(xm_asn, asin_tab, sizeof xm_asn);
}
/* How many of x[0..n) (n a multiple of 4) give a sin, cos, tanh, exp or asin other than libm's. */
long lockstep_xmath_check(long n, const double *x) {
  long bad = 0;
  for (long i = 0; i + 4 <= n; i += 4) {
    v4 a, s, c, t, e, as, s2, c2;
    memcpy(&a, x + i, 32);
    s = xm_sin(a);
    c = xm_cos(a);
    t = xm_tanh(a);
    e = xm_exp(a);
    as = xm_asin(a);
    xm_trig(a, &s2, &c2, 3);
    for (int l = 0; l < 4; ++l) {
      double ws = sin(x[i + l]), wc = cos(x[i + l]), wt = tanh(x[i + l]), we = exp(x[i + l]);
      double wa = asin(x[i + l]);
      bad += memcmp(&ws, &s[l], 8) != 0 || memcmp(&wc, &c[l], 8) != 0 || memcmp(&wt, &t[l], 8) != 0
             || memcmp(&ws, &s2[l], 8) != 0 || memcmp(&wc, &c2[l], 8) != 0
             || memcmp(&we, &e[l], 8) != 0 || memcmp(&wa, &as[l], 8) != 0;
    }
  }
  return bad;
}
/* How many pairs (y, x)[0..n) (n a multiple of 4) give an atan2, fmax or fmin other than the
 * scalar libm's. */
long lockstep_xmath_check2(long n, const double *y, const double *x) {
  long bad = 0;
  for (long i = 0; i + 4 <= n; i += 4) {
    v4 a, b, r, mx, mn;
    memcpy(&a, y + i, 32);
    memcpy(&b, x + i, 32);
    r = xm_atan2(a, b);
    mx = xm_fmax(a, b);
    mn = xm_fmin(a, b);
    for (int l = 0; l < 4; ++l) {
      double w = atan2(y[i + l], x[i + l]);
      double wx = fmax(y[i + l], x[i + l]), wn = fmin(y[i + l], x[i + l]);
      bad += memcmp(&w, &r[l], 8) != 0 || memcmp(&wx, &mx[l], 8) != 0
             || memcmp(&wn, &mn[l], 8) != 0;
    }
  }
  return bad;
}
#else
#define DL_XM(NAME)
#define DL_XM2(NAME)
#endif
"""
