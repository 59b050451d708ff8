/*
 * The q7 search of the Panda closed-form IK in C: the eight branches at fixed q7 and their
 * feasibility margin (planner/ik/panda/closed_form.py, intervals.margin), the scan of q7
 * with its reach events, subdivision, hidden-window search and refined interval ends
 * (intervals.scan), the nearest solution to a reference (PandaIK._nearest), the singular
 * shoulder split (closed_form.shoulder_sum, split_shoulder) and the answer check by forward
 * kinematics (the product of the arm's joint placements, PandaIK._passes). The Python code
 * documents the mathematics and is the reference and the fallback; the tests hold the two
 * together. Loaded by planner/ik/panda/native.py through ctypes.
 *
 * prm (double array, layout PRM_* below): the lengths, K, R4, φ4, limits, tolerances, the
 * search constants (PRM_XTOL: the q7 tolerance of the 1-D minimizations), joint 1's placement (base), the tip frame Rz(φ) Tz(d_t), the seven
 * joint placements and the tip placement (3 × 4 row-major each) and the check tolerances.
 * Poses T are 4 × 4 row-major, validated by the caller unless said otherwise.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PRM_LO 8
#define PRM_HI 15
#define PRM_RTOL 22
#define PRM_LTOL 23
#define PRM_WEPS 24
#define PRM_SKIP 25
#define PRM_SMOOTH 26
#define PRM_SUBDIV 27
#define PRM_ROUNDS 28
#define PRM_END_TOL 29
#define PRM_XTOL 30
#define PRM_BASE 31
#define PRM_TIP_ANGLE 43
#define PRM_TIP_OFFSET 44
#define PRM_PLACE 45
#define PRM_TIP 129
#define PRM_FK_TOL 141
#define PRM_GAIN_P 142
#define PRM_GAIN_R 143
#define PRM_SPLIT 144
#define PRM_CPHI4 145
#define PRM_SPHI4 146
#define PRM_CONT 147
#define PRM_NEAR_POLE 148
#define PRM_POLE_STEP 149
#define PRM_POLE_ITERS 150
#define PRM_POLE_FAR 151
#define PRM_POLE_MIN 152
#define PRM_ECONT 153
#define PRM_ELBOW 154
#define PRM_FREE_GRID 155
#define PRM_FREE_ITERS 156
#define PRM_NEAR_ELBOW 157
#define PRM_SNAP 158
#define PRM_RATE 159
#define PRM_DISTINCT 160
#define PRM_INEXACT 161
#define PRM_BAND 162
#define PRM_PLANE_TOL 163
#define PRM_SIZE 164

static const double TWO_PI = 6.283185307179586;
static const double PI = 3.141592653589793;

static inline double dmin(double a, double b) { return a < b ? a : b; }
static inline double dmax(double a, double b) { return a > b ? a : b; }
static inline double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }
/* a difference of two angles within one turn, x ∈ (−2π, 2π), as a turn in (−π, π] */
static inline double wrap_turn(double x) { return x > PI ? x - TWO_PI : x <= -PI ? x + TWO_PI : x; }

/* the pose in the shoulder frame: the joint-7 frame columns x7, y7, z7 and origin P7 */
typedef struct {
    double x7[3], y7[3], z7[3], P7[3];
} Pose;

/* closed_form.flange */
static void flange(const double *prm, const double *T, Pose *P) {
    const double *B = prm + PRM_BASE;
    double R[3][3], t[3], d[3];
    for (int i = 0; i < 3; i++) d[i] = T[4 * i + 3] - B[4 * i + 3];
    for (int i = 0; i < 3; i++) {
        t[i] = d[0] * B[i] + d[1] * B[4 + i] + d[2] * B[8 + i];
        for (int j = 0; j < 3; j++) R[i][j] = B[i] * T[j] + B[4 + i] * T[4 + j] + B[8 + i] * T[8 + j];
    }
    double c = cos(prm[PRM_TIP_ANGLE]), s = sin(prm[PRM_TIP_ANGLE]), dt = prm[PRM_TIP_OFFSET];
    for (int i = 0; i < 3; i++) {
        P->x7[i] = R[i][0] * c - R[i][1] * s;
        P->y7[i] = R[i][0] * s + R[i][1] * c;
        P->z7[i] = R[i][2];
    }
    for (int i = 0; i < 3; i++) P->P7[i] = t[i] - dt * P->z7[i];
}

/* atan2(y, x) [rad] in [−π, π], within 2 ulp of the exact value (the tests hold it to libm's
 * over a dense sample): one division, then the reduction and polynomial of fdlibm's atan
 * (s_atan.c, Sun Microsystems: error below 1 ulp) on t = |y|/|x| written as a ratio of
 * |y| and |x| (t < 7/16: t; < 11/16: (2t − 1)/(2 + t), atan(1/2) + that; < 19/16: (t − 1)/(t + 1),
 * π/4 + that; < 39/16: (t − 3/2)/(1 + 3t/2), atan(3/2) + that; else −1/t, π/2 + that; each
 * difference 2|y| − |x|, |y| − |x|, |y| − 3|x|/2 exact by Sterbenz's lemma on its range), then
 * the quadrant: π − a for x < 0, the sign of y. |x| and |y| both tiny (huge) are scaled by 2^600
 * (2^−600) first, exactly. Zeros and non-finite arguments go to libm's
 * atan2 (its signed-zero and infinity cases). Fewer than half of libm's instructions (its atan2
 * is correctly rounded, with a multi-precision fallback): benchmarks/ik_panda.md. */
static inline __attribute__((always_inline)) double fast_atan2(double y, double x) {
    static const double hi[4] = {4.63647609000806093515e-01, 7.85398163397448278999e-01,
                                 9.82793723247329054082e-01, 1.57079632679489655800e+00};
    static const double lo[4] = {2.26987774529616870924e-17, 3.06161699786838301793e-17,
                                 1.39033110312309984516e-17, 6.12323399573676603587e-17};
    static const double aT[11] = {3.33333333333329318027e-01,  -1.99999999998764832476e-01,
                                  1.42857142725034663711e-01,  -1.11111104054623557880e-01,
                                  9.09088713343650656196e-02,  -7.69187620504482999495e-02,
                                  6.66107313738753120669e-02,  -5.83357013379057348645e-02,
                                  4.97687799461593236017e-02,  -3.65315727442169155270e-02,
                                  1.62858201153657823623e-02};
    static const double PI_LO = 1.2246467991473531772e-16; /* π − PI */
    double ax = fabs(x), ay = fabs(y);
    if (!(ax < INFINITY && ay < INFINITY) || !(ax > 0.0 || ay > 0.0)) return atan2(y, x);
    if (ax < 0x1p-900 && ay < 0x1p-900) ax *= 0x1p600, ay *= 0x1p600; /* exact: no subnormal products */
    if (ax > 0x1p1000 || ay > 0x1p1000) ax *= 0x1p-600, ay *= 0x1p-600; /* no overflow in the ratio's terms */
    int id;
    double u;
    if (ay < 0.4375 * ax) id = -1, u = ay / ax;
    else if (ay < 0.6875 * ax) id = 0, u = (2.0 * ay - ax) / (2.0 * ax + ay);
    else if (ay < 1.1875 * ax) id = 1, u = (ay - ax) / (ay + ax);
    else if (ay < 2.4375 * ax) id = 2, u = (ay - 1.5 * ax) / (ax + 1.5 * ay);
    else id = 3, u = -ax / ay;
    double z = u * u, w = z * z;
    double s1 = z * (aT[0] + w * (aT[2] + w * (aT[4] + w * (aT[6] + w * (aT[8] + w * aT[10])))));
    double s2 = w * (aT[1] + w * (aT[3] + w * (aT[5] + w * (aT[7] + w * aT[9]))));
    double a = id < 0 ? u - u * (s1 + s2) : hi[id] - ((u * (s1 + s2) - lo[id]) - u);
    if (signbit(x)) a = PI - (a - PI_LO);
    return copysign(a, y);
}

/* x moved by whole turns into [lo − eps, lo − eps + 2π). Within one turn of it (every angle of
 * the closed form) one exact step: r − 2π for r ∈ [2π, 4π) (Sterbenz), r + 2π for r ∈ (−2π, 0),
 * as fmod(r, 2π) (exact) and the + 2π after it give */
static inline double wrap(double x, double lo, double eps) {
    double base = lo - eps, r = x - base;
    if (r < 0.0) {
        r = r > -TWO_PI ? r : fmod(r, TWO_PI);
        if (r < 0.0) r += TWO_PI;
    } else if (r >= TWO_PI) {
        r = r < 2.0 * TWO_PI ? r - TWO_PI : fmod(r, TWO_PI);
    }
    return base + r;
}

static void cross(const double *a, const double *b, double *c) {
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static inline double dot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static double snap(double x, double tol) {
    if (x >= 1.0 - tol) return 1.0;
    if (x <= -1.0 + tol) return -1.0;
    return x;
}

/* intervals._joint_margins: joint j's signed distance to its range [rad] (+ limit_tol),
 * > 0 inside; for an angle x wrapped into its range's turn (j ≠ 1) the distance around the
 * circle to the nearer limit, continuous across the wrap; for q2, in [−π, π], the
 * distance along the line */
static inline double jmargin(const double *prm, int j, double x) {
    double lo = prm[PRM_LO + j], hi = prm[PRM_HI + j], m;
    if (x <= hi || j == 1) m = dmin(x - lo, hi - x);
    else m = -dmin(x - hi, lo + TWO_PI - x);
    return m + prm[PRM_LTOL];
}

/* closed_form.centre_split: q1 + q3 ≡ total split at the centre of the widest range of q1
 * that keeps both in limits (of k = −2…2; the least negative when none is feasible) */
static void centre_split(const double *prm, double total, double *q1, double *q3) {
    double lo1 = prm[PRM_LO], hi1 = prm[PRM_HI], lo3 = prm[PRM_LO + 2], hi3 = prm[PRM_HI + 2], best = -INFINITY;
    for (int k = -2; k <= 2; k++) {
        double t = total + TWO_PI * k, a = dmax(lo1, t - hi3), b = dmin(hi1, t - lo3);
        if (b - a > best) {
            best = b - a;
            *q1 = 0.5 * (a + b);
            *q3 = t - *q1;
        }
    }
}

/* The elbow of branch pair ie at a q7 (steps 2–4 of closed_form.py): the frame, q4 and the
 * quantities the arm plane needs; g = (w4x |h|, w4y Ŵ·z6), which vanishes on the elbow's
 * continuum (joint 5's axis through the shoulder and z6 ⟂ Ŵ: every arm plane holds) */
typedef struct {
    double t, x6[3], z6[3], Wh[3], e1[3], e2[3], q4, c4, s4, px, pz, ipn, w4x, w4y, hn, wz, g[2];
    int live; /* in reach and q4 within −skip of its limits */
} Elbow;

static void elbow_at(const double *prm, const Pose *P, double t, int ie, Elbow *E) {
    const double d3 = prm[0], a4 = prm[1], a5 = prm[2], d5 = prm[3], a7 = prm[4], K = prm[5], R4 = prm[6];
    const double rtol = prm[PRM_RTOL], skip = -prm[PRM_SKIP];
    double c7 = cos(t), s7 = sin(t), W[3];
    E->t = t;
    for (int i = 0; i < 3; i++) {
        E->x6[i] = c7 * P->x7[i] - s7 * P->y7[i];
        W[i] = P->P7[i] - a7 * E->x6[i];
        E->z6[i] = s7 * P->x7[i] + c7 * P->y7[i];
    }
    double r2 = dot(W, W), x = (r2 - K) / (2.0 * R4);
    double xs = snap(x, prm[PRM_SNAP]), acx = acos(xs), sx = sqrt(1.0 - xs * xs);
    E->q4 = wrap(prm[7] + (ie == 0 ? acx : -acx), prm[PRM_LO + 3], prm[PRM_WEPS]);
    E->live = 1.0 - fabs(x) + rtol >= skip && jmargin(prm, 3, E->q4) >= skip;
    double sxe = ie == 0 ? sx : -sx, cf = prm[PRM_CPHI4], sf = prm[PRM_SPHI4];
    E->c4 = cf * xs - sf * sxe;
    E->s4 = sf * xs + cf * sxe;
    E->px = a4 + a5 * E->c4 - d5 * E->s4;
    E->pz = d3 + a5 * E->s4 + d5 * E->c4;
    E->ipn = 1.0 / sqrt(E->px * E->px + E->pz * E->pz);
    E->w4x = E->px * E->c4 + E->pz * E->s4;
    E->w4y = -E->px * E->s4 + E->pz * E->c4;
    double iwn = 1.0 / sqrt(r2), h[3];
    for (int i = 0; i < 3; i++) E->Wh[i] = W[i] * iwn;
    cross(E->z6, E->Wh, h);
    E->hn = sqrt(dot(h, h));
    for (int i = 0; i < 3; i++) E->e1[i] = h[i] / E->hn;
    cross(E->Wh, E->e1, E->e2);
    E->wz = dot(E->Wh, E->z6);
    E->g[0] = E->w4x * E->hn;
    E->g[1] = E->w4y * E->wz;
}

/* steps 4–6 for the arm plane cos ψ e1 + sin ψ e2 of elbow E: the rows (2 × 7, wrapped) of
 * the shoulder flips s = ±1 (closed_form._plane_rows) */
static void plane_rows(const double *prm, const Pose *P, const Elbow *E, double psi, double *rows) {
    const double *lo = prm + PRM_LO, weps = prm[PRM_WEPS];
    double cp = cos(psi), sp = sin(psi), m[3], n_[3], col0[3], col2[3], x4[3], y4[3], z4[3];
    for (int i = 0; i < 3; i++) m[i] = cp * E->e1[i] + sp * E->e2[i];
    cross(E->Wh, m, n_);
    for (int i = 0; i < 3; i++) {
        col0[i] = (E->Wh[i] * E->px - n_[i] * E->pz) * E->ipn;
        col2[i] = (E->Wh[i] * E->pz + n_[i] * E->px) * E->ipn;
        x4[i] = col0[i] * E->c4 + col2[i] * E->s4;
        y4[i] = -col0[i] * E->s4 + col2[i] * E->c4;
        z4[i] = -m[i];
    }
    double sin2 = sqrt(col2[0] * col2[0] + col2[1] * col2[1]), a2 = fast_atan2(sin2, col2[2]);
    double q5 = wrap(fast_atan2(dot(x4, E->z6), dot(z4, E->z6)), lo[4], weps);
    double q6 = wrap(fast_atan2(dot(y4, E->x6), -dot(y4, P->z7)), lo[5], weps);
    double a1 = fast_atan2(col2[1], col2[0]), sig = fast_atan2(col0[1] - m[0], col0[0] + m[1]);
    for (int is = 0; is < 2; is++) {
        double *r = rows + 7 * is;
        double q1 = is == 0 ? a1 : (a1 > 0.0 ? a1 - PI : a1 + PI), q3 = sig - q1;
        if (sin2 < prm[PRM_CONT]) centre_split(prm, q1 + q3, &q1, &q3);
        r[0] = wrap(q1, lo[0], weps);
        r[1] = is == 0 ? a2 : -a2;
        r[2] = wrap(q3, lo[2], weps);
        r[3] = E->q4;
        r[4] = q5;
        r[5] = q6;
        r[6] = E->t;
    }
}

/* closed_form._free_planes for flip is: the ψ of the largest margin of q1, q2, q3, q5 (on
 * free_grid values, then golden sections on the best one's two cells) */
static double free_score(const double *prm, const Pose *P, const Elbow *E, double psi, int is) {
    double rows[14];
    plane_rows(prm, P, E, psi, rows);
    const double *r = rows + 7 * is;
    return dmin(dmin(jmargin(prm, 0, r[0]), jmargin(prm, 1, r[1])), dmin(jmargin(prm, 2, r[2]), jmargin(prm, 4, r[4])));
}

static const double GOLD = 0.6180339887498949; /* (√5 − 1)/2 */

static double free_psi(const double *prm, const Pose *P, const Elbow *E, int is) {
    int n = (int)prm[PRM_FREE_GRID], iters = (int)prm[PRM_FREE_ITERS], k = 0;
    double step = TWO_PI / n, best = -INFINITY;
    for (int i = 0; i < n; i++) {
        double f = free_score(prm, P, E, -PI + step * i, is);
        if (f > best) best = f, k = i;
    }
    double a = -PI + step * k - step, b = -PI + step * k + step;
    for (int it = 0; it < iters; it++) {
        double x1 = b - GOLD * (b - a), x2 = a + GOLD * (b - a);
        if (free_score(prm, P, E, x1, is) >= free_score(prm, P, E, x2, is)) b = x2;
        else a = x1;
    }
    return 0.5 * (a + b);
}

/* ---------------------------------------------------------------- the real arm (correction.py) */

/* F = A0 · Rz(x_1) · placement_2 · Rz(x_2) ⋯ placement_7 · Rz(x_7) · tip (3 × 4); when z and o
 * are given, the axis z_j and origin o_j of joints 1…6 in A0's frame */
static void chain(const double *prm, const double A0[3][4], const double *x, double z[6][3], double o[6][3],
                  double F[3][4]) {
    double A[3][4], N[3][4];
    memcpy(A, A0, sizeof(A));
    for (int j = 0; j < 7; j++) {
        if (j > 0) { /* A = A · placement_j */
            const double *Pj = prm + PRM_PLACE + 12 * j;
            for (int r = 0; r < 3; r++)
                for (int c = 0; c < 4; c++)
                    N[r][c] = A[r][0] * Pj[c] + A[r][1] * Pj[4 + c] + A[r][2] * Pj[8 + c] + (c == 3 ? A[r][3] : 0.0);
            memcpy(A, N, sizeof(A));
        }
        if (z && j < 6)
            for (int r = 0; r < 3; r++) z[j][r] = A[r][2], o[j][r] = A[r][3];
        double c = cos(x[j]), s = sin(x[j]); /* A = A · Rz(q_j) */
        for (int r = 0; r < 3; r++) {
            double u = A[r][0], v = A[r][1];
            A[r][0] = c * u + s * v;
            A[r][1] = -s * u + c * v;
        }
    }
    const double *Tp = prm + PRM_TIP;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 4; c++)
            F[r][c] = A[r][0] * Tp[c] + A[r][1] * Tp[4 + c] + A[r][2] * Tp[8 + c] + (c == 3 ? A[r][3] : 0.0);
}

/* the error e (6: position [m], rotation vector [rad]) of the real chain at x (7) against the
 * pose P (both in the shoulder frame: joint 1's placement is the identity there) and its
 * Jacobian J (6 × 6) in q1…q6 at fixed q7 (columns z_j × (p − o_j), z_j) */
static void chain_error(const double *prm, const Pose *P, const double *x, double e[6], double J[6][6]) {
    static const double I[3][4] = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}};
    double z[6][3], o[6][3], F[3][4];
    chain(prm, I, x, z, o, F);
    /* the target: R = [x7 y7 z7] Rz(φ), p = P7 + d_t z7 (closed_form.flange inverted) */
    double cf = cos(prm[PRM_TIP_ANGLE]), sf = sin(prm[PRM_TIP_ANGLE]), R[3][3], w[3] = {0, 0, 0};
    for (int r = 0; r < 3; r++) {
        R[r][0] = cf * P->x7[r] + sf * P->y7[r];
        R[r][1] = -sf * P->x7[r] + cf * P->y7[r];
        R[r][2] = P->z7[r];
        e[r] = P->P7[r] + prm[PRM_TIP_OFFSET] * P->z7[r] - F[r][3];
    }
    for (int k = 0; k < 3; k++) { /* ½ Σ_k F_k × R_k */
        double fk_[3] = {F[0][k], F[1][k], F[2][k]}, rk[3] = {R[0][k], R[1][k], R[2][k]}, cr[3];
        cross(fk_, rk, cr);
        for (int r = 0; r < 3; r++) w[r] += 0.5 * cr[r];
    }
    for (int r = 0; r < 3; r++) e[3 + r] = w[r];
    for (int j = 0; j < 6; j++) {
        double d[3] = {F[0][3] - o[j][0], F[1][3] - o[j][1], F[2][3] - o[j][2]}, v[3];
        cross(z[j], d, v);
        for (int r = 0; r < 3; r++) J[r][j] = v[r], J[3 + r][j] = z[j][r];
    }
}

/* solve J d = e (6 × 6) by Gaussian elimination with partial pivoting; 0 when a pivot is 0 */
static int solve6(double J[6][6], double e[6], double d[6]) {
    for (int c = 0; c < 6; c++) {
        int p = c;
        for (int r = c + 1; r < 6; r++)
            if (fabs(J[r][c]) > fabs(J[p][c])) p = r;
        if (!(fabs(J[p][c]) > 0.0)) return 0;
        if (p != c) {
            for (int k = 0; k < 6; k++) {
                double tmp = J[c][k];
                J[c][k] = J[p][k];
                J[p][k] = tmp;
            }
            double tmp = e[c];
            e[c] = e[p];
            e[p] = tmp;
        }
        for (int r = c + 1; r < 6; r++) {
            double f = J[r][c] / J[c][c];
            for (int k = c; k < 6; k++) J[r][k] -= f * J[c][k];
            e[r] -= f * e[c];
        }
    }
    for (int c = 5; c >= 0; c--) {
        double s = e[c];
        for (int k = c + 1; k < 6; k++) s -= J[c][k] * d[k];
        d[c] = s / J[c][c];
    }
    return 1;
}

static double norm6(const double e[6]) {
    double s = 0.0;
    for (int k = 0; k < 6; k++) s += e[k] * e[k];
    return sqrt(s);
}

/* correction.corrected for one row q (7) of margin M: two Newton steps of q1…q6 onto the
 * real arm at fixed q7; kept when finite, within the band of the ideal row and with an error
 * no larger than the ideal row's, wrapped as the ideal rows are; the margin then
 * min(t_reach, t_psi, δ_j of the new row) */
static double corrected(const double *prm, const Pose *P, double *q, double t_reach, double t_psi, double M) {
    double x[7], e[6], J[6][6], d[6], band = prm[PRM_BAND];
    memcpy(x, q, sizeof(x));
    chain_error(prm, P, x, e, J);
    double e0 = norm6(e);
    for (int it = 0; it < 2; it++) {
        if (it > 0) chain_error(prm, P, x, e, J);
        if (!solve6(J, e, d)) return M;
        for (int j = 0; j < 6; j++) x[j] += d[j];
    }
    chain_error(prm, P, x, e, J);
    double dev = 0.0;
    for (int j = 0; j < 6; j++) dev = dmax(dev, fabs(x[j] - q[j]));
    if (!(dev <= band) || !(norm6(e) <= e0)) return M;
    for (int j = 0; j < 6; j++) /* back into the ranges' turns (a row on a limit may cross the wrap point) */
        if (j != 1) x[j] = wrap(x[j], prm[PRM_LO + j], prm[PRM_WEPS]);
    memcpy(q, x, sizeof(x));
    double m = dmin(t_reach, t_psi);
    for (int j = 0; j < 6; j++) m = dmin(m, jmargin(prm, j, x[j]));
    return m;
}

/* The eight branches at q7 = t (closed_form.branches) and their margins M_b
 * (intervals.margin): the terms reach, q4, ψ, q2, q6, q5, q1, q3 are taken in that order
 * and M_b is the smallest of those up to the first below −skip (an upper bound of the
 * smallest of all, of the same sign). With full = 0 a branch's angles are computed only
 * as far as its margin needs (q is then NaN-free only where M_b ≥ −skip); only ≥ 0
 * computes branch `only` alone. q: 8 × 7, M: 8. With chosen non-NULL, bit ie of *chosen is set
 * where elbow ie is on its continuum (intervals.chosen: its arm plane taken of the largest margin,
 * rows chosen among near-ties, not functions of q7; read only where M_b ≥ −skip). */
/* the q7 values point() has computed on this thread (intervals.evaluations; panda_evaluations) */
static __thread long EVALUATIONS;

static void point_chosen(const double *prm, const Pose *P, double t, int full, int only, double *q, double *M,
                         unsigned char *chosen) {
    EVALUATIONS++;
    if (chosen) *chosen = 0;
    const double d3 = prm[0], a4 = prm[1], a5 = prm[2], d5 = prm[3], a7 = prm[4];
    const double K = prm[5], R4 = prm[6], phi4 = prm[7];
    const double *lo = prm + PRM_LO;
    const double rtol = prm[PRM_RTOL], weps = prm[PRM_WEPS], skip = -prm[PRM_SKIP];
    double c7 = cos(t), s7 = sin(t);
    double x6[3], W[3], z6[3];
    for (int i = 0; i < 3; i++) {
        x6[i] = c7 * P->x7[i] - s7 * P->y7[i];
        W[i] = P->P7[i] - a7 * x6[i];
        z6[i] = s7 * P->x7[i] + c7 * P->y7[i];
    }
    double r2 = dot(W, W);
    double x = (r2 - K) / (2.0 * R4);
    double t_reach = 1.0 - fabs(x) + rtol;
    int b0 = only >= 0 ? only : 0, b1 = only >= 0 ? only + 1 : 8;
    if (t_reach < skip && !full) {
        for (int b = b0; b < b1; b++) M[b] = t_reach;
        return;
    }
    double xs = snap(x, prm[PRM_SNAP]), acx = acos(xs), sx = sqrt(1.0 - xs * xs);
    double q4s[2], m_es[2];
    int stop_es[2], alive = 0;
    for (int ie = 0; ie < 2; ie++) { /* the elbows first: most often one of them stops at q4 */
        if (only >= 0 && only / 4 != ie) continue;
        q4s[ie] = wrap(phi4 + (ie == 0 ? acx : -acx), lo[3], weps);
        double tm = jmargin(prm, 3, q4s[ie]);
        m_es[ie] = dmin(t_reach, tm);
        stop_es[ie] = t_reach < skip || tm < skip;
        if (stop_es[ie] && !full) {
            for (int b = 4 * ie; b < 4 * ie + 4; b++)
                if (only < 0 || b == only) M[b] = t_reach < skip ? t_reach : m_es[ie];
        } else {
            alive |= 1 << ie;
        }
    }
    if (!alive) return;
    double iwn = 1.0 / sqrt(r2), Wh[3] = {W[0] * iwn, W[1] * iwn, W[2] * iwn};
    double h[3], e1[3], e2[3];
    cross(z6, Wh, h);
    double hn = sqrt(dot(h, h)), ihn = 1.0 / hn;
    for (int i = 0; i < 3; i++) e1[i] = h[i] * ihn;
    cross(Wh, e1, e2);
    double wz = dot(Wh, z6);
    for (int ie = 0; ie < 2; ie++) {
        if (!(alive >> ie & 1)) continue;
        double m_e = t_reach < skip ? t_reach : m_es[ie], q4 = q4s[ie];
        int stop_e = stop_es[ie];
        /* cos and sin of q4 = φ4 ± acos(x) by the addition formulas */
        double sxe = ie == 0 ? sx : -sx, cf = prm[PRM_CPHI4], sf = prm[PRM_SPHI4];
        double c4 = cf * xs - sf * sxe, s4 = sf * xs + cf * sxe;
        double px = a4 + a5 * c4 - d5 * s4, pz = d3 + a5 * s4 + d5 * c4, ipn = 1.0 / sqrt(px * px + pz * pz);
        double w4x = px * c4 + pz * s4, w4y = -px * s4 + pz * c4;
        double cpsi = -w4y * wz / (w4x * hn);
        /* an arm plane where |w4y Ŵ·z6| ≤ |w4x |h|| + plane_tol (closed_form.PLANE_TOL; cos ψ clamped) */
        double t_psi = (isfinite(cpsi) ? 1.0 - fabs(cpsi) + prm[PRM_PLANE_TOL] / fabs(w4x * hn) : -INFINITY) + rtol;
        /* on the elbow's continuum the arm plane is free: per flip the plane of the largest margin */
        int free_plane = prm[PRM_ELBOW] > 0.0 && hypot(w4x * hn, w4y * wz) < prm[PRM_ECONT];
        if (free_plane) t_psi = 1.0 + rtol;
        if (free_plane && chosen) *chosen |= (unsigned char)(1 << ie);
        double m_p = m_e;
        int stop_p = stop_e;
        if (!stop_p) {
            m_p = dmin(m_p, t_psi);
            stop_p = !(t_psi >= skip);
        }
        if (stop_p && !full) {
            for (int b = 4 * ie; b < 4 * ie + 4; b++)
                if (only < 0 || b == only) M[b] = m_p;
            continue;
        }
        double cps = isnan(cpsi) ? 0.0 : snap(cpsi, prm[PRM_SNAP]);
        double sps0 = sqrt(1.0 - cps * cps);
        for (int ip = 0; ip < 2; ip++) {
            if (only >= 0 && (only / 2) % 2 != ip) continue;
            double sps = ip == 0 ? sps0 : -sps0, cpp = cps;
            if (free_plane) {
                Elbow E;
                elbow_at(prm, P, t, ie, &E);
                double psi = free_psi(prm, P, &E, ip);
                cpp = cos(psi);
                sps = sin(psi);
            }
            double m[3], n_[3], col0[3], col2[3], x4[3], y4[3], z4[3];
            for (int i = 0; i < 3; i++) m[i] = cpp * e1[i] + sps * e2[i];
            cross(Wh, m, n_);
            for (int i = 0; i < 3; i++) {
                col0[i] = (Wh[i] * px - n_[i] * pz) * ipn;
                col2[i] = (Wh[i] * pz + n_[i] * px) * ipn;
                x4[i] = col0[i] * c4 + col2[i] * s4;
                y4[i] = -col0[i] * s4 + col2[i] * c4;
                z4[i] = -m[i];
            }
            double sin2 = sqrt(col2[0] * col2[0] + col2[1] * col2[1]), a2 = fast_atan2(sin2, col2[2]);
            double m_s[2];
            int stop_s[2], need = 0;
            for (int is = 0; is < 2; is++) {
                m_s[is] = m_p;
                stop_s[is] = stop_p;
                if (!stop_s[is]) {
                    double tm = jmargin(prm, 1, is == 0 ? a2 : -a2);
                    m_s[is] = dmin(m_s[is], tm);
                    stop_s[is] = tm < skip;
                }
                need |= (only < 0 || (only & 1) == is) && (!stop_s[is] || full);
            }
            int bb = 4 * ie + 2 * ip;
            if (!need) {
                for (int is = 0; is < 2; is++)
                    if (only < 0 || bb + is == only) M[bb + is] = m_s[is];
                continue;
            }
            /* q6 and q5 are shared by the flips; with full = 0 an angle is computed only when a
             * flip asked for goes on to it (not stopped before): on6 for q5, on5 for q1 and q3 */
            double q6 = wrap(fast_atan2(dot(y4, x6), -dot(y4, P->z7)), lo[5], weps), t6 = jmargin(prm, 5, q6);
            int on6 = full;
            for (int is = 0; is < 2; is++) on6 |= (only < 0 || bb + is == only) && !stop_s[is] && !(t6 < skip);
            double q5 = NAN, t5 = NAN, a1 = NAN, sig = NAN;
            if (on6) {
                q5 = wrap(fast_atan2(dot(x4, z6), dot(z4, z6)), lo[4], weps);
                t5 = jmargin(prm, 4, q5);
            }
            int on5 = full || (on6 && !(t5 < skip));
            /* q1 = atan2(r23, r13), q3 = σ − q1 with σ = q1 + q3 = atan2(r21 − r12, r11 + r22):
             * exact at any q2 (closed_form.py, step 5) */
            if (on5) a1 = fast_atan2(col2[1], col2[0]), sig = fast_atan2(col0[1] - m[0], col0[0] + m[1]);
            for (int is = 0; is < 2; is++) {
                int b = bb + is;
                if (only >= 0 && b != only) continue;
                double mm = m_s[is];
                int st = stop_s[is];
                if (!on5) { /* full = 0 and the flip stops at q6 or q5, or before: M_b < −skip, no row */
                    const double t65[2] = {t6, t5};
                    for (int k = 0; k < 2 && !st; k++) {
                        mm = dmin(mm, t65[k]);
                        st = t65[k] < skip;
                    }
                    M[b] = isnan(mm) ? -INFINITY : mm;
                    continue;
                }
                double *qb = q + 7 * b;
                double q1 = is == 0 ? a1 : (a1 > 0.0 ? a1 - PI : a1 + PI);
                double q3 = sig - q1;
                if (sin2 < prm[PRM_CONT]) centre_split(prm, q1 + q3, &q1, &q3); /* the shoulder's continuum */
                qb[0] = wrap(q1, lo[0], weps);
                qb[1] = is == 0 ? a2 : -a2;
                qb[2] = wrap(q3, lo[2], weps);
                qb[3] = q4;
                qb[4] = q5;
                qb[5] = q6;
                qb[6] = t;
                const double terms[4] = {t6, t5, jmargin(prm, 0, qb[0]), jmargin(prm, 2, qb[2])};
                for (int k = 0; k < 4 && !st; k++) {
                    mm = dmin(mm, terms[k]);
                    st = terms[k] < skip;
                }
                M[b] = isnan(mm) ? -INFINITY : mm;
                if (prm[PRM_INEXACT] > 0.0 && fabs(M[b]) < prm[PRM_BAND]) /* a rounded arm */
                    M[b] = corrected(prm, P, qb, t_reach, t_psi, M[b]);
            }
        }
    }
}

static inline void point(const double *prm, const Pose *P, double t, int full, int only, double *q, double *M) {
    point_chosen(prm, P, t, full, only, q, M, NULL);
}

/* ---------------------------------------------------------------- reach events */

/* intervals.reach_events: q7 of the closed-form events inside (a, b) into ev (the count
 * returned), and those where the elbow triangle closes (x = ±1), anywhere, into el (*n_el;
 * room for 12) */
static int reach_events(const double *prm, const Pose *P, double a, double b, double *ev, double *el, int *n_el) {
    const double K = prm[5], R4 = prm[6], phi4 = prm[7], a7 = prm[4];
    double K0 = dot(P->P7, P->P7) + a7 * a7;
    double A = -2.0 * a7 * dot(P->P7, P->x7), B = 2.0 * a7 * dot(P->P7, P->y7);
    double amp = hypot(A, B), center = atan2(B, A);
    double out[11];
    int n = 0;
    out[n++] = center;
    out[n++] = center + PI;
    out[n++] = center - PI;
    double rhos[4] = {K - 2.0 * R4, K + 2.0 * R4, K + 2.0 * R4 * cos(prm[PRM_LO + 3] - phi4),
                      K + 2.0 * R4 * cos(prm[PRM_HI + 3] - phi4)};
    int elbow_end = n; /* out[3 .. elbow_end) are the elbow events */
    if (amp > 0.0)
        for (int k = 0; k < 4; k++) {
            double c = (rhos[k] - K0) / amp;
            if (-1.0 <= c && c <= 1.0) {
                double ac = acos(c);
                out[n++] = center + ac;
                out[n++] = center - ac;
            }
            if (k == 1) elbow_end = n;
        }
    int m = 0;
    *n_el = 0;
    for (int s = -1; s <= 1; s++)
        for (int k = 0; k < n; k++) {
            double e = out[k] + s * TWO_PI;
            if (e > a && e < b) ev[m++] = e;
            if (k >= 3 && k < elbow_end) el[(*n_el)++] = e;
        }
    return m;
}

/* ---------------------------------------------------------------- the grid */

typedef struct {
    int n, cap;
    double *t, *M, *q; /* t (n), M (n × 8) sorted by t; q (n × 56) in the order evaluated */
    int *qi;           /* q row of each sorted point */
    unsigned char *ch; /* point_chosen's flags of each q row */
} Grid;

/* branch b at grid point i computed (M_b ≥ skip) and not chosen (point_chosen) */
static inline int smooth_at(const Grid *g, int i, int b, double skip) {
    return g->M[8 * i + b] >= skip && !(g->ch[g->qi[i]] >> (b / 4) & 1);
}

static int grid_reserve(Grid *g, int cap) {
    if (cap <= g->cap) return 1;
    double *t = realloc(g->t, (size_t)cap * sizeof(double));
    if (!t) return 0;
    g->t = t;
    double *M = realloc(g->M, (size_t)cap * 8 * sizeof(double));
    if (!M) return 0;
    g->M = M;
    double *q = realloc(g->q, (size_t)cap * 56 * sizeof(double));
    if (!q) return 0;
    g->q = q;
    int *qi = realloc(g->qi, (size_t)cap * sizeof(int));
    if (!qi) return 0;
    g->qi = qi;
    unsigned char *ch = realloc(g->ch, (size_t)cap);
    if (!ch) return 0;
    g->ch = ch;
    g->cap = cap;
    return 1;
}

/* every call of a thread uses that thread's grid, kept for the next call (large blocks are
 * mapped fresh by each malloc; reusing them saves their page faults) */
static __thread Grid WORK;

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* merge the sorted values v (n) into the sorted grid, evaluating them (stable: a value equal
 * to a grid value goes after it, as numpy's stable argsort of the concatenation) */
static int grid_merge(const double *prm, const Pose *P, Grid *g, const double *v, int m) {
    if (m <= 0) return 1;
    int n = g->n;
    if (!grid_reserve(g, n + m)) return 0;
    int i = n - 1, k = m - 1, out = n + m - 1;
    while (k >= 0) {
        if (i >= 0 && g->t[i] > v[k]) {
            g->t[out] = g->t[i];
            memcpy(g->M + 8 * out, g->M + 8 * i, 8 * sizeof(double));
            g->qi[out] = g->qi[i];
            i--;
        } else {
            g->t[out] = v[k];
            g->qi[out] = n + k;
            point_chosen(prm, P, v[k], 0, -1, g->q + 56 * (n + k), g->M + 8 * out, g->ch + n + k);
            k--;
        }
        out--;
    }
    g->n = n + m;
    return 1;
}

typedef struct {
    int n, cap;
    double *v;
} Vec;

static int vec_push(Vec *v, double x) {
    if (v->n == v->cap) {
        int cap = v->cap ? 2 * v->cap : 64;
        double *p = realloc(v->v, (size_t)cap * sizeof(double));
        if (!p) return 0;
        v->v = p;
        v->cap = cap;
    }
    v->v[v->n++] = x;
    return 1;
}

/* the sorted values of intervals._grid (q7 ∈ [a, b] at a step ≤ range/n_grid, plus the reach
 * events inside) into g->t, unevaluated: their count, −1 out of memory */
static int grid_values(const double *prm, const Pose *P, double a, double b, int n_grid, Grid *g) {
    double step = (prm[PRM_HI + 6] - prm[PRM_LO + 6]) / n_grid;
    int k = 1;
    if (b > a) {
        double c = ceil((b - a) / step);
        k = c > 1.0 ? (int)c : 1;
    }
    double ev[40 + 12 * 14], el[12];
    int n_el = 0, ne = b > a ? reach_events(prm, P, a, b, ev, el, &n_el) : 0;
    for (int i = 0; i < n_el; i++) /* around an elbow event: event ± step·(k/8)², uniform in √ */
        for (int k = 1; k < 8; k++)
            for (int sgn = -1; sgn <= 1; sgn += 2) {
                double e = el[i] + sgn * step * ((double)k / 8) * ((double)k / 8);
                if (e > a && e < b) ev[ne++] = e;
            }
    int n = b > a ? k + 1 : 1;
    if (!grid_reserve(g, n + ne + 64)) return -1;
    double *t = g->t;
    if (b > a) {
        double d = (b - a) / k;
        for (int i = 0; i < k; i++) t[i] = a + i * d;
        t[k] = b;
    } else {
        t[0] = a;
    }
    for (int i = 1; i < ne; i++) { /* the events sorted (insertion: a few), then merged into the sorted grid */
        double v = ev[i];
        int j = i;
        for (; j > 0 && ev[j - 1] > v; j--) ev[j] = ev[j - 1];
        ev[j] = v;
    }
    for (int i = n - 1, j = ne - 1, out = n + ne - 1; j >= 0; out--) /* a grid value first among equals */
        t[out] = i >= 0 && t[i] > ev[j] ? t[i--] : ev[j--];
    n += ne;
    int m = 0;
    for (int i = 0; i < n; i++)
        if (m == 0 || t[i] - t[m - 1] > prm[PRM_DISTINCT]) t[m++] = t[i]; /* intervals._DISTINCT */
    return m;
}

/* intervals._grid: q7 ∈ [a, b] at a step ≤ range/n_grid, plus the reach events inside */
static int build_grid(const double *prm, const Pose *P, double a, double b, int n_grid, Grid *g) {
    int m = grid_values(prm, P, a, b, n_grid, g);
    if (m < 0) return 0;
    g->n = m;
    for (int i = 0; i < m; i++) {
        g->qi[i] = i;
        point_chosen(prm, P, g->t[i], 0, -1, g->q + 56 * i, g->M + 8 * i, g->ch + i);
    }
    return 1;
}


/* the turns d (cells × 48) of the joints q1…q6 of every branch over each cell [rad], in
 * (−π, π] (the angles are within one turn, so a difference is within (−2π, 2π)); only
 * for the branches with M_b ≥ skip at both ends and the cells next to one examined
 * (exam; the others are not read) */
static void turns(const Grid *g, double *d, double skip, const unsigned char *exam) {
    int cells = g->n - 1;
    for (int c = 0; c < cells; c++) {
        if (!(exam[c] || (c > 0 && exam[c - 1]) || (c + 1 < cells && exam[c + 1]))) continue;
        const double *q0 = g->q + 56 * g->qi[c], *q1 = g->q + 56 * g->qi[c + 1], *M0 = g->M + 8 * c;
        for (int b = 0; b < 8; b++) {
            if (!(M0[b] >= skip && M0[8 + b] >= skip)) continue;
            const double *x0 = q0 + 7 * b, *x1 = q1 + 7 * b;
            double *dc = d + 48 * c + 6 * b;
            for (int j = 0; j < 6; j++) {
                dc[j] = wrap_turn(x1[j] - x0[j]);
            }
        }
    }
}

/* how far the joints of branch b turn over cell c (points c, c + 1) away from their rate on
 * the neighbouring cells whose far point is computed and not chosen (smooth_at), [rad]: max_j |d_c − d_n h_c / h_n|
 * (h the cells' widths; rl = h_c / h_l and rr = h_c / h_r the cell's, used where h_n > 0);
 * without such a neighbour, max_j |d_c| */
static double bend(const Grid *g, const double *d, int c, int b, double skip, double rl, double rr) {
    double out = 0.0;
    int left = c > 0 && smooth_at(g, c - 1, b, skip), right = c + 2 < g->n && smooth_at(g, c + 2, b, skip);
    const double *dc = d + 48 * c + 6 * b;
    if (!left && !right) {
        for (int j = 0; j < 6; j++) out = dmax(out, fabs(dc[j]));
        return out;
    }
    if (left && g->t[c] - g->t[c - 1] > 0.0)
        for (int j = 0; j < 6; j++) out = dmax(out, fabs(dc[j] - dc[j - 48] * rl));
    if (right && g->t[c + 2] - g->t[c + 1] > 0.0)
        for (int j = 0; j < 6; j++) out = dmax(out, fabs(dc[j] - dc[j + 48] * rr));
    return out;
}

/* ---------------------------------------------------------------- nearest's pruning */

/* What nearest knows while the scan runs: q_ref, the weights, and the smallest D of a feasible
 * point so far (an upper bound of the answer's). NULL for intervals (nothing is pruned). */
typedef struct {
    const double *qr, *wt;
    double best;
    int rows; /* the grid's q rows (in the order evaluated) that best has read */
} Bound;


/* the distance from r to the values a wrapped joint takes on [lo, hi] (lo ≥ base − 2π,
 * hi < base + 4π): the part beyond its turn [base, base + 2π) appears 2π back (forward) */
static double wrapped_gap(double r, double lo, double hi, double base) {
    double top = base + TWO_PI, g = INFINITY;
    double a = dmax(lo, base), b = dmin(hi, top);
    if (a <= b) g = r < a ? a - r : r > b ? r - b : 0.0;
    if (lo < base) {
        a = lo + TWO_PI;
        g = dmin(g, r < a ? a - r : r > top ? r - top : 0.0);
    }
    if (hi >= top) {
        b = hi - TWO_PI;
        g = dmin(g, r < base ? base - r : r > b ? r - b : 0.0);
    }
    return g;
}

/* bend() of branch b over cell c from its turns d (6), the neighbours' turns computed here */
static double cell_bend(const Grid *g, int c, int b, const double *d, double skip) {
    double t0 = g->t[c], t1 = g->t[c + 1], hc = t1 - t0, bend = 0.0;
    const double *x0 = g->q + 56 * g->qi[c] + 7 * b, *x1 = g->q + 56 * g->qi[c + 1] + 7 * b;
    int left = c > 0 && g->M[8 * (c - 1) + b] >= skip, right = c + 2 < g->n && g->M[8 * (c + 2) + b] >= skip;
    if (!left && !right)
        for (int j = 0; j < 6; j++) bend = dmax(bend, fabs(d[j]));
    if (left && t0 > g->t[c - 1]) {
        const double *xl = g->q + 56 * g->qi[c - 1] + 7 * b;
        double r = hc / (t0 - g->t[c - 1]);
        for (int j = 0; j < 6; j++) bend = dmax(bend, fabs(d[j] - wrap_turn(x0[j] - xl[j]) * r));
    }
    if (right && g->t[c + 2] > t1) {
        const double *xr = g->q + 56 * g->qi[c + 2] + 7 * b;
        double r = hc / (g->t[c + 2] - t1);
        for (int j = 0; j < 6; j++) bend = dmax(bend, fabs(d[j] - wrap_turn(xr[j] - x1[j]) * r));
    }
    return bend;
}

/* A lower bound of D_b over cell c (points c, c + 1) under the scan's own smoothness
 * assumption: q7 = t exactly; where branch b is computed at both ends, each joint within
 * pad = smooth + (the cell's bend, as bend() reads it) of its chord (a cell whose joints bend
 * more is subdivided, so its bend is in pad), a wrapped joint's values taken round its turn
 * (a chord within pad of the wrap point may cross it: the values beyond appear 2π away). A
 * joint whose chord leaves its range's turn is not bounded.
 * Not a proof. The self-motion q(t) solves J6 q' = −J7 (J7 = (0, z7) at a point of joint 7's
 * axis, fixed by T), so |q(t) − chord| ≤ K h²/8 with K ≥ |q''| = |J6⁻¹ J6' q'|; bounding
 * ‖J6⁻¹‖ over the cell from σ_min(J6) at an end and J6's Lipschitz constant L in q needs
 * σ_min² > 4 L h. On example-robot-data's Panda (lengths over 0.3 m, L = 17.4) at the 48 mrad
 * cell that held for none of 2,755 cells of 30 random poses (σ_min ≤ 0.47, median 0.17): that
 * route proves cells only ~100 times narrower (benchmarks/ik_panda.md, run of branch pan6).
 * Where the caller has the cell's turns dk (6) and its bend (the values turns() and bend()
 * give) they are read, else (dk NULL) computed here. Summed only until it exceeds limit. */
static double chord_bound(const double *prm, const Grid *g, int c, int b, const Bound *B, double limit,
                          const double *dk, double bend) {
    const double *qr = B->qr, *wt = B->wt;
    double skip = -prm[PRM_SKIP], t0 = g->t[c], t1 = g->t[c + 1];
    double gap = qr[6] < t0 ? t0 - qr[6] : qr[6] > t1 ? qr[6] - t1 : 0.0, lb = wt[6] * gap * gap;
    if (lb > limit || !(g->M[8 * c + b] >= skip && g->M[8 * (c + 1) + b] >= skip)) return lb;
    const double *x0 = g->q + 56 * g->qi[c] + 7 * b;
    double d[6];
    if (dk) {
        memcpy(d, dk, sizeof(d));
    } else {
        const double *x1 = g->q + 56 * g->qi[c + 1] + 7 * b;
        for (int j = 0; j < 6; j++) d[j] = wrap_turn(x1[j] - x0[j]);
        bend = cell_bend(g, c, b, d, skip);
    }
    double pad = prm[PRM_SMOOTH] + bend;
    for (int j = 0; j < 6; j++) {
        double a = x0[j], e = a + d[j], base = prm[PRM_LO + j] - prm[PRM_WEPS];
        if (j != 1 && (e < base || e >= base + TWO_PI)) continue;
        double lo = dmin(a, e) - pad, hi = dmax(a, e) + pad, gj;
        if (j == 1) gj = qr[j] < lo ? lo - qr[j] : qr[j] > hi ? qr[j] - hi : 0.0;
        else gj = wrapped_gap(qr[j], lo, hi, base);
        lb += wt[j] * gj * gj;
        if (lb > limit) break;
    }
    return lb;
}

/* chord_bound without a limit: the bound itself */
static double cell_bound(const double *prm, const Grid *g, int c, int b, const Bound *B) {
    return chord_bound(prm, g, c, b, B, INFINITY, NULL, 0.0);
}

/* the smallest cell_bound of branch b over cells c0 … c1 − 1 (a lower bound of D_b over
 * [t_c0, t_c1] under the same assumption; 0 without a cell) */
static double cells_bound(const double *prm, const Grid *g, int c0, int c1, int b, const Bound *B) {
    double lb = INFINITY;
    for (int c = c0 < 0 ? 0 : c0; c < c1 && c + 1 < g->n; c++) lb = dmin(lb, cell_bound(prm, g, c, b, B));
    return lb < INFINITY ? lb : 0.0;
}

/* cell c of branch b cannot hold a point nearer than the best so far (dk, bend: as chord_bound's) */
static int pruned_by(const double *prm, const Grid *g, int c, int b, const Bound *B, const double *dk, double bend) {
    if (!B || c < 0 || c + 1 >= g->n) return 0;
    double limit = B->best * (1.0 + 1e-9) + 1e-12;
    return chord_bound(prm, g, c, b, B, limit, dk, bend) > limit;
}

static int pruned(const double *prm, const Grid *g, int c, int b, const Bound *B) {
    return pruned_by(prm, g, c, b, B, NULL, 0.0);
}

static void clip_row(const double *prm, double *x);
static double dist2(const double *x, const double *qr, const double *wt);

/* lower B->best to the D of every feasible grid point (clipped) not read before (its q row
 * B->rows or later) */
static void tighten(const double *prm, const Grid *g, Bound *B) {
    if (!B) return;
    const double *lo = prm + PRM_LO, *hi = prm + PRM_HI, *qr = B->qr, *wt = B->wt;
    for (int i = 0; i < g->n; i++) {
        if (g->qi[i] < B->rows) continue;
        for (int b = 0; b < 8; b++) {
            if (!(g->M[8 * i + b] >= 0)) continue;
            const double *x = g->q + 56 * g->qi[i] + 7 * b;
            double v = 0.0; /* dist2 of the clipped row, summed while it can lower best */
            for (int j = 0; j < 7 && v < B->best; j++) {
                double y = clamp(x[j], lo[j], hi[j]);
                v += wt[j] * (y - qr[j]) * (y - qr[j]);
            }
            B->best = dmin(B->best, v);
        }
    }
    B->rows = g->n;
}

/* build_grid for nearest: every other point first; a left-out point is then evaluated only
 * where its neighbours' cell may hold a point nearer than the best so far for some branch
 * (one computed at an end and not pruned; a branch stopped at both ends cannot) */
static int build_grid_pruned(const double *prm, const Pose *P, double a, double b, int n_grid, Grid *g, Bound *B) {
    double skip = -prm[PRM_SKIP];
    int m = grid_values(prm, P, a, b, n_grid, g), kept = 0;
    if (m < 0) return 0;
    double *left = malloc((size_t)(m / 2 + 1) * sizeof(double));
    if (!left) return 0;
    int n_left = 0;
    for (int i = 0; i < m; i++) {
        if (i % 2 == 1 && i + 1 < m) {
            left[n_left++] = g->t[i];
            continue;
        }
        g->t[kept] = g->t[i];
        g->qi[kept] = kept;
        point_chosen(prm, P, g->t[kept], 0, -1, g->q + 56 * kept, g->M + 8 * kept, g->ch + kept);
        kept++;
    }
    g->n = kept;
    tighten(prm, g, B);
    int n_need = 0;
    for (int k = 0; k < n_left; k++) { /* left[k] lies in cell k of the kept points */
        int need = 0;
        for (int br = 0; br < 8 && !need; br++) {
            int in0 = g->M[8 * k + br] >= skip, in1 = g->M[8 * (k + 1) + br] >= skip;
            need = (in0 || in1) && !pruned(prm, g, k, br, B);
        }
        if (need) left[n_need++] = left[k];
    }
    int okay = grid_merge(prm, P, g, left, n_need);
    free(left);
    return okay;
}

/* intervals._subdivide: a cell is cut into min(⌈Δ/smooth⌉, subdiv) cells when Δ > smooth,
 * Δ the largest over the branches computed at both its ends (M_b ≥ −skip) of their bend,
 * and over the branches computed at one end of their change of M_b; `rounds` rounds, each
 * after the first on the cells within one cell of a point the last one added; with seed (the
 * sorted values n_seed, grid points) the first too, on the cells within one cell of one of
 * them (run_scan: the continua's event points, once merged) */
/* the grid points (g->n flags, calloc'd; NULL out of memory) that are among the sorted values v (m) */
static unsigned char *mark_fresh(const Grid *g, const double *v, int m) {
    unsigned char *fresh = calloc((size_t)g->n, 1);
    for (int i = 0, k = 0; fresh && i < g->n && k < m; i++) { /* both sorted */
        while (k < m && v[k] < g->t[i]) k++;
        fresh[i] = k < m && v[k] == g->t[i];
    }
    return fresh;
}

static int subdivide(const double *prm, const Pose *P, Grid *g, Bound *B, const double *seed, int n_seed) {
    double smooth = prm[PRM_SMOOTH], skip = -prm[PRM_SKIP];
    int subdiv = (int)prm[PRM_SUBDIV], rounds = (int)prm[PRM_ROUNDS];
    unsigned char *fresh = seed ? mark_fresh(g, seed, n_seed) : NULL; /* after a round, the points it added */
    int okay = !seed || fresh;
    for (int r = 0; r < rounds && okay; r++) {
        int n = g->n;
        Vec add = {0, 0, NULL};
        double *d = malloc((size_t)(n > 1 ? n - 1 : 1) * 48 * sizeof(double));
        unsigned char *exam = malloc((size_t)(n > 1 ? n - 1 : 1));
        if (!d || !exam) {
            free(d), free(exam), free(fresh);
            return 0;
        }
        /* after the first round only the cells within one cell of a new point can change */
        for (int c = 0; c + 1 < n; c++)
            exam[c] = !fresh || fresh[c] || fresh[c + 1] || (c > 0 && fresh[c - 1]) || (c + 2 < n && fresh[c + 2]);
        turns(g, d, skip, exam);
        for (int c = 0; c + 1 < n && okay; c++) {
            if (!exam[c]) continue;
            const double *M0 = g->M + 8 * c, *M1 = g->M + 8 * (c + 1);
            double jump = 0.0, hc = g->t[c + 1] - g->t[c], hl = c > 0 ? g->t[c] - g->t[c - 1] : 0.0;
            double hr = c + 2 < n ? g->t[c + 2] - g->t[c + 1] : 0.0;
            double rl = hl > 0.0 ? hc / hl : 0.0, rr = hr > 0.0 ? hc / hr : 0.0; /* bend's, once per cell */
            for (int b = 0; b < 8; b++) {
                int in0 = M0[b] >= skip, in1 = M1[b] >= skip;
                double v = 0.0;
                if (in0 && in1) { /* a chosen end has no bend to measure */
                    if (smooth_at(g, c, b, skip) && smooth_at(g, c + 1, b, skip)) v = bend(g, d, c, b, skip, rl, rr);
                } else if ((in0 || in1) && isfinite(M0[b]) && isfinite(M1[b])) {
                    v = fabs(M1[b] - M0[b]);
                }
                /* only a branch that can raise the cell's pieces is asked whether nearest prunes it */
                if (v > jump && v > smooth && !pruned_by(prm, g, c, b, B, in0 && in1 ? d + 48 * c + 6 * b : NULL, v))
                    jump = v;
            }
            double pieces = dmin(ceil(jump / smooth), (double)subdiv);
            if (!(pieces > 1.0)) continue;
            int k = (int)pieces;
            double a = g->t[c], w = g->t[c + 1] - a;
            for (int i = 1; i < k && okay; i++) okay = vec_push(&add, a + w * ((double)i / k));
        }
        free(d);
        free(exam);
        free(fresh);
        fresh = NULL;
        int n_add = add.n;
        if (okay && n_add) {
            qsort(add.v, n_add, sizeof(double), cmp_double);
            okay = grid_merge(prm, P, g, add.v, n_add);
            fresh = okay ? mark_fresh(g, add.v, n_add) : NULL;
            okay = okay && fresh;
        }
        free(add.v);
        if (okay && n_add) tighten(prm, g, B);
        if (!n_add) break;
    }
    free(fresh);
    return okay;
}

static double margin_at(const double *prm, const Pose *P, double t, int b) {
    double q[56], M[8];
    point(prm, P, t, 0, b, q, M);
    return M[b];
}

/* Brent's minimization of f on [a, b] (golden sections and parabolic steps, to an absolute
 * tolerance xtol in x, at most maxit steps; a parabolic step only between finite values):
 * the minimizer, its value in *fmin. With stop non-NULL it returns at the first x with
 * stop(f(x)) true, and *stopped says so. */
typedef struct {
    const double *prm;
    const Pose *P;
    int br;
    double sign;
    const double *qr, *wt;
    double lip; /* a Lipschitz bound of f (∞: none): it gives up when f(x) − lip·(b − a) > 0 */
} Objective;

typedef double (*ObjectiveFn)(const Objective *o, double x);

/* brent_min's report of a descent to one end of its bracket: after `after` steps, every one a
 * golden section, one end of [a, b] not moved (the other moved): it stops there (*stopped = 2)
 * with the bracket in (a, b) */
typedef struct {
    int after;
    double a, b;
} Descent;

static double brent_min(ObjectiveFn f, const Objective *o, double a, double b, double xtol, int maxit,
                        int (*stop)(const Objective *o, double fx), double *fmin, int *stopped, Descent *run) {
    const double CGOLD = 0.3819660112501051; /* (3 − √5)/2 */
    double x = a + CGOLD * (b - a), w = x, v = x, d = 0.0, e = 0.0, a0 = a, b0 = b;
    double fx = f(o, x), fw = fx, fv = fx;
    int golden_only = 1;
    *stopped = 0;
    if (stop && stop(o, fx)) {
        *stopped = 1;
        *fmin = fx;
        return x;
    }
    for (int it = 0; it < maxit; it++) {
        if (run && it == run->after && golden_only && (a == a0) != (b == b0)) { /* a descent to one end */
            run->a = a, run->b = b;
            *stopped = 2;
            break;
        }
        if (fx - o->lip * (b - a) > 0.0) break; /* f > 0 all over [a, b]: nothing to stop at */
        double xm = 0.5 * (a + b), tol1 = xtol, tol2 = 2.0 * tol1;
        if (fabs(x - xm) <= tol2 - 0.5 * (b - a)) break;
        int golden = 1;
        if (fabs(e) > tol1 && isfinite(fx) && isfinite(fw) && isfinite(fv)) {
            double r = (x - w) * (fx - fv), q = (x - v) * (fx - fw), p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if (q > 0.0) p = -p;
            q = fabs(q);
            double etemp = e;
            if (!(fabs(p) >= fabs(0.5 * q * etemp) || p <= q * (a - x) || p >= q * (b - x))) {
                e = d;
                d = p / q;
                double u = x + d;
                if (u - a < tol2 || b - u < tol2) d = copysign(tol1, xm - x);
                golden = golden_only = 0;
            }
        }
        if (golden) {
            e = x >= xm ? a - x : b - x;
            d = CGOLD * e;
        }
        double u = fabs(d) >= tol1 ? x + d : x + copysign(tol1, d);
        double fu = f(o, u);
        if (stop && stop(o, fu)) {
            *stopped = 1;
            *fmin = fu;
            return u;
        }
        if (fu <= fx) {
            if (u >= x) a = x;
            else b = x;
            v = w, fv = fw, w = x, fw = fx, x = u, fx = fu;
        } else {
            if (u < x) a = u;
            else b = u;
            if (fu <= fw || w == x) {
                v = w, fv = fw, w = u, fw = fu;
            } else if (fu <= fv || v == x || v == w) {
                v = u, fv = fu;
            }
        }
    }
    *fmin = fx;
    return x;
}

/* −sign·M_br(x): its minimum is the extremum of M the hidden-window search looks for */
static double neg_margin(const Objective *o, double x) { return -o->sign * margin_at(o->prm, o->P, x, o->br); }

/* M_br has the other feasibility than the grid point: ≥ 0 (a peak search) or < 0 (a dip) */
static int margin_flips(const Objective *o, double fx) { return o->sign > 0 ? -fx >= 0 : fx < 0; }

/* intervals._golden: the extremum of M_br on [a, b] (maximum for sign +1, minimum for −1),
 * searched until a point of the other feasibility appears (1, its q7 in *x; the reference,
 * a golden-section search to the extremum, then finds that feasibility too), else 0 */
static int hidden_point(const double *prm, const Pose *P, double a, double b, int br, double sign, double lip,
                        double *x) {
    Objective o = {prm, P, br, sign, NULL, NULL, lip};
    double fmin;
    int stopped;
    *x = brent_min(neg_margin, &o, a, b, prm[PRM_END_TOL], 100, margin_flips, &fmin, &stopped, NULL);
    return stopped;
}

/* the rates |Δq_j| / h [rad/rad] of the joints q1…q6 of each branch over each cell whose ends
 * are both computed and not chosen (smooth_at), into rate ((n − 1) × 48; 0 elsewhere), and the
 * fastest of each branch's six into top ((n − 1) × 8) */
static void cell_rates(const Grid *g, double skip, double *rate, double *top) {
    for (int c = 0; c + 1 < g->n; c++) {
        double h = g->t[c + 1] - g->t[c];
        const double *q0 = g->q + 56 * g->qi[c], *q1 = g->q + 56 * g->qi[c + 1];
        for (int b = 0; b < 8; b++) {
            double r = 0.0, *rc = rate + 48 * c + 6 * b;
            if (h > 0.0 && smooth_at(g, c, b, skip) && smooth_at(g, c + 1, b, skip)) {
                const double *x0 = q0 + 7 * b, *x1 = q1 + 7 * b;
                for (int j = 0; j < 6; j++) r = dmax(r, rc[j] = fabs(wrap_turn(x1[j] - x0[j])) / h);
            } else {
                for (int j = 0; j < 6; j++) rc[j] = 0.0;
            }
            top[8 * c + b] = r;
        }
    }
}

/* intervals._window_span: where in cell c (ends computed and not chosen, M_b of one sign at
 * both) M_b of branch b can take the other sign, each joint's margin δ_j moving at most L_j =
 * rate_safety × its fastest chord rate over the cell and its neighbours (far point computed, not
 * chosen: smooth_at). A window (M_b < 0 at
 * both ends) needs every δ_j ≥ 0: δ_j(t0) < 0 puts it after t0 + |δ_j(t0)|/L_j, δ_j(t1) < 0
 * before t1 − |δ_j(t1)|/L_j, and a negative reach or ψ term at both ends (their events are
 * grid points, so their signs hold over a cell) rules it out; a gap (M_b ≥ 0 at both) needs
 * one δ_j below 0: δ_j(t0) + δ_j(t1) < L_j h. Returns 1 with the span [*lo, *hi] to search
 * and the largest L_j in *lip, else 0. */
static int window_span(const double *prm, const Grid *g, const double *rate, int c, int b, double *lo, double *hi,
                       double *lip) {
    double skip = -prm[PRM_SKIP], t0 = g->t[c], t1 = g->t[c + 1], h = t1 - t0;
    double m0 = g->M[8 * c + b], m1 = g->M[8 * (c + 1) + b];
    const double *x0 = g->q + 56 * g->qi[c] + 7 * b, *x1 = g->q + 56 * g->qi[c + 1] + 7 * b;
    int left = c > 0 && smooth_at(g, c - 1, b, skip), right = c + 2 < g->n && smooth_at(g, c + 2, b, skip);
    double a = t0, e = t1, L = 0.0, j0 = INFINITY, j1 = INFINITY;
    int gap = 0;
    for (int j = 0; j < 6; j++) {
        double r = rate[48 * c + 6 * b + j];
        if (left) r = dmax(r, rate[48 * (c - 1) + 6 * b + j]);
        if (right) r = dmax(r, rate[48 * (c + 1) + 6 * b + j]);
        double Lj = prm[PRM_RATE] * r, d0 = jmargin(prm, j, x0[j]), d1 = jmargin(prm, j, x1[j]);
        L = dmax(L, Lj);
        j0 = dmin(j0, d0);
        j1 = dmin(j1, d1);
        if (m0 >= 0) {
            gap |= d0 + d1 < Lj * h;
            continue;
        }
        if (d0 < 0) a = Lj > 0.0 ? dmax(a, t0 - d0 / Lj) : INFINITY;
        if (d1 < 0) e = Lj > 0.0 ? dmin(e, t1 + d1 / Lj) : -INFINITY;
    }
    *lip = L;
    *lo = t0;
    *hi = t1;
    if (m0 >= 0) return gap;
    if (m0 < j0 && m1 < j1) return 0; /* the reach or ψ term below 0 at both ends */
    if (!(a <= e)) return 0;
    *lo = a;
    *hi = e;
    return 1;
}

/* intervals._hidden: the extrema of M_b between grid points that change its sign (the
 * first and last points, with one neighbour, mirrored: their window is their one cell) */
#define HIDDEN_LIP 8.0

static int hidden(const double *prm, const Pose *P, const Grid *g, Vec *out, const Bound *B) {
    int m = g->n;
    if (m < 2) return 1;
    for (int c = 0; c < m; c++) {
        int il = c > 0 ? c - 1 : 1, ir = c < m - 1 ? c + 1 : m - 2;
        double ta = g->t[c > 0 ? c - 1 : 0], tb = g->t[c < m - 1 ? c + 1 : m - 1];
        double hl = fabs(g->t[c] - g->t[il]), hr = fabs(g->t[ir] - g->t[c]);
        const double *Ml = g->M + 8 * il, *Mc = g->M + 8 * c, *Mr = g->M + 8 * ir;
        for (int b = 0; b < 8; b++) {
            double ml = Ml[b], mc = Mc[b], mr = Mr[b];
            double sign; /* a local extremum of M_b of the other feasibility's side first (no division) */
            if (mc < 0 && mc >= ml && mc >= mr) sign = 1.0;
            else if (mc >= 0 && mc <= ml && mc <= mr) sign = -1.0;
            else continue;
            if (!(isfinite(ml) && isfinite(mc) && isfinite(mr))) continue;
            /* how far M_b can get from mc within the window at the steeper of its slopes */
            double slope = dmax(fabs(mc - ml) / hl, fabs(mc - mr) / hr);
            if (!(fabs(mc) <= 2.0 * (slope * dmax(hl, hr)))) continue;
            if (B && (c == 0 || pruned(prm, g, c - 1, b, B)) && (c == m - 1 || pruned(prm, g, c, b, B))) continue;
            /* the search gives up where M_b, at HIDDEN_LIP × its steeper grid slope, cannot cross 0 */
            double x, lip = HIDDEN_LIP * slope;
            if (hidden_point(prm, P, ta, tb, b, sign, lip, &x) && !vec_push(out, x)) return 0;
        }
    }
    /* every cell whose ends have one feasibility, with every joint computed at both and no chosen
     * row, where M_b can take the other sign by the joints' rates (window_span): the extremum test
     * above reads M_b's own chords, which miss a window between two terms (a tent: one joint
     * leaving its limit while another reaches one) */
    double skip = -prm[PRM_SKIP], *rate = malloc((size_t)(m - 1) * 56 * sizeof(double)), *top = rate + 48 * (m - 1);
    if (!rate) return 0;
    cell_rates(g, skip, rate, top);
    int okay = 1;
    for (int c = 0; c + 1 < m && okay; c++) {
        double h = g->t[c + 1] - g->t[c];
        for (int b = 0; b < 8 && okay; b++) {
            double m0 = g->M[8 * c + b], m1 = g->M[8 * (c + 1) + b], lo, hi, lip, x;
            if (!(smooth_at(g, c, b, skip) && smooth_at(g, c + 1, b, skip)) || ((m0 >= 0) != (m1 >= 0)) || !(h > 0.0))
                continue;
            /* first the fastest joint's rate alone: a window (gap) needs (M0 + M1 ± L h)/2 ≥ 0 (< 0) */
            double r = top[8 * c + b];
            if (c > 0 && smooth_at(g, c - 1, b, skip)) r = dmax(r, top[8 * (c - 1) + b]);
            if (c + 2 < m && smooth_at(g, c + 2, b, skip)) r = dmax(r, top[8 * (c + 1) + b]);
            if ((m0 < 0 ? m0 + m1 : -(m0 + m1)) + prm[PRM_RATE] * r * h < 0.0) continue;
            if (!window_span(prm, g, rate, c, b, &lo, &hi, &lip)) continue;
            if (B && pruned(prm, g, c, b, B)) continue;
            if (hidden_point(prm, P, lo, hi, b, m0 < 0 ? 1.0 : -1.0, lip, &x)) okay = vec_push(out, x);
        }
    }
    free(rate);
    return okay;
}

/* M_br at q7 = t, and where ≥ 0 branch br's row (7) into row */
static double margin_row(const double *prm, const Pose *P, double t, int br, double *row) {
    double q[56], M[8];
    point(prm, P, t, 0, br, q, M);
    if (M[br] >= 0) memcpy(row, q + 7 * br, 7 * sizeof(double));
    return M[br];
}

/* the feasible end of the bracket between grid points i (feasible) and j (not) of branch br,
 * to |b − a| < end_tol, and its row into row (7): Illinois regula falsi on M_b from the grid's
 * values at both, bisection where M_b is not finite or two steps did not halve the bracket, and
 * a probe end_tol/2 across a secant point that moved its end by less than 1% of the bracket
 * (the secant has converged from one side). The reference, intervals._bisect, bisects: the
 * same change of sign. */
static double bisect_end(const double *prm, const Pose *P, const Grid *g, int i, int j, int br, double *row) {
    double tol = prm[PRM_END_TOL], a = g->t[i], b = g->t[j];
    double fa = g->M[8 * i + br], fb = g->M[8 * j + br];
    memcpy(row, g->q + 56 * g->qi[i] + 7 * br, 7 * sizeof(double));
    int side = 0;
    double w1 = INFINITY, w2 = INFINITY; /* the bracket's width one and two steps before */
    for (int it = 0; it < 200; it++) {
        double w = fabs(b - a);
        if (!(w >= tol)) break;
        double c = 0.5 * (a + b);
        int secant = !(w > 0.5 * w2) && isfinite(fa) && isfinite(fb) && fa > fb;
        w2 = w1;
        w1 = w;
        if (secant) c = clamp(b - fb * (b - a) / (fb - fa), dmin(a, b) + 0.25 * tol, dmax(a, b) - 0.25 * tol);
        double fc = margin_row(prm, P, c, br, row);
        if (fc >= 0) {
            int small = secant && fabs(c - a) < 0.01 * w;
            a = c;
            fa = fc;
            if (side == 1) fb *= 0.5;
            side = 1;
            if (small) { /* probe just across a */
                double p = a + (b > a ? 0.5 : -0.5) * tol, fp = margin_row(prm, P, p, br, row);
                if (fp >= 0) a = p, fa = fp;
                else b = p, fb = fp;
            }
        } else {
            int small = secant && fabs(c - b) < 0.01 * w;
            b = c;
            fb = fc;
            if (side == -1) fa *= 0.5;
            side = -1;
            if (small) { /* probe just across b */
                double p = b + (a > b ? 0.5 : -0.5) * tol, fp = margin_row(prm, P, p, br, row);
                if (fp >= 0) a = p, fa = fp;
                else b = p, fb = fp;
            }
        }
    }
    return a;
}

/* the scan: grid, refined; per-branch intervals iv[b] (pairs) with counts niv[b], and the row
 * (7) of branch b at each end in rows (iv's layout × 7) */
typedef struct {
    Grid g;
    double *iv, *rows;
    int niv[8], cap_iv;
} Scan;

static void scan_free(Scan *sc) {
    WORK = sc->g; /* back to the workspace, grown */
    free(sc->iv);
    sc->iv = sc->rows = NULL;
}

/* intervals._pole_rd: r = (r13, r23) = sin q2 (cos q1, sin q1) of branch b (s = +1) at x, and
 * its central difference d */
static void pole_rd(const double *prm, const Pose *P, double x, int b, double r[2], double d[2]) {
    double h = prm[PRM_POLE_STEP], v[3][2];
    for (int k = 0; k < 3; k++) {
        double q[56], M[8];
        point(prm, P, k == 0 ? x : k == 1 ? x + h : x - h, 1, b, q, M);
        const double *qb = q + 7 * b;
        double s2 = sin(qb[1]);
        v[k][0] = s2 * cos(qb[0]);
        v[k][1] = s2 * sin(qb[0]);
    }
    for (int i = 0; i < 2; i++) {
        r[i] = v[0][i];
        d[i] = (v[1][i] - v[2][i]) / (2.0 * h);
    }
}

/* intervals.shoulder_events: from every grid minimum of |q2| below near_pole along a curve
 * (e, ψ) (a shoulder branch live there), Gauss–Newton on r for the closest approach q7* of z3
 * to z1; q7* and q7* + (ε/k) tan(jπ/16), j = ±1…±7, into out (ε = |r|, k = |dr/dq7| there) */
/* the distance from 0 to the segment [u, v] of the plane */
static double segment_gap(const double *u, const double *v) {
    double d0 = v[0] - u[0], d1 = v[1] - u[1], dd = d0 * d0 + d1 * d1;
    double s = dd > 0.0 ? clamp(-(u[0] * d0 + u[1] * d1) / dd, 0.0, 1.0) : 0.0;
    return hypot(u[0] + s * d0, u[1] + s * d1);
}

/* |q2| of curve c's live shoulder branch (the flip s = +1 where it is live, else s = −1) at grid
 * point j, ∞ where neither is; its branch in *b */
static double curve_q2(const Grid *g, int j, int c, double skip, int *b) {
    const double *Mj = g->M + 8 * j;
    *b = Mj[2 * c] >= skip ? 2 * c : Mj[2 * c + 1] >= skip ? 2 * c + 1 : -1;
    return *b < 0 ? INFINITY : fabs(g->q[56 * g->qi[j] + 7 * *b + 1]);
}

static int shoulder_events(const double *prm, const Pose *P, const Grid *g, Vec *out) {
    double skip = -prm[PRM_SKIP], cont = prm[PRM_CONT];
    int m = g->n, iters = (int)prm[PRM_POLE_ITERS];
    for (int c = 0; c < 4; c++) {
        int b0 = 2 * c, bj[3];
        for (int i = 0; i < m; i++) {
            double a2[3], rv[3][2];
            a2[1] = curve_q2(g, i, c, skip, &bj[1]);
            if (!(a2[1] < prm[PRM_NEAR_POLE])) continue;
            a2[0] = i > 0 ? curve_q2(g, i - 1, c, skip, &bj[0]) : INFINITY;
            a2[2] = i + 1 < m ? curve_q2(g, i + 1, c, skip, &bj[2]) : INFINITY;
            if (a2[0] < a2[1] || a2[2] < a2[1]) continue;
            for (int k = 0; k <= 2; k++) { /* r = sin q2 (cos q1, sin q1), either flip */
                if (!isfinite(a2[k])) continue;
                const double *qj = g->q + 56 * g->qi[i + k - 1] + 7 * bj[k];
                double s2 = sin(qj[1]);
                rv[k][0] = s2 * cos(qj[0]);
                rv[k][1] = s2 * sin(qj[0]);
            }
            /* r's chords to the neighbours pass no nearer to 0 than 2 far: no event here */
            double gap = a2[1];
            for (int k = 0; k <= 2; k += 2)
                if (isfinite(a2[k])) gap = dmin(gap, segment_gap(rv[1], rv[k]));
            if (!(gap < 2.0 * prm[PRM_POLE_FAR])) continue;
            double lo = g->t[i > 0 ? i - 1 : 0], hi = g->t[i + 1 < m ? i + 1 : m - 1], x = g->t[i];
            double r[2], d[2];
            for (int it = 0; it < iters; it++) {
                pole_rd(prm, P, x, b0, r, d);
                double dd = d[0] * d[0] + d[1] * d[1];
                if (hypot(r[0], r[1]) < cont || !(dd > 0.0)) break;
                double xn = clamp(x - (r[0] * d[0] + r[1] * d[1]) / dd, lo, hi);
                int done = fabs(xn - x) <= 1e-15;
                x = xn;
                if (done) break;
            }
            pole_rd(prm, P, x, b0, r, d);
            double eps = hypot(r[0], r[1]), k = hypot(d[0], d[1]);
            if (!(eps < prm[PRM_POLE_FAR]) || !(k > 0.0)) continue;
            if (!vec_push(out, x)) return 0;
            double w = eps / k;
            if (w >= prm[PRM_POLE_MIN])
                for (int j = 1; j < 8; j++)
                    for (int sg = -1; sg <= 1; sg += 2) {
                        double y = x + sg * w * tan(j * PI / 16.0);
                        if (lo < y && y < hi && !vec_push(out, y)) return 0;
                    }
        }
    }
    return 1;
}

/* g and its central difference at x (intervals._elbow_gd) */
static int elbow_gd(const double *prm, const Pose *P, double x, int ie, double g[2], double d[2]) {
    double h = prm[PRM_POLE_STEP];
    Elbow E, Ep, Em;
    elbow_at(prm, P, x, ie, &E);
    elbow_at(prm, P, x + h, ie, &Ep);
    elbow_at(prm, P, x - h, ie, &Em);
    for (int i = 0; i < 2; i++) {
        g[i] = E.g[i];
        d[i] = (Ep.g[i] - Em.g[i]) / (2.0 * h);
    }
    return E.live;
}

/* intervals.elbow_events: for an arm whose q4 can reach the elbow's continuum (PRM_ELBOW),
 * from every grid minimum of |g| below near_elbow along an elbow (live there), Gauss–Newton
 * on g for its closest approach q7* to 0; q7* and q7* + (ε/k) tan(jπ/16), j = ±1…±7, into
 * out (ε = |g|, k = |dg/dq7| there): across that window the arm plane turns by π */
static int elbow_events(const double *prm, const Pose *P, const Grid *g, Vec *out) {
    if (!(prm[PRM_ELBOW] > 0.0)) return 1;
    int m = g->n, iters = (int)prm[PRM_POLE_ITERS];
    double *a = malloc((size_t)(m > 0 ? m : 1) * sizeof(double));
    if (!a) return 0;
    int okay = 1;
    for (int ie = 0; ie < 2 && okay; ie++) {
        for (int i = 0; i < m; i++) {
            Elbow E;
            elbow_at(prm, P, g->t[i], ie, &E);
            a[i] = E.live ? hypot(E.g[0], E.g[1]) : INFINITY;
        }
        for (int i = 0; i < m && okay; i++) {
            if (!(a[i] < prm[PRM_NEAR_ELBOW]) || (i > 0 && a[i - 1] < a[i]) || (i + 1 < m && a[i + 1] < a[i])) continue;
            double lo = g->t[i > 0 ? i - 1 : 0], hi = g->t[i + 1 < m ? i + 1 : m - 1], x = g->t[i];
            double r[2], d[2];
            for (int it = 0; it < iters; it++) {
                elbow_gd(prm, P, x, ie, r, d);
                double dd = d[0] * d[0] + d[1] * d[1];
                if (hypot(r[0], r[1]) < prm[PRM_ECONT] || !(dd > 0.0)) break;
                double xn = clamp(x - (r[0] * d[0] + r[1] * d[1]) / dd, lo, hi);
                int done = fabs(xn - x) <= 1e-15;
                x = xn;
                if (done) break;
            }
            int live = elbow_gd(prm, P, x, ie, r, d);
            double eps = hypot(r[0], r[1]), k = hypot(d[0], d[1]);
            if (!live || !(eps < prm[PRM_POLE_FAR]) || !(k > 0.0)) continue;
            okay = vec_push(out, x);
            double w = eps / k;
            if (w >= prm[PRM_POLE_MIN])
                for (int j = 1; j < 8 && okay; j++)
                    for (int sg = -1; sg <= 1 && okay; sg += 2) {
                        double y = x + sg * w * tan(j * PI / 16.0);
                        if (lo < y && y < hi) okay = vec_push(out, y);
                    }
        }
    }
    free(a);
    return okay;
}

/* 1 − |cos ψ| of both elbows at q7 = t (step 4; ≥ 0: an arm plane exists; NaN where
 * undefined) into f[2], by the quantities of point() that it needs */
static void psi_margins(const double *prm, const Pose *P, double t, double f[2]) {
    const double d3 = prm[0], a4 = prm[1], a5 = prm[2], d5 = prm[3], a7 = prm[4], K = prm[5], R4 = prm[6];
    double c7 = cos(t), s7 = sin(t), W[3], z6[3], h[3];
    for (int i = 0; i < 3; i++) {
        W[i] = P->P7[i] - a7 * (c7 * P->x7[i] - s7 * P->y7[i]);
        z6[i] = s7 * P->x7[i] + c7 * P->y7[i];
    }
    double r2 = dot(W, W), iwn = 1.0 / sqrt(r2), Wh[3] = {W[0] * iwn, W[1] * iwn, W[2] * iwn};
    cross(z6, Wh, h);
    double hn = sqrt(dot(h, h)), wz = dot(Wh, z6);
    double xs = snap((r2 - K) / (2.0 * R4), prm[PRM_SNAP]), sx = sqrt(1.0 - xs * xs);
    for (int ie = 0; ie < 2; ie++) {
        double sxe = ie == 0 ? sx : -sx, cf = prm[PRM_CPHI4], sf = prm[PRM_SPHI4];
        double c4 = cf * xs - sf * sxe, s4 = sf * xs + cf * sxe;
        double px = a4 + a5 * c4 - d5 * s4, pz = d3 + a5 * s4 + d5 * c4;
        double g1 = (px * c4 + pz * s4) * hn, c = -(-px * s4 + pz * c4) * wz / g1;
        f[ie] = isfinite(c) ? 1.0 - fabs(c) + prm[PRM_PLANE_TOL] / fabs(g1) : NAN;
    }
}

/* intervals.psi_events: in every cell where 1 − |cos ψ| of an elbow changes sign (a branch of
 * that elbow computed at one of its ends; for nearest, not pruned for all four), the ψ event
 * (the two arm planes meet; the joints move as √|q7 − event| next to it) by bisection to a
 * bracket below end_tol, its side where the plane exists, and the points event ± w (k/8)²,
 * k = 1…7, within the cell (w its width, uniform in √) into out */
static int psi_events(const double *prm, const Pose *P, const Grid *g, Vec *out, const Bound *B) {
    double skip = -prm[PRM_SKIP], tol = prm[PRM_END_TOL];
    int m = g->n, okay = 1;
    if (m < 2) return 1;
    double *f = malloc((size_t)m * 2 * sizeof(double));
    unsigned char *live = malloc((size_t)m);
    if (!f || !live) {
        free(f), free(live);
        return 0;
    }
    for (int i = 0; i < m; i++) {
        const double *Mi = g->M + 8 * i;
        live[i] = (Mi[0] >= skip || Mi[1] >= skip || Mi[2] >= skip || Mi[3] >= skip) |
                  (Mi[4] >= skip || Mi[5] >= skip || Mi[6] >= skip || Mi[7] >= skip) << 1;
    }
    for (int i = 0; i < m; i++) {
        int near = live[i] | (i > 0 ? live[i - 1] : 0) | (i + 1 < m ? live[i + 1] : 0);
        if (near) psi_margins(prm, P, g->t[i], f + 2 * i);
        else f[2 * i] = f[2 * i + 1] = NAN;
    }
    for (int ie = 0; ie < 2 && okay; ie++)
        for (int c = 0; c + 1 < m && okay; c++) {
            double f0 = f[2 * c + ie], f1 = f[2 * (c + 1) + ie];
            if (!((live[c] | live[c + 1]) >> ie & 1) || !isfinite(f0) || !isfinite(f1) || (f0 >= 0) == (f1 >= 0))
                continue;
            if (B) {
                int all = 1;
                for (int b = 4 * ie; b < 4 * ie + 4 && all; b++) all = pruned(prm, g, c, b, B);
                if (all) continue;
            }
            double a = g->t[c], b = g->t[c + 1], w = b - a, fx[2];
            for (int it = 0; it < 200 && fabs(b - a) >= tol; it++) {
                double x = 0.5 * (a + b);
                psi_margins(prm, P, x, fx);
                if ((fx[ie] >= 0) == (f0 >= 0)) a = x;
                else b = x;
            }
            double e = f0 >= 0 ? a : b;
            okay = vec_push(out, e);
            for (int k = 1; k < 8 && okay; k++)
                for (int sg = -1; sg <= 1 && okay; sg += 2) {
                    double y = e + sg * w * ((double)k / 8) * ((double)k / 8);
                    if (g->t[c] < y && y < g->t[c + 1]) okay = vec_push(out, y);
                }
        }
    free(f), free(live);
    return okay;
}

static int run_scan(const double *prm, const Pose *P, double a, double b, int n_grid, Scan *sc, Bound *B) {
    memset(sc, 0, sizeof(*sc));
    sc->g = WORK;
    sc->g.n = 0;
    memset(&WORK, 0, sizeof(WORK)); /* the scan owns it until scan_free */
    if (a > b) return 1;
    Vec extra = {0, 0, NULL};
    Vec pole = {0, 0, NULL};
    int okay = B ? build_grid_pruned(prm, P, a, b, n_grid, &sc->g, B) : build_grid(prm, P, a, b, n_grid, &sc->g);
    okay = okay && subdivide(prm, P, &sc->g, B, NULL, 0) && shoulder_events(prm, P, &sc->g, &pole) &&
           elbow_events(prm, P, &sc->g, &pole);
    /* the continua's points (the first n_cont of pole) are subdivided round once merged */
    int n_cont = pole.n;
    double *cont = okay && n_cont ? malloc((size_t)n_cont * sizeof(double)) : NULL;
    okay = okay && (!n_cont || cont) && psi_events(prm, P, &sc->g, &pole, B);
    if (okay && pole.n) {
        if (n_cont) {
            memcpy(cont, pole.v, (size_t)n_cont * sizeof(double));
            qsort(cont, n_cont, sizeof(double), cmp_double);
        }
        qsort(pole.v, pole.n, sizeof(double), cmp_double);
        okay = grid_merge(prm, P, &sc->g, pole.v, pole.n) && (!n_cont || subdivide(prm, P, &sc->g, B, cont, n_cont));
    }
    free(cont);
    free(pole.v);
    okay = okay && hidden(prm, P, &sc->g, &extra, B);
    if (okay && extra.n) {
        qsort(extra.v, extra.n, sizeof(double), cmp_double);
        okay = grid_merge(prm, P, &sc->g, extra.v, extra.n);
    }
    free(extra.v);
    if (!okay) return 0;
    const Grid *g = &sc->g;
    int runs = 0;
    for (int b = 0; b < 8; b++)
        for (int i = 0; i < g->n; i++) runs += g->M[8 * i + b] >= 0 && !(i > 0 && g->M[8 * (i - 1) + b] >= 0);
    sc->cap_iv = runs + 1;
    sc->iv = malloc((size_t)8 * sc->cap_iv * 2 * 8 * sizeof(double));
    if (!sc->iv) return 0;
    sc->rows = sc->iv + (size_t)8 * sc->cap_iv * 2;
    for (int b = 0; b < 8; b++) {
        double *iv = sc->iv + (size_t)2 * sc->cap_iv * b, *rows = sc->rows + (size_t)14 * sc->cap_iv * b;
        int n = 0, M = g->n;
        for (int i = 0; i < M; i++) {
            if (!(g->M[8 * i + b] >= 0) || (i > 0 && g->M[8 * (i - 1) + b] >= 0)) continue;
            int e = i;
            while (e + 1 < M && g->M[8 * (e + 1) + b] >= 0) e++;
            /* an end in a cell nearest has pruned stays on its feasible grid point */
            double *r0 = rows + 14 * n, *r1 = r0 + 7;
            if (i > 0 && !pruned(prm, g, i - 1, b, B)) {
                iv[2 * n] = bisect_end(prm, P, g, i, i - 1, b, r0);
            } else {
                iv[2 * n] = g->t[i];
                memcpy(r0, g->q + 56 * g->qi[i] + 7 * b, 7 * sizeof(double));
            }
            if (e < M - 1 && !pruned(prm, g, e, b, B)) {
                iv[2 * n + 1] = bisect_end(prm, P, g, e, e + 1, b, r1);
            } else {
                iv[2 * n + 1] = g->t[e];
                memcpy(r1, g->q + 56 * g->qi[e] + 7 * b, 7 * sizeof(double));
            }
            n++;
            i = e;
        }
        sc->niv[b] = n;
    }
    return 1;
}

/* ---------------------------------------------------------------- forward kinematics */

/* the product of the joint placements and Rz(q_j), then the tip placement: 3 × 4 */
static void fk(const double *prm, const double *q, double F[3][4]) {
    chain(prm, (const double(*)[4])(prm + PRM_PLACE), q, NULL, NULL, F);
}

static double rotation_defect(const double *T) {
    double d = 0.0;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            d = dmax(d, fabs(T[a] * T[b] + T[4 + a] * T[4 + b] + T[8 + a] * T[8 + b] - (a == b ? 1.0 : 0.0)));
    return d;
}

/* PandaIK._passes for one configuration: within the limits and FK within tolerance */
static int check_one(const double *prm, const double *T, const double *x, double defect) {
    for (int j = 0; j < 7; j++)
        if (!(x[j] >= prm[PRM_LO + j] && x[j] <= prm[PRM_HI + j])) return 0;
    double F[3][4];
    fk(prm, x, F);
    double e = 0.0, r = 0.0;
    for (int a = 0; a < 3; a++) {
        double dp = F[a][3] - T[4 * a + 3];
        e += dp * dp;
        for (int b = 0; b < 3; b++) r = dmax(r, fabs(F[a][b] - T[4 * a + b]));
    }
    double tol = prm[PRM_FK_TOL];
    return sqrt(e) <= tol + prm[PRM_GAIN_P] * defect && r <= tol + prm[PRM_GAIN_R] * defect;
}

/* ---------------------------------------------------------------- singular shoulder */

/* closed_form.shoulder_sum: q1 + q3 from R03 = R06 R36ᵀ */
static double shoulder_sum(const Pose *P, const double *q) {
    double c7 = cos(q[6]), s7 = sin(q[6]);
    double R06[3][3];
    for (int i = 0; i < 3; i++) {
        R06[i][0] = c7 * P->x7[i] - s7 * P->y7[i];
        R06[i][1] = -P->z7[i];
        R06[i][2] = s7 * P->x7[i] + c7 * P->y7[i];
    }
    /* R36 = Rx(π/2) Rz(q4) Ry(q5) Rz(q6) */
    double c4 = cos(q[3]), s4 = sin(q[3]), c5 = cos(q[4]), s5 = sin(q[4]), c6 = cos(q[5]), s6 = sin(q[5]);
    double Rz4[3][3] = {{c4, -s4, 0}, {s4, c4, 0}, {0, 0, 1}};
    double Ry5[3][3] = {{c5, 0, s5}, {0, 1, 0}, {-s5, 0, c5}};
    double Rz6[3][3] = {{c6, -s6, 0}, {s6, c6, 0}, {0, 0, 1}};
    double X[3][3] = {{1, 0, 0}, {0, 0, -1}, {0, 1, 0}}, Y[3][3], Z[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Y[i][j] = X[i][0] * Rz4[0][j] + X[i][1] * Rz4[1][j] + X[i][2] * Rz4[2][j];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) Z[i][j] = Y[i][0] * Ry5[0][j] + Y[i][1] * Ry5[1][j] + Y[i][2] * Ry5[2][j];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) X[i][j] = Z[i][0] * Rz6[0][j] + Z[i][1] * Rz6[1][j] + Z[i][2] * Rz6[2][j];
    double R03[2][2]; /* R06 · R36ᵀ, the upper-left 2 × 2 */
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++) R03[i][j] = R06[i][0] * X[j][0] + R06[i][1] * X[j][1] + R06[i][2] * X[j][2];
    return atan2(R03[1][0] - R03[0][1], R03[0][0] + R03[1][1]);
}

/* closed_form.split_shoulder: 1 with (q1, q3) written, 0 when no split fits the limits; nearest
 * to (r1, r3) in the norm w1 (q1 − r1)² + w3 (q3 − r3)² */
static int split_shoulder(const double *prm, double total, double r1, double r3, double w1, double w3, double *q1,
                          double *q3) {
    double lo1 = prm[PRM_LO], hi1 = prm[PRM_HI], lo3 = prm[PRM_LO + 2], hi3 = prm[PRM_HI + 2];
    if (!(w1 + w3 > 0.0)) w1 = w3 = 1.0;
    int found = 0;
    double best = 0.0;
    for (int k = -3; k <= 3; k++) {
        double t = total + TWO_PI * k;
        double a = dmax(lo1, t - hi3), b = dmin(hi1, t - lo3);
        if (a > b) continue;
        double x = dmin(dmax((w1 * r1 + w3 * (t - r3)) / (w1 + w3), a), b);
        double d = w1 * (x - r1) * (x - r1) + w3 * (t - x - r3) * (t - x - r3);
        if (!found || d < best) {
            best = d;
            *q1 = x;
            *q3 = t - x;
            found = 1;
        }
    }
    return found;
}

/* |sin q2| < split (PandaIK._split's test of a singular shoulder), sin computed only where it
 * can hold: on [2 split, π − 2 split] |sin q2| ≥ sin(2 split) > 1.27 split (sin is concave there) */
static inline int singular_q2(const double *prm, double q2) {
    double s = prm[PRM_SPLIT], a = fabs(q2);
    if (a >= 2.0 * s && a <= PI - 2.0 * s) return 0;
    return fabs(sin(q2)) < s;
}

static void clip_row(const double *prm, double *x) {
    for (int j = 0; j < 7; j++) x[j] = clamp(x[j], prm[PRM_LO + j], prm[PRM_HI + j]);
}

/* PandaIK._split for one clipped row: at |sin q2| < split re-split q1 + q3 nearest to
 * (qr[0], qr[2]) in the weights wt (to (0, 0) in the unit weights for NULL), kept when the
 * result passes check_one */
static void split_row(const double *prm, const Pose *P, const double *T, double defect, double *x, const double *qr,
                      const double *wt) {
    if (!singular_q2(prm, x[1])) return;
    double y[7], q1 = 0.0, q3 = 0.0;
    memcpy(y, x, sizeof(y));
    double r1 = qr ? qr[0] : 0.0, r3 = qr ? qr[2] : 0.0, w1 = wt ? wt[0] : 1.0, w3 = wt ? wt[2] : 1.0;
    if (!split_shoulder(prm, shoulder_sum(P, x), r1, r3, w1, w3, &q1, &q3)) return;
    y[0] = q1;
    y[2] = q3;
    if (check_one(prm, T, y, defect)) memcpy(x, y, sizeof(y));
}


/* ---------------------------------------------------------------- nearest */

static double dist2(const double *x, const double *qr, const double *wt);
static int split_shoulder(const double *prm, double total, double r1, double r3, double w1, double w3, double *q1,
                          double *q3);

/* PandaIK._free_nearest: on the elbow's continuum at q7 = t (branch br's elbow), the arm plane
 * of flip br & 1 whose clipped row, within the limits, is nearest to qr (free_grid planes,
 * then golden sections on the best one's two cells); 1 with x written when one passes
 * check_one, else 0 */
static double free_dist(const double *prm, const Pose *P, const Elbow *E, double psi, int is, const double *qr,
                        const double *wt, double *x) {
    double rows[14];
    plane_rows(prm, P, E, psi, rows);
    memcpy(x, rows + 7 * is, 7 * sizeof(double));
    double q1, q3; /* a singular shoulder too: its split nearest to qr */
    if (singular_q2(prm, x[1]) && split_shoulder(prm, x[0] + x[2], qr[0], qr[2], wt[0], wt[2], &q1, &q3))
        x[0] = q1, x[2] = q3;
    for (int j = 0; j < 6; j++)
        if (!(jmargin(prm, j, x[j]) >= 0)) return INFINITY;
    clip_row(prm, x);
    return dist2(x, qr, wt);
}

static int free_nearest(const double *prm, const Pose *P, const double *T, double defect, double t, int br,
                        const double *qr, const double *wt, double *x) {
    Elbow E;
    elbow_at(prm, P, t, br / 4, &E);
    if (!(hypot(E.g[0], E.g[1]) < prm[PRM_ECONT])) return 0;
    int n = (int)prm[PRM_FREE_GRID], iters = (int)prm[PRM_FREE_ITERS], k = -1, is = br & 1;
    double step = TWO_PI / n, best = INFINITY, y[7];
    for (int i = 0; i < n; i++) {
        double f = free_dist(prm, P, &E, -PI + step * i, is, qr, wt, y);
        if (f < best) best = f, k = i;
    }
    if (k < 0) return 0;
    double a = -PI + step * k - step, b = -PI + step * k + step;
    for (int it = 0; it < iters; it++) {
        double x1 = b - GOLD * (b - a), x2 = a + GOLD * (b - a);
        if (free_dist(prm, P, &E, x1, is, qr, wt, y) <= free_dist(prm, P, &E, x2, is, qr, wt, y)) b = x2;
        else a = x1;
    }
    double f = free_dist(prm, P, &E, 0.5 * (a + b), is, qr, wt, y);
    if (!(f <= best)) f = free_dist(prm, P, &E, -PI + step * k, is, qr, wt, y);
    if (!isfinite(f) || !check_one(prm, T, y, defect)) return 0;
    memcpy(x, y, sizeof(y));
    return 1;
}

static double dist2(const double *x, const double *qr, const double *wt) {
    double v = 0.0;
    for (int j = 0; j < 7; j++) v += wt[j] * (x[j] - qr[j]) * (x[j] - qr[j]);
    return v;
}

/* D_br(t) of the golden search: from the clipped branch, +∞ where infeasible */
static double dist_at(const double *prm, const Pose *P, double t, int br, const double *qr, const double *wt,
                      double *x) {
    double q[56], M[8];
    point(prm, P, t, 0, br, q, M);
    if (!(M[br] >= 0)) return INFINITY;
    memcpy(x, q + 7 * br, 7 * sizeof(double));
    clip_row(prm, x);
    return dist2(x, qr, wt);
}

static double dist_objective(const Objective *o, double t) {
    double x[7];
    return dist_at(o->prm, o->P, t, o->br, o->qr, o->wt, x);
}

/* PandaIK._golden_min for one search: the minimizer of D_br on [a, b] (Brent's method; the
 * reference takes golden sections). A search whose first DESCENT_AFTER steps are golden
 * sections moving towards one end E of the bracket (D falls towards E at every point, so far)
 * goes on by probes x_k = E + (x − E)/10^k (x its best point) while D falls, to the tolerance:
 * where a probe's D rises again the minimum lies between that probe and the point two before
 * (the lowest between them), which Brent's method then searches to the tolerance; else the
 * probe nearest E is the minimizer. Brent's golden sections would take ~40 steps down to E
 * (most searches over a partial cell at an interval's end do: D falls to the end, itself a
 * candidate); the probes take ~8 and find a turn at any scale above the tolerance: next to a
 * reach end D − D(E) ≈ α√s + βs (s = |x − E|) turns at s = (α/2β)² and is below D(E) on
 * s < 4 (α/2β)², which holds a probe or its neighbour. */
#define DESCENT_AFTER 5
#define DESCENT_RATIO 0.1

static double golden_dist(const double *prm, const Pose *P, double a, double b, int br, const double *qr,
                          const double *wt) {
    Objective o = {prm, P, br, 1.0, qr, wt, INFINITY};
    double fmin, xtol = dmin(prm[PRM_XTOL], 1e-6 * (b - a)); /* relative in the narrow cells round a shoulder event */
    int stopped;
    Descent run = {DESCENT_AFTER, a, b};
    double x = brent_min(dist_objective, &o, a, b, xtol, 100, NULL, &fmin, &stopped, &run);
    if (stopped != 2) return x;
    double end = run.a == a ? a : b, far = run.a == a ? run.b : run.a, s = fabs(x - end), fx = fmin;
    double sgn = x > end ? 1.0 : -1.0;
    for (s *= DESCENT_RATIO; s >= xtol; s *= DESCENT_RATIO) {
        double p = end + sgn * s, fp = dist_objective(&o, p);
        if (fp <= fx) { /* still falling towards the end */
            far = x, x = p, fx = fp;
            continue;
        }
        double y = brent_min(dist_objective, &o, dmin(p, far), dmax(p, far), xtol, 100, NULL, &fmin, &stopped, NULL);
        return fmin <= fx ? y : x;
    }
    return x;
}

typedef struct {
    double bound, a, b;
    int br;
} Search;

static int cmp_search(const void *x, const void *y) {
    const Search *u = x, *v = y;
    return (u->bound > v->bound) - (u->bound < v->bound);
}

typedef struct {
    double d, t;
    int br;
    double q[7];
} Cand;

/* the NKEEP nearest candidates so far, sorted by D (the first that passes check_one is the
 * answer: a candidate that fails it gives way to the next) */
#define NKEEP 8
typedef struct {
    int n;
    double d; /* the smallest D (∞ when none) */
    Cand c[NKEEP];
} Best;

static void consider(Best *best, double d, double t, int br, const double *q) {
    if (!(d < INFINITY)) return;
    int k = best->n < NKEEP ? best->n : NKEEP - 1;
    if (best->n == NKEEP && !(d < best->c[k].d)) return;
    while (k > 0 && best->c[k - 1].d > d) {
        best->c[k] = best->c[k - 1];
        k--;
    }
    best->c[k].d = d;
    best->c[k].t = t;
    best->c[k].br = br;
    memcpy(best->c[k].q, q, 7 * sizeof(double));
    if (best->n < NKEEP) best->n++;
    best->d = best->c[0].d;
}

static int is_pose(const double *T, double tol);

/* PandaIK._nearest, within the q7 window [w0, w1] when restricted. With pose_tol ≥ 0, T is
 * first tested as a rigid transform (is_pose) and q_ref for finite entries within ±q_bound.
 * Returns 0 (q_out (7), info = branch, q7, D), 1 when there is no solution (in the
 * window), 3 when the answer fails check_one (q_out holds it), -1 out of memory, -2 when
 * T fails its test, -3 when q_ref does (the caller reports them). */
int panda_nearest(const double *prm, const double *T, const double *qr, const double *wt, int n_grid, double w0,
                  double w1, int restricted, double pose_tol, double q_bound, double *q_out, double *info) {
    if (pose_tol >= 0) {
        if (!is_pose(T, pose_tol)) return -2;
        for (int j = 0; j < 7; j++)
            if (!(fabs(qr[j]) <= q_bound)) return -3;
    }
    Pose P;
    flange(prm, T, &P);
    double defect = rotation_defect(T);
    double lo7 = prm[PRM_LO + 6], hi7 = prm[PRM_HI + 6];
    Best best = {0, INFINITY, {{0}}};
    double r7 = qr[6], t_ref = clamp(r7, lo7, hi7);
    double a = lo7, b = hi7;
    if (restricted) {
        a = dmax(a, w0);
        b = dmin(b, w1);
    }
    int have_ref = 0;
    if (!restricted || (w0 <= t_ref && t_ref <= w1)) {
        double q[56], M[8];
        point(prm, &P, t_ref, 0, -1, q, M);
        for (int br = 0; br < 8; br++) {
            if (!(M[br] >= 0)) continue;
            double x[7];
            memcpy(x, q + 7 * br, sizeof(x));
            clip_row(prm, x);
            split_row(prm, &P, T, defect, x, qr, wt);
            consider(&best, dist2(x, qr, wt), t_ref, br, x);
            have_ref = 1;
        }
    }
    if (have_ref && wt[6] > 0) {
        double r = sqrt(best.d / wt[6]) * (1 + 1e-9) + 1e-12;
        a = dmax(a, r7 - r);
        b = dmin(b, r7 + r);
    }
    Scan sc;
    Bound bound = {qr, wt, best.d, 0};
    if (!run_scan(prm, &P, a, b, n_grid, &sc, &bound)) {
        scan_free(&sc);
        return -1;
    }
    const Grid *g = &sc.g;
    int status = 0, M = g->n;
    Search *ss = NULL;
    int ns = 0, cap = 0;
    for (int br = 0; br < 8 && status == 0; br++) {
        int niv = sc.niv[br];
        if (!niv) continue;
        const double *iv = sc.iv + (size_t)2 * sc.cap_iv * br, *rows = sc.rows + (size_t)14 * sc.cap_iv * br;
        /* the interval ends (their rows from the scan), then the grid's feasible points */
        for (int k = 0; k < niv; k++)
            for (int e = 0; e < 2; e++) {
                double x[7];
                memcpy(x, rows + 7 * (2 * k + e), sizeof(x));
                clip_row(prm, x);
                /* a singular shoulder split as the answer will be (an end at a limit) */
                split_row(prm, &P, T, defect, x, qr, wt);
                consider(&best, dist2(x, qr, wt), iv[2 * k + e], br, x);
            }
        int kk = 0;
        double dprev = INFINITY, dcur = INFINITY;
        for (int i = 0; i <= M; i++) {
            double dnext = INFINITY;
            if (i < M && g->M[8 * i + br] >= 0) {
                double x[7], dc = 0.0;
                const double *row = g->q + 56 * g->qi[i] + 7 * br;
                dnext = 0.0; /* from the unclipped angles, as the reference's grid; dc from the clipped */
                for (int j = 0; j < 7; j++) {
                    x[j] = clamp(row[j], prm[PRM_LO + j], prm[PRM_HI + j]);
                    dnext += wt[j] * (row[j] - qr[j]) * (row[j] - qr[j]);
                    dc += wt[j] * (x[j] - qr[j]) * (x[j] - qr[j]);
                }
                consider(&best, dc, g->t[i], br, x);
                if (singular_q2(prm, x[1])) { /* a shoulder event, split as the answer will be */
                    split_row(prm, &P, T, defect, x, qr, wt);
                    consider(&best, dist2(x, qr, wt), g->t[i], br, x);
                }
                if (prm[PRM_ELBOW] > 0.0 && free_nearest(prm, &P, T, defect, g->t[i], br, qr, wt, x))
                    consider(&best, dist2(x, qr, wt), g->t[i], br, x);
            }
            /* at grid point c = i − 1 inside an interval: a local minimum of D along the
             * branch is searched over its two cells; a run's first (last) point that is not
             * one, over the partial cell back to (on to) the interval's end, where the branch
             * may turn faster than the grid resolves (a reach end moves its joints as √) */
            int c = i - 1;
            if (c >= 0 && isfinite(dcur)) {
                double th = g->t[c];
                while (kk < niv && iv[2 * kk + 1] < th) kk++;
                if (kk < niv && iv[2 * kk] <= th && iv[2 * kk + 1] > iv[2 * kk]) {
                    double s0 = iv[2 * kk], s1 = iv[2 * kk + 1], lo[2], hi[2], lb[2];
                    int n_new = 0;
                    if (dcur <= dprev && dcur <= dnext) {
                        lo[0] = dmax(s0, g->t[c > 0 ? c - 1 : 0]);
                        hi[0] = dmin(s1, g->t[c + 1 < M ? c + 1 : M - 1]);
                        lb[0] = cells_bound(prm, g, lo[0] < th ? c - 1 : c, hi[0] > th ? c + 1 : c, br, &bound);
                        n_new = hi[0] > lo[0];
                    } else {
                        if (!isfinite(dprev) && s0 < th) {
                            lo[n_new] = s0, hi[n_new] = th;
                            lb[n_new++] = cells_bound(prm, g, c - 1, c, br, &bound);
                        }
                        if (!isfinite(dnext) && th < s1) {
                            lo[n_new] = th, hi[n_new] = s1;
                            lb[n_new++] = cells_bound(prm, g, c, c + 1, br, &bound);
                        }
                    }
                    for (int k = 0; k < n_new; k++) {
                        if (ns == cap) {
                            cap = cap ? 2 * cap : 32;
                            Search *p = realloc(ss, (size_t)cap * sizeof(Search));
                            if (!p) {
                                status = -1;
                                break;
                            }
                            ss = p;
                        }
                        ss[ns].bound = lb[k] * (1.0 - 1e-9) - 1e-12;
                        ss[ns].a = lo[k];
                        ss[ns].b = hi[k];
                        ss[ns].br = br;
                        ns++;
                    }
                    if (status) break;
                }
            }
            dprev = dcur;
            dcur = dnext;
        }
    }
    if (status == 0) {
        qsort(ss, ns, sizeof(Search), cmp_search);
        for (int i = 0; i < ns; i++) {
            /* sorted by a lower bound of D over the bracket: no later search can win */
            if (ss[i].bound > best.d) break;
            double x[7];
            double t = golden_dist(prm, &P, ss[i].a, ss[i].b, ss[i].br, qr, wt);
            double d = dist_at(prm, &P, t, ss[i].br, qr, wt, x);
            if (isfinite(d)) consider(&best, d, t, ss[i].br, x);
        }
        if (best.n == 0) {
            status = 1;
        } else {
            status = 3; /* unless a candidate passes check_one, nearest first (q_out then the nearest) */
            for (int k = 0; k < best.n && status == 3; k++) {
                double x[7];
                memcpy(x, best.c[k].q, sizeof(x));
                clip_row(prm, x);
                split_row(prm, &P, T, defect, x, qr, wt);
                int ok = check_one(prm, T, x, defect);
                if (ok || k == 0) {
                    memcpy(q_out, x, sizeof(x));
                    info[0] = best.c[k].br;
                    info[1] = best.c[k].t;
                    info[2] = dist2(x, qr, wt);
                }
                if (ok) status = 0;
            }
        }
    }
    free(ss);
    scan_free(&sc);
    return status;
}

/* ---------------------------------------------------------------- entry points */

/* the eight branches and margins at n values q7 (every angle computed): q (n × 56), M (n × 8);
 * R7 (n or 1 × 9, row-major) and P7 (n or 1 × 3) the joint-7 frames */
void panda_eval(const double *prm, const double *R7, const double *P7, int n, const double *q7, int per_pose,
                double *q, double *M) {
    for (int k = 0; k < n; k++) {
        const double *R = per_pose ? R7 + 9 * k : R7, *p = per_pose ? P7 + 3 * k : P7;
        Pose P;
        for (int i = 0; i < 3; i++) {
            P.x7[i] = R[3 * i];
            P.y7[i] = R[3 * i + 1];
            P.z7[i] = R[3 * i + 2];
            P.P7[i] = p[i];
        }
        point(prm, &P, q7[k], 1, -1, q + 56 * k, M + 8 * k);
    }
}

/* PandaIK.scan's intervals for pose T within [a, b]: iv (8 × cap × 2), counts n_iv (8).
 * Returns 0, -2 when cap is too small (n_iv then holds the counts), -1 out of memory, -3
 * when pose_tol ≥ 0 and T fails is_pose at that tolerance. */
/* intervals.Scan.approximate: a cell of the final grid with branch b computed at both ends and a
 * chosen row at one (its window search passed over) */
static int passed_over(const double *prm, const Grid *g) {
    double skip = -prm[PRM_SKIP];
    int out = 0;
    for (int c = 0; c + 1 < g->n && !out; c++)
        for (int b = 0; b < 8 && !out; b++)
            out = g->M[8 * c + b] >= skip && g->M[8 * (c + 1) + b] >= skip &&
                  !(smooth_at(g, c, b, skip) && smooth_at(g, c + 1, b, skip));
    return out;
}

/* the scan's intervals: status 0, or 1 when approximate (passed_over), −1 out of memory, −2 when
 * a branch has more than cap intervals (n_iv says how many), −3 when T is not a pose at pose_tol */
int panda_scan(const double *prm, const double *T, double a, double b, int n_grid, double pose_tol, int cap,
               double *iv, int *n_iv) {
    if (pose_tol >= 0 && !is_pose(T, pose_tol)) return -3;
    Pose P;
    flange(prm, T, &P);
    Scan sc;
    if (!run_scan(prm, &P, a, b, n_grid, &sc, NULL)) {
        scan_free(&sc);
        return -1;
    }
    int status = 0;
    for (int br = 0; br < 8; br++) {
        n_iv[br] = sc.niv[br];
        if (sc.niv[br] > cap) status = -2;
    }
    if (status == 0) {
        for (int br = 0; br < 8; br++)
            memcpy(iv + (size_t)2 * cap * br, sc.iv + (size_t)2 * sc.cap_iv * br, (size_t)2 * sc.niv[br] * sizeof(double));
        status = passed_over(prm, &sc.g);
    }
    scan_free(&sc);
    return status;
}

/* the rigid-transform test of planner._checks.as_pose (finite entries, |R| ≤ 1 + tol,
 * |RᵀR − I| ≤ tol, det R > 0, last row (0, 0, 0, 1)) */
static int is_pose(const double *T, double tol) {
    for (int i = 0; i < 16; i++)
        if (!isfinite(T[i])) return 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            if (!(fabs(T[4 * i + j]) <= 1.0 + tol)) return 0;
    if (!(rotation_defect(T) <= tol)) return 0;
    double det = T[0] * (T[5] * T[10] - T[6] * T[9]) - T[1] * (T[4] * T[10] - T[6] * T[8]) +
                 T[2] * (T[4] * T[9] - T[5] * T[8]);
    if (!(det > 0)) return 0;
    return fabs(T[12]) <= tol && fabs(T[13]) <= tol && fabs(T[14]) <= tol && fabs(T[15] - 1.0) <= tol;
}

/* PandaIK.solve: the feasible solutions at q7, clipped, singular shoulders split nearest to
 * q1 = q3 = 0, repeats removed, into q (8 × 7); returns their count, -1 when T is not a
 * rigid transform (tested here with pose_tol; the caller reports it), -3 when one fails
 * check_one (q holds the rows; the caller reports it) */
int panda_solve(const double *prm, const double *T, double pose_tol, double t, double *q) {
    if (pose_tol >= 0 && !is_pose(T, pose_tol)) return -1;
    if (!(prm[PRM_LO + 6] <= t && t <= prm[PRM_HI + 6])) return 0;
    Pose P;
    flange(prm, T, &P);
    double all[56], M[8], defect = rotation_defect(T);
    point(prm, &P, t, 0, -1, all, M);
    int k = 0, bad = 0;
    for (int b = 0; b < 8; b++) {
        if (!(M[b] >= 0)) continue;
        double *x = q + 7 * k;
        memcpy(x, all + 7 * b, 7 * sizeof(double));
        clip_row(prm, x);
        split_row(prm, &P, T, defect, x, NULL, NULL);
        int dup = 0;
        for (int i = 0; i < k && !dup; i++) {
            double dev = 0.0;
            for (int j = 0; j < 7; j++) dev = dmax(dev, fabs(x[j] - q[7 * i + j]));
            dup = dev <= 1e-12;
        }
        if (dup) continue;
        bad |= !check_one(prm, T, x, defect);
        k++;
    }
    return bad ? -3 - k : k;
}

/* PandaIK.solve_batch: all eight branches for poses Ts (n × 16) at q7s (n), clipped, NaN
 * where not ok; ok (n × 8) feasible and passing check_one */
void panda_solve_batch(const double *prm, int n, const double *Ts, const double *q7s, double *q, unsigned char *ok) {
    double lo7 = prm[PRM_LO + 6], hi7 = prm[PRM_HI + 6];
    for (int i = 0; i < n; i++) {
        const double *T = Ts + 16 * i;
        double *qi = q + 56 * i, M[8];
        unsigned char *oki = ok + 8 * i;
        double t = q7s[i];
        int in7 = lo7 <= t && t <= hi7;
        Pose P;
        flange(prm, T, &P);
        point(prm, &P, t, 0, -1, qi, M);
        double defect = rotation_defect(T);
        for (int b = 0; b < 8; b++) {
            double *x = qi + 7 * b;
            int good = in7 && M[b] >= 0;
            if (good) {
                clip_row(prm, x);
                good = check_one(prm, T, x, defect);
            }
            oki[b] = (unsigned char)good;
            if (!good)
                for (int j = 0; j < 7; j++) x[j] = NAN;
        }
    }
}

/* forward kinematics of n configurations q (n × 7) into F (n × 16) */
void panda_fk(const double *prm, int n, const double *q, double *F) {
    for (int i = 0; i < n; i++) {
        double A[3][4];
        fk(prm, q + 7 * i, A);
        double *Fi = F + 16 * i;
        memcpy(Fi, A, sizeof(A));
        Fi[12] = Fi[13] = Fi[14] = 0.0;
        Fi[15] = 1.0;
    }
}

/* PandaIK._passes: ok (n × k) for Q (n × k × 7) against poses Ts (n × 16) */
void panda_verify(const double *prm, int n, int k, const double *Ts, const double *Q, unsigned char *ok) {
    for (int i = 0; i < n; i++) {
        double defect = rotation_defect(Ts + 16 * i);
        for (int j = 0; j < k; j++) ok[k * i + j] = (unsigned char)check_one(prm, Ts + 16 * i, Q + 7 * (k * i + j), defect);
    }
}

/* fast_atan2 elementwise (for the tests): out (n) from y, x (n) */
void panda_atan2(int n, const double *y, const double *x, double *out) {
    for (int i = 0; i < n; i++) out[i] = fast_atan2(y[i], x[i]);
}

int panda_prm_size(void) { return PRM_SIZE; }

/* the q7 values point() has computed on the calling thread so far (a work counter) */
long panda_evaluations(void) { return EVALUATIONS; }
