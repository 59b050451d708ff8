/* SrsIK (planner/ik/srs) compiled: the closed form of an SRS arm in the arm angle psi, its
   feasible psi intervals, the nearest solution and the forward-kinematics check.

   The same algorithm as the NumPy reference (arm_angle.py: ArmAngleForm.setup/angles/
   derivatives, intervals.py, search.py, solver.py: _fk/_passes); the tests hold the two
   together. Layouts: Arm and Pose below are arrays of doubles filled by native.py.

   Per pose (Shimizu et al. 2008, Sec. 3): R03(psi) = A_s sin psi + B_s cos psi + C_s and
   R47(psi) = A_w sin psi + B_w cos psi + C_w; every joint angle is atan2 of "value triples"
   v_k(psi) = V[k][0] sin psi + V[k][1] cos psi + V[k][2] (10 per elbow sign).
   Branch b = 4 i4 + 2 i2 + i6, GC = +1 for i = 0. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979311600
#define TWO_PI 6.28318530717958623200
#define LIMIT_TOL 1e-10
#define CUT_SLACK (0.5 * LIMIT_TOL) /* intervals.CUT_SLACK: the cuts and the cell test */
#define STRETCH_SNAP 1e-14    /* 1 - |reach| below this: theta4 exactly at the double root */
#define SLACK_GAIN 4.0        /* tau = this times theta4's uncertainty (arm_angle.py _SLACK_GAIN) */
#define MISFIT_CAP 1e-2       /* the most extra slack of an outer angle on a misfit arm */
#define TAU_MARGIN 1.05       /* the test and the wrap cut allow this times tau (arm_angle.py) */
#define ALIGNED2 1e-6          /* (1e-3)^2: |sin(theta_mid - phi)| below 1e-3 */
#define MAX_PTS 128            /* cut points per elbow sign: 48 roots + 2 ends */
#define MAX_IV 64              /* intervals per branch */
#define MAX_SAMPLES 700        /* nearest: grid + refinement points */
#define DIRECT_SIN 1e-11      /* |sin(theta_mid - phi)| below this: an aligned family member is built directly */

typedef struct {
    double S[3], W0[3], Minv[16];
    double w4[3], p4[3], pe[3];
    double K0, rho4, delta4;
    double phi[2];
    double left[10][3], right[10][3];
    double om[7][3];
    double lower[7], upper[7];
    double placeR[7][9], placet[7][3], axes[7][3], tipR[9], tipt[3];
    double fk_tol, gain_p, gain_r;
    double grid_n, newton_iters, refine_gap, family_gap, refine_floor;
    double reach_tol; /* |K/rho4| <= 1 + this is within reach (the arm's reach margin) */
    double reach_unc; /* how well a pose fixes K/rho4 (ArmAngleForm.reach_unc) */
    double misfit_slack; /* near aligned axes, the outer angles' extra slack times sigma */
} Arm;

typedef struct {
    double T[16];
    double valid, exists, reach, defect;
    double tau; /* the pose's widening of the limits near the stretched elbow (ArmAngleForm.setup) */
    double theta4[2];
    double V[2][10][3];
    double X[2][2][3][9]; /* [elbow][shoulder, wrist][A, B, C][3x3 row-major] */
} Pose;

int srs_sizes(int *out) {
    out[0] = (int)(sizeof(Arm) / sizeof(double));
    out[1] = (int)(sizeof(Pose) / sizeof(double));
    return 0;
}

/* ---- small linear algebra (3x3 row-major) ---------------------------------------- */
static void mm(const double *A, const double *B, double *C) {
    double t[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
    memcpy(C, t, sizeof t);
}
static void mtm(const double *A, const double *B, double *C) { /* C = A^T B */
    double t[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            t[3 * i + j] = A[i] * B[j] + A[3 + i] * B[3 + j] + A[6 + i] * B[6 + j];
    memcpy(C, t, sizeof t);
}
static void mv(const double *A, const double *x, double *y) {
    double t[3];
    for (int i = 0; i < 3; i++) t[i] = A[3 * i] * x[0] + A[3 * i + 1] * x[1] + A[3 * i + 2] * x[2];
    memcpy(y, t, sizeof t);
}
static double dot(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void cross(const double *a, const double *b, double *c) {
    double t[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(c, t, sizeof t);
}
static void skew(const double *u, double *K) {
    K[0] = 0; K[1] = -u[2]; K[2] = u[1];
    K[3] = u[2]; K[4] = 0; K[5] = -u[0];
    K[6] = -u[1]; K[7] = u[0]; K[8] = 0;
}
/* R(w, t) = I + sin t [w]x + (1 - cos t) [w]x^2 */
static void rotation(const double *w, double t, double *R) {
    double K[9], K2[9], s = sin(t), c = 1.0 - cos(t);
    skew(w, K);
    mm(K, K, K2);
    for (int i = 0; i < 9; i++) R[i] = s * K[i] + c * K2[i];
    R[0] += 1.0; R[4] += 1.0; R[8] += 1.0;
}
static double angle_about(const double *axis, const double *x, const double *y) {
    double c[3];
    cross(x, y, c);
    return atan2(dot(c, axis), dot(x, y) - dot(x, axis) * dot(y, axis));
}
static double clip(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }
/* base + mod(x - base, 2 pi) as numpy computes it for x - base in [-4 pi, 4 pi] */
static double wrap(double x, double base) {
    double d = x - base;
    if (d < 0.0 || d >= TWO_PI) {
        d = fmod(d, TWO_PI);
        if (d < 0.0) d += TWO_PI;
    }
    return base + d;
}

/* ---- per pose ---------------------------------------------------------------------- */
static int not_rigid(const double *T, double *defect) {
    for (int i = 0; i < 16; i++)
        if (!isfinite(T[i])) return 1;
    double R[9] = {T[0], T[1], T[2], T[4], T[5], T[6], T[8], T[9], T[10]}, G[9], g = 0.0;
    mtm(R, R, G);
    for (int i = 0; i < 9; i++) {
        double e = fabs(G[i] - ((i % 4) == 0 ? 1.0 : 0.0));
        if (e > g) g = e;
    }
    double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                 R[2] * (R[3] * R[7] - R[4] * R[6]);
    double last = fmax(fmax(fabs(T[12]), fabs(T[13])), fmax(fabs(T[14]), fabs(T[15] - 1.0)));
    *defect = g;
    return !(g <= 1e-6) || !(det > 0.0) || !(last <= 1e-6);
}

static void least_rotation(const double *x0, const double *y0, double *R) {
    double x[3], y[3], v[3], K[9], K2[9];
    double nx = sqrt(dot(x0, x0)), ny = sqrt(dot(y0, y0));
    for (int i = 0; i < 3; i++) x[i] = x0[i] / nx, y[i] = y0[i] / ny;
    cross(x, y, v);
    double c = dot(x, y);
    skew(v, K);
    mm(K, K, K2);
    for (int i = 0; i < 9; i++) R[i] = K[i] + K2[i] / (1.0 + c);
    R[0] += 1.0; R[4] += 1.0; R[8] += 1.0;
}

/* R03 at theta3 = 0: R(w1, t1) R(w2, t2) v4 = w (subproblem 2, gamma >= 0) */
static void reference(const Arm *a, const double *v4, const double *w, double *R0) {
    const double *w1 = a->om[0], *w2 = a->om[1];
    double w12[3], z[3], R1[9], R2[9];
    cross(w1, w2, w12);
    double alpha = dot(w, w1), beta = dot(v4, w2), ww = dot(w, w);
    double g2 = ww - alpha * alpha - beta * beta;
    double gamma = sqrt(fmax(g2, 0.0));
    for (int i = 0; i < 3; i++) z[i] = alpha * w1[i] + beta * w2[i] + gamma * w12[i];
    double t2 = angle_about(w2, v4, z), t1 = angle_about(w1, z, w);
    if (g2 < -1e-12 * fmax(ww, 1e-300)) {
        least_rotation(v4, w, R0);
        return;
    }
    rotation(w1, t1, R1);
    rotation(w2, t2, R2);
    mm(R1, R2, R0);
}

static int setup(const Arm *a, Pose *p, const double *T) {
    if (p->valid != 0.0 && memcmp(p->T, T, sizeof p->T) == 0) return 0;
    double defect;
    if (not_rigid(T, &defect)) return -1;
    memcpy(p->T, T, sizeof p->T);
    p->defect = defect;
    double G[16];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0.0;
            for (int k = 0; k < 4; k++) s += T[4 * i + k] * a->Minv[4 * k + j];
            G[4 * i + j] = s;
        }
    double GR[9] = {G[0], G[1], G[2], G[4], G[5], G[6], G[8], G[9], G[10]};
    double W[3], w[3];
    mv(GR, a->W0, W);
    W[0] += G[3]; W[1] += G[7]; W[2] += G[11];
    for (int i = 0; i < 3; i++) w[i] = W[i] - a->S[i];
    double d2 = dot(w, w);
    double reach = (a->K0 - 0.5 * d2) / a->rho4;
    p->reach = reach;
    p->exists = fabs(reach) <= 1.0 + a->reach_tol;
    double half = acos(clip(reach, -1.0, 1.0));
    if (1.0 - fabs(reach) <= STRETCH_SNAP) half = reach > 0 ? 0.0 : PI; /* the elbow stretched or folded */
    p->theta4[0] = a->delta4 + half;
    p->theta4[1] = a->delta4 - half;
    double rc = clip(reach, -1.0, 1.0), sin4 = sqrt(fmax(1.0 - rc * rc, 0.0));
    double s0 = sqrt(2.0 * STRETCH_SNAP);
    p->tau = SLACK_GAIN * (a->reach_unc / fmax(sin4, sqrt(2.0 * a->reach_unc)) + clip(4.0 * s0 - sin4, 0.0, 2.0 * s0));
    double nu = sqrt(fmax(d2, 1e-300)), u[3] = {w[0] / nu, w[1] / nu, w[2] / nu};
    double K[9], K2[9], uu[9];
    skew(u, K);
    mm(K, K, K2);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) uu[3 * i + j] = u[i] * u[j];
    for (int e = 0; e < 2; e++) {
        double R4[9], v4[3], R0[9];
        rotation(a->w4, p->theta4[e], R4);
        mv(R4, a->pe, v4);
        for (int i = 0; i < 3; i++) v4[i] += a->p4[i] - a->S[i];
        reference(a, v4, w, R0);
        double *As = p->X[e][0][0], *Bs = p->X[e][0][1], *Cs = p->X[e][0][2];
        mm(K, R0, As);
        mm(K2, R0, Bs);
        for (int i = 0; i < 9; i++) Bs[i] = -Bs[i];
        mm(uu, R0, Cs);
        for (int x = 0; x < 3; x++) { /* X_w = R4^T X_s^T GR */
            double XT[9], M[9];
            const double *X = p->X[e][0][x];
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++) XT[3 * i + j] = X[3 * j + i];
            mtm(R4, XT, M);
            mm(M, GR, p->X[e][1][x]);
        }
        for (int k = 0; k < 10; k++) {
            const double *l = a->left[k], *r = a->right[k];
            for (int x = 0; x < 3; x++) {
                const double *X = p->X[e][k < 5 ? 0 : 1][x];
                double Xr[3];
                mv(X, r, Xr);
                p->V[e][k][x] = dot(l, Xr);
            }
        }
    }
    p->valid = 1.0;
    return 0;
}

/* ---- per arm angle ----------------------------------------------------------------- */
static void values_at(const Pose *p, int e, double s, double c, double *v) {
    for (int k = 0; k < 10; k++) v[k] = p->V[e][k][0] * s + p->V[e][k][1] * c + p->V[e][k][2];
}

static double below_lower(double th, double lower, double slack) {
    return th - TWO_PI >= lower - slack ? th - TWO_PI : th;
}

/* theta_last of R(A, first) R(B, mid) R(C, last) = R given first and Rb = R(B, mid): the
   angle about C of the residual rotation (R(A, first) Rb)^T R (subproblem 1 on m = B x C) */
static double residual_last(const double *A, const double *B, const double *Cc, const double *R, double first,
                            const double *Rb) {
    double m3[3], Ra[9], Rab[9], Rr[9], Rm[3], cm[3];
    cross(B, Cc, m3);
    rotation(A, first, Ra);
    mm(Ra, Rb, Rab);
    mtm(Rab, R, Rr);
    mv(Rr, m3, Rm);
    cross(m3, Rm, cm);
    return atan2(dot(cm, Cc), dot(Rm, m3));
}

/* the outer angles of triple t of branch q (7,) where its outer axes are nearly aligned
   (ArmAngleForm._near_aligned): in place */
static void near_aligned(const Arm *a, const Pose *p, int e, int t, double s, double c, double *q) {
    const double *A = a->om[t ? 4 : 0], *B = a->om[t ? 5 : 1], *Cc = a->om[t ? 6 : 2];
    int i = t ? 4 : 0, j = i + 1, k = i + 2;
    const double *lo = a->lower, *hi = a->upper;
    double R[9];
    for (int m = 0; m < 9; m++) R[m] = p->X[e][t][0][m] * s + p->X[e][t][1][m] * c + p->X[e][t][2][m];
    double sig = fmax(fabs(sin(q[j] - a->phi[t])), 1e-300), slack = (1e-13 + p->tau + a->misfit_slack) / sig;
    double th[3];
    for (int m = 0; m < 3; m++) {
        double base = lo[i + m] - 1e-10 - TAU_MARGIN * p->tau;
        th[m] = below_lower(wrap(q[i + m], base), lo[i + m], slack);
    }
    int near_i = lo[i] - slack <= th[0] && th[0] <= hi[i] + slack;
    double first = near_i ? clip(th[0], lo[i], hi[i]) : th[0];
    double Rb[9];
    rotation(B, th[1], Rb);
    double last = residual_last(A, B, Cc, R, first, Rb);
    last = below_lower(wrap(last, lo[k] - 1e-10 - TAU_MARGIN * p->tau), lo[k], slack);
    int near = last >= lo[k] - slack && last <= hi[k] + slack;
    int out = last < lo[k] || last > hi[k];
    if (near && out) {
        double lc = clip(last, lo[k], hi[k]), nv[3], Rc[9], Rbc[9], Rl[9], Rn[3], cn[3];
        cross(B, A, nv);
        rotation(Cc, lc, Rc);
        mm(Rb, Rc, Rbc);
        for (int r = 0; r < 3; r++) /* Rl = R Rbc^T */
            for (int cc = 0; cc < 3; cc++)
                Rl[3 * r + cc] = R[3 * r] * Rbc[3 * cc] + R[3 * r + 1] * Rbc[3 * cc + 1] + R[3 * r + 2] * Rbc[3 * cc + 2];
        mv(Rl, nv, Rn);
        cross(nv, Rn, cn);
        first = atan2(dot(cn, A), dot(Rn, nv));
        last = lc;
    }
    q[i] = first;
    q[k] = last;
}

/* the 4 branches of elbow e at (s, c) = (sin psi, cos psi): q (4, 7), row r = 2 i2 + i6 */
static void elbow_angles(const Arm *a, const Pose *p, int e, double s, double c, double (*q)[7]) {
    double v[10];
    values_at(p, e, s, c, v);
    double t1 = atan2(v[0], v[1]), m2 = atan2(hypot(v[0], v[1]), v[2]), t3 = atan2(-v[3], -v[4]);
    double t5 = atan2(v[5], v[6]), m6 = atan2(hypot(v[5], v[6]), v[7]), t7 = atan2(-v[8], -v[9]);
    int al_s = 1.0 - fmin(v[2] * v[2], 1.0) < ALIGNED2, al_w = 1.0 - fmin(v[7] * v[7], 1.0) < ALIGNED2;
    for (int r = 0; r < 4; r++) {
        int i2 = r >> 1, i6 = r & 1;
        double *x = q[r];
        x[0] = i2 ? (t1 > 0 ? t1 - PI : t1 + PI) : t1;
        x[1] = a->phi[0] + (i2 ? -m2 : m2);
        x[2] = i2 ? (t3 > 0 ? t3 - PI : t3 + PI) : t3;
        x[3] = p->theta4[e];
        x[4] = i6 ? (t5 > 0 ? t5 - PI : t5 + PI) : t5;
        x[5] = a->phi[1] + (i6 ? -m6 : m6);
        x[6] = i6 ? (t7 > 0 ? t7 - PI : t7 + PI) : t7;
        if (al_s) near_aligned(a, p, e, 0, s, c, x);
        if (al_w) near_aligned(a, p, e, 1, s, c, x);
        for (int jj = 0; jj < 7; jj++) x[jj] = wrap(x[jj], a->lower[jj] - 1e-10 - TAU_MARGIN * p->tau);
    }
}

/* within the limits widened by LIMIT_TOL and the pose's tau, and on a misfit arm the outer
   angles of a nearly aligned triple by min(misfit_slack / sigma, MISFIT_CAP)
   (ArmAngleForm.within) */
static int within_by(const Arm *a, const Pose *p, const double *q, double shrink) {
    double tol[7];
    for (int j = 0; j < 7; j++) tol[j] = LIMIT_TOL + TAU_MARGIN * p->tau - shrink;
    if (a->misfit_slack > 0.0)
        for (int t = 0; t < 2; t++) {
            int i = t ? 4 : 0;
            double sig = fmax(fabs(sin(q[i + 1] - a->phi[t])), 1e-300);
            double extra = fmin(a->misfit_slack / sig, MISFIT_CAP);
            tol[i] += extra;
            tol[i + 2] += extra;
        }
    for (int j = 0; j < 7; j++)
        if (!(q[j] >= a->lower[j] - tol[j] && q[j] <= a->upper[j] + tol[j])) return 0;
    return 1;
}

static int within(const Arm *a, const Pose *p, const double *q) { return within_by(a, p, q, 0.0); }

/* all 8 branches at psi: q (8, 7), NaN where the elbow has no root */
void srs_angles(const double *arm, const double *pose, int n, const double *psi, double *out) {
    const Arm *a = (const Arm *)arm;
    const Pose *p = (const Pose *)pose;
    for (int i = 0; i < n; i++) {
        double (*q)[7] = (double (*)[7])(out + 56 * i);
        if (p->exists == 0.0) {
            for (int m = 0; m < 56; m++) out[56 * i + m] = NAN;
            continue;
        }
        double s = sin(psi[i]), c = cos(psi[i]);
        elbow_angles(a, p, 0, s, c, q);
        elbow_angles(a, p, 1, s, c, q + 4);
    }
}

/* dtheta/dpsi, d2theta/dpsi2 of branch b (ArmAngleForm.derivatives) */
static void derivatives(const Pose *p, int b, double psi, double *d1, double *d2) {
    int e = b >> 2, i2 = (b >> 1) & 1, i6 = b & 1;
    double s = sin(psi), c = cos(psi), v[10], v1[10], v2[10];
    for (int k = 0; k < 10; k++) {
        const double *V = p->V[e][k];
        v[k] = V[0] * s + V[1] * c + V[2];
        v1[k] = V[0] * c - V[1] * s;
        v2[k] = -(V[0] * s + V[1] * c);
    }
    static const int J[4] = {0, 2, 4, 6}, NI[4] = {0, 3, 5, 8}, DI[4] = {1, 4, 6, 9};
    for (int m = 0; m < 4; m++) {
        double N = v[NI[m]], D = v[DI[m]], N1 = v1[NI[m]], D1 = v1[DI[m]], N2 = v2[NI[m]], D2 = v2[DI[m]];
        double r2 = fmax(N * N + D * D, 1e-300), num = N1 * D - N * D1;
        d1[J[m]] = num / r2;
        d2[J[m]] = ((N2 * D - N * D2) * r2 - num * 2.0 * (N * N1 + D * D1)) / (r2 * r2);
    }
    for (int m = 0; m < 2; m++) {
        int j = m ? 5 : 1, k = m ? 7 : 2;
        double g = (m ? i6 : i2) ? -1.0 : 1.0;
        double U = v[k], U1 = v1[k], U2 = v2[k], one = fmax(1.0 - U * U, 1e-100);
        d1[j] = -g * U1 / sqrt(one);
        d2[j] = -g * (U2 * one + U * U1 * U1) / pow(one, 1.5);
    }
    d1[3] = d2[3] = 0.0;
}

/* ---- the forward-kinematics check -------------------------------------------------- */
static void fk(const Arm *a, const double *q, double *R, double *t) {
    double Rj[9];
    R[0] = R[4] = R[8] = 1.0;
    R[1] = R[2] = R[3] = R[5] = R[6] = R[7] = 0.0;
    t[0] = t[1] = t[2] = 0.0;
    for (int j = 0; j < 7; j++) {
        double d[3];
        mv(R, a->placet[j], d);
        for (int i = 0; i < 3; i++) t[i] += d[i];
        mm(R, a->placeR[j], R);
        rotation(a->axes[j], q[j], Rj);
        mm(R, Rj, R);
    }
    double d[3];
    mv(R, a->tipt, d);
    for (int i = 0; i < 3; i++) t[i] += d[i];
    mm(R, a->tipR, R);
}

void srs_fk(const double *arm, int n, const double *q, double *out) {
    for (int i = 0; i < n; i++) {
        double R[9], t[3], *T = out + 16 * i;
        fk((const Arm *)arm, q + 7 * i, R, t);
        for (int r = 0; r < 3; r++) {
            T[4 * r] = R[3 * r], T[4 * r + 1] = R[3 * r + 1], T[4 * r + 2] = R[3 * r + 2], T[4 * r + 3] = t[r];
        }
        T[12] = T[13] = T[14] = 0.0;
        T[15] = 1.0;
    }
}

/* within the limits (exactly) and the pose reproduced (solver.py _passes) */
static int passes(const Arm *a, const double *T, double defect, const double *q) {
    for (int j = 0; j < 7; j++)
        if (!(q[j] >= a->lower[j] && q[j] <= a->upper[j])) return 0;
    double R[9], t[3];
    fk(a, q, R, t);
    double dx = t[0] - T[3], dy = t[1] - T[7], dz = t[2] - T[11];
    if (!(sqrt(dx * dx + dy * dy + dz * dz) <= a->fk_tol + a->gain_p * defect)) return 0;
    double rot = 0.0;
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) rot = fmax(rot, fabs(R[3 * r + c] - T[4 * r + c]));
    return rot <= a->fk_tol + a->gain_r * defect;
}

/* ---- solve ------------------------------------------------------------------------- */
/* The in-limit solutions at psi, clipped and checked: rows in out (8, 7), their branches in
   branch; returns their number, -1 when T is not rigid, -2 when a row fails the check
   (that row in out[0]). */
int srs_solve(const double *arm, double *pose, const double *T, double psi, double *out, int *branch) {
    const Arm *a = (const Arm *)arm;
    Pose *p = (Pose *)pose;
    if (setup(a, p, T) < 0) return -1;
    if (p->exists == 0.0) return 0;
    double q[8][7], s = sin(psi), c = cos(psi);
    elbow_angles(a, p, 0, s, c, q);
    elbow_angles(a, p, 1, s, c, q + 4);
    int k = 0;
    for (int b = 0; b < 8; b++) {
        if (!within(a, p, q[b])) continue;
        for (int j = 0; j < 7; j++) q[b][j] = clip(q[b][j], a->lower[j], a->upper[j]);
        if (!passes(a, p->T, p->defect, q[b])) {
            memcpy(out, q[b], sizeof q[b]);
            return -2;
        }
        memcpy(out + 7 * k, q[b], sizeof q[b]);
        branch[k++] = b;
    }
    return k;
}

/* solve_batch: q (n, 8, 7) NaN where not ok, ok (n, 8) (poses already checked rigid) */
void srs_solve_batch(const double *arm, int n, const double *Ts, const double *psis, double *qout,
                     unsigned char *ok) {
    const Arm *a = (const Arm *)arm;
    Pose p;
    for (int i = 0; i < n; i++) {
        double *Q = qout + 56 * i;
        p.valid = 0.0;
        int good = setup(a, &p, Ts + 16 * i) == 0 && p.exists != 0.0;
        double q[8][7];
        if (good) {
            double s = sin(psis[i]), c = cos(psis[i]);
            elbow_angles(a, &p, 0, s, c, q);
            elbow_angles(a, &p, 1, s, c, q + 4);
        }
        for (int b = 0; b < 8; b++) {
            int fine = good && within(a, &p, q[b]);
            if (fine) {
                for (int j = 0; j < 7; j++) q[b][j] = clip(q[b][j], a->lower[j], a->upper[j]);
                fine = passes(a, p.T, p.defect, q[b]);
            }
            ok[8 * i + b] = (unsigned char)fine;
            for (int j = 0; j < 7; j++) Q[7 * b + j] = fine ? q[b][j] : NAN;
        }
    }
}

/* ---- intervals --------------------------------------------------------------------- */
static int cmp_double(const void *x, const void *y) {
    double a = *(const double *)x, b = *(const double *)y;
    return (a > b) - (a < b);
}
static double wrap_pi(double x) { return wrap(x + PI, 0.0) - PI; }

static int sinusoid_roots(double A, double B, double C, double *out) {
    double rho = hypot(A, B);
    if (!(rho > 1e-300)) return 0;
    double r = -C / rho;
    if (!(fabs(r) <= 1.0 + 1e-12)) return 0;
    double half = acos(clip(r, -1.0, 1.0)), delta = atan2(A, B);
    out[0] = wrap_pi(delta + half);
    out[1] = wrap_pi(delta - half);
    return 2;
}

/* sorted cut points of elbow e (intervals.py limit_roots), -pi and pi included */
static int cut_points(const Arm *a, const Pose *p, int e, double *pts) {
    static const int TJ[4] = {0, 2, 4, 6}, TN[4] = {0, 3, 5, 8}, TD[4] = {1, 4, 6, 9};
    int n = 0;
    for (int m = 0; m < 4; m++)
        for (int l = 0; l < 2; l++) {
            double cut = p->tau + CUT_SLACK;
            double beta = l ? a->upper[TJ[m]] + cut : a->lower[TJ[m]] - cut, cb = cos(beta), sb = sin(beta);
            const double *N = p->V[e][TN[m]], *D = p->V[e][TD[m]];
            n += sinusoid_roots(N[0] * cb - D[0] * sb, N[1] * cb - D[1] * sb, N[2] * cb - D[2] * sb, pts + n);
        }
    for (int m = 0; m < 2; m++)
        for (int l = 0; l < 2; l++) {
            int j = m ? 5 : 1;
            double beta = l ? a->upper[j] + p->tau + CUT_SLACK : a->lower[j] - p->tau - CUT_SLACK;
            const double *U = p->V[e][m ? 7 : 2];
            n += sinusoid_roots(U[0], U[1], U[2] - cos(beta - a->phi[m]), pts + n);
        }
    pts[n++] = -PI;
    pts[n++] = PI;
    qsort(pts, n, sizeof(double), cmp_double);
    int u = 0;
    for (int i = 0; i < n; i++) /* unique, then drop points within 1e-15 of the previous unique one */
        if (i == 0 || pts[i] != pts[i - 1]) pts[u++] = pts[i];
    double prev = pts[0];
    int k = 1;
    for (int i = 1; i < u; i++) {
        double x = pts[i];
        if (x - prev > 1e-15) pts[k++] = x;
        prev = x;
    }
    pts[k - 1] = PI;
    return k;
}

/* the feasible intervals of the 4 branches of elbow e: ivs[r] (MAX_IV, 2), counts[r] */
static void elbow_intervals(const Arm *a, const Pose *p, int e, double (*ivs)[MAX_IV][2], int *counts) {
    double pts[MAX_PTS];
    int P = cut_points(a, p, e, pts);
    unsigned char cell[MAX_PTS][4], at[MAX_PTS][4];
    double q[4][7];
    for (int i = 0; i + 1 < P; i++) {
        double m = 0.5 * (pts[i] + pts[i + 1]);
        elbow_angles(a, p, e, sin(m), cos(m), q);
        for (int r = 0; r < 4; r++) cell[i][r] = within_by(a, p, q[r], CUT_SLACK);
    }
    for (int r = 0; r < 4; r++) counts[r] = 0;
    for (int i = 0; i < P; i++) {
        int need = 0;
        for (int r = 0; r < 4; r++) {
            int l = i > 0 && cell[i - 1][r], rr = i + 1 < P && cell[i][r];
            if (!l && !rr) need = 1;
        }
        if (need) {
            elbow_angles(a, p, e, sin(pts[i]), cos(pts[i]), q);
            for (int r = 0; r < 4; r++) at[i][r] = within(a, p, q[r]);
        } else {
            for (int r = 0; r < 4; r++) at[i][r] = 1;
        }
    }
    for (int r = 0; r < 4; r++) {
        int i = 0;
        while (i < P) {
            int closure = at[i][r] || (i + 1 < P && cell[i][r]) || (i > 0 && cell[i - 1][r]);
            if (!closure) {
                i++;
                continue;
            }
            int j = i;
            while (j < P - 1 && cell[j][r]) j++;
            if (counts[r] < MAX_IV) {
                ivs[r][counts[r]][0] = pts[i];
                ivs[r][counts[r]][1] = pts[j];
                counts[r]++;
            }
            i = j + 1;
        }
    }
}

/* branch_intervals: ivs (8, MAX_IV, 2), counts (8); returns -1 when T is not rigid, else 0 */
int srs_intervals(const double *arm, double *pose, const double *T, double *ivs, int *counts) {
    const Arm *a = (const Arm *)arm;
    Pose *p = (Pose *)pose;
    if (setup(a, p, T) < 0) return -1;
    for (int b = 0; b < 8; b++) counts[b] = 0;
    if (p->exists == 0.0) return 0;
    for (int e = 0; e < 2; e++)
        elbow_intervals(a, p, e, (double (*)[MAX_IV][2])(ivs + 2 * MAX_IV * 4 * e), counts + 4 * e);
    return 0;
}

int srs_max_intervals(void) { return MAX_IV; }

/* ---- nearest ----------------------------------------------------------------------- */
typedef struct {
    const Arm *a;
    const Pose *p;
    const double *ref, *w;
    double best, best_psi;
    int best_b;
    double best_q[7];
} Search;

static double distance(const Search *S, const double *q) {
    double d = 0.0;
    for (int j = 0; j < 7; j++) {
        double x = q[j] - S->ref[j];
        d += S->w[j] * x * x;
    }
    return d;
}

static void branch_at(const Search *S, int b, double psi, double *q) {
    double Q[4][7];
    elbow_angles(S->a, S->p, b >> 2, sin(psi), cos(psi), Q);
    memcpy(q, Q[b & 3], sizeof Q[0]);
}

static void offer(Search *S, int b, double psi, const double *q) {
    double d = distance(S, q);
    if (!(d == d) || !within(S->a, S->p, q)) return;
    if (d < S->best) {
        S->best = d, S->best_psi = psi, S->best_b = b;
        memcpy(S->best_q, q, sizeof S->best_q);
    }
}

/* safeguarded Newton on D'(psi) in [lo, hi] from t (solver.py _newton) */
static void newton(Search *S, int b, double t, double lo, double hi, int iters) {
    double q[7], d1[7], d2[7];
    if (hi > lo) {
        for (int it = 0; it < iters; it++) {
            branch_at(S, b, t, q);
            derivatives(S->p, b, t, d1, d2);
            double f = 0.0, h = 0.0;
            for (int j = 0; j < 7; j++) {
                double e = q[j] - S->ref[j];
                f += S->w[j] * e * d1[j];
                h += S->w[j] * (d1[j] * d1[j] + e * d2[j]);
            }
            if (!isfinite(f)) break;
            if (f < 0) lo = t;
            if (f > 0) hi = t;
            double nw = h > 0 ? t - f / h : NAN;
            if (!(nw > lo && nw < hi)) nw = 0.5 * (lo + hi);
            int done = fabs(nw - t) < 1e-13 || hi - lo < 1e-13;
            t = nw;
            if (done) break;
        }
    }
    branch_at(S, b, t, q);
    offer(S, b, t, q);
}

/* the family where a triple's outer axes align (theta_i + sigma theta_k = s): the member
   nearest the reference within both boxes; returns x = theta_i (NaN when none) */
static double family_member(const Arm *a, const double *ref, const double *w, int i, int k, double sigma, double s) {
    double best = INFINITY, bx = NAN;
    for (int m = -4; m <= 4; m++) {
        double c = s + TWO_PI * m, lo, hi;
        if (sigma > 0) lo = c - a->upper[k], hi = c - a->lower[k];
        else lo = c + a->lower[k], hi = c + a->upper[k];
        lo = fmax(lo, a->lower[i]);
        hi = fmin(hi, a->upper[i]);
        if (lo > hi) continue;
        double wt = w[i] + w[k];
        double x = wt > 0 ? (w[i] * ref[i] + w[k] * (c - sigma * ref[k])) / wt : 0.5 * (lo + hi);
        x = clip(x, lo, hi);
        double tk = sigma * (c - x), v = w[i] * (x - ref[i]) * (x - ref[i]) + w[k] * (tk - ref[k]) * (tk - ref[k]);
        if (v < best) best = v, bx = x;
    }
    return bx;
}

/* |sin(theta_mid - phi)| of triple t of elbow e at psi: |(N, D)| */
static double aligned_sin(const Pose *p, int e, int t, double psi) {
    const double *N = p->V[e][t ? 5 : 0], *D = p->V[e][t ? 6 : 1];
    double s = sin(psi), c = cos(psi);
    return hypot(N[0] * s + N[1] * c + N[2], D[0] * s + D[1] * c + D[2]);
}

/* q with theta_i = x and theta_k from the residual rotation of triple t at psi */
static void set_member(const Arm *a, const Pose *p, int e, int t, double psi, double *q, double x) {
    int i = t ? 4 : 0, k = i + 2;
    double Rt[9], Rb[9];
    const double *X = p->X[e][t][0];
    for (int m = 0; m < 9; m++) Rt[m] = X[m] * sin(psi) + X[9 + m] * cos(psi) + X[18 + m];
    rotation(a->om[i + 1], q[i + 1], Rb);
    q[i] = x;
    q[k] = wrap(residual_last(a->om[i], a->om[i + 1], a->om[k], Rt, x, Rb), a->lower[k] - 1e-10 - TAU_MARGIN * p->tau);
}

/* candidates at an aligned extreme psi_x of elbow e, triple t, sign sigma */
static void family_candidates(Search *S, int e, int t, double psi_x, double sigma) {
    const Arm *a = S->a;
    const Pose *p = S->p;
    int i = t ? 4 : 0, k = i + 2, NI = t ? 5 : 0, DI = t ? 6 : 1;
    double Q[4][7], R[4][7];
    elbow_angles(a, p, e, sin(psi_x), cos(psi_x), Q);
    for (int r = 0; r < 4; r++) {
        offer(S, 4 * e + r, psi_x, Q[r]);
        double x = family_member(a, S->ref, S->w, i, k, sigma, Q[r][i] + sigma * Q[r][k]);
        if (!(x == x)) continue;
        double cx = cos(x), sx = sin(x), roots[2], psi = psi_x, gap = INFINITY;
        const double *N = p->V[e][NI], *D = p->V[e][DI];
        int nr = sinusoid_roots(N[0] * cx - D[0] * sx, N[1] * cx - D[1] * sx, N[2] * cx - D[2] * sx, roots);
        for (int m = 0; m < nr; m++) {
            double g = fabs(wrap_pi(roots[m] - psi_x));
            if (g < gap) gap = g, psi = roots[m];
        }
        if (gap > 1e-3) psi = psi_x;
        elbow_angles(a, p, e, sin(psi), cos(psi), R);
        for (int rr = 0; rr < 4; rr++) offer(S, 4 * e + rr, psi, R[rr]);
        if (aligned_sin(p, e, t, psi_x) <= DIRECT_SIN) { /* aligned to rounding: the member itself */
            double q[7];
            memcpy(q, Q[r], sizeof q);
            set_member(a, p, e, t, psi_x, q, x);
            int o = 1 - t, io = o ? 4 : 0, ko = io + 2; /* the other triple aligned at the same psi too */
            if (aligned_sin(p, e, o, psi_x) <= DIRECT_SIN) {
                const double *U = p->V[e][o ? 7 : 2];
                double so = U[0] * sin(psi_x) + U[1] * cos(psi_x) + U[2] > 0 ? 1.0 : -1.0;
                double xo = family_member(a, S->ref, S->w, io, ko, so, q[io] + so * q[ko]);
                if (xo == xo) set_member(a, p, e, o, psi_x, q, xo);
            }
            offer(S, 4 * e + r, psi_x, q);
        }
    }
}

/* nearest: q_out (7), info = (branch, psi, value, the least aligned gap 1 - |U| of the pose's
   extremes, 1 - |K/rho4|); returns 1, 0 (no interval: unreachable),
   -1 (T not rigid), -2 (the chosen answer fails the check; it is in q_out), -3 (no in-limit
   candidate) */
int srs_nearest(const double *arm, double *pose, const double *T, const double *ref, const double *w,
                double wlo, double whi, double *q_out, double *info) {
    const Arm *a = (const Arm *)arm;
    Pose *p = (Pose *)pose;
    if (setup(a, p, T) < 0) return -1;
    if (p->exists == 0.0) return 0;
    double ivs[8][MAX_IV][2];
    int counts[8], any = 0;
    for (int e = 0; e < 2; e++) elbow_intervals(a, p, e, (double (*)[MAX_IV][2])ivs[4 * e], counts + 4 * e);
    for (int b = 0; b < 8; b++) { /* the window */
        int m = 0;
        for (int v = 0; v < counts[b]; v++) {
            double lo = ivs[b][v][0], hi = ivs[b][v][1];
            if (lo <= whi && hi >= wlo) {
                ivs[b][m][0] = fmax(lo, wlo);
                ivs[b][m][1] = fmin(hi, whi);
                m++;
            }
        }
        counts[b] = m;
        any |= m > 0;
    }
    if (!any) return 0;
    info[3] = INFINITY, info[4] = 1.0 - fabs(p->reach);
    /* samples: the grid over the circle and, near an aligned extreme, points closing in on it */
    double smp[MAX_SAMPLES];
    int G = (int)a->grid_n, ns = 0;
    for (int i = 0; i <= G; i++) smp[ns++] = -PI + TWO_PI * i / G;
    double ext[8 * 4 + 4];
    int nx = 0;
    for (int e = 0; e < 2; e++)
            for (int t = 0; t < 2; t++) {
                const double *U = p->V[e][t ? 7 : 2];
                double rho = hypot(U[0], U[1]), pm = atan2(U[0], U[1]);
                for (int l = 0; l < 2; l++) {
                    double px = l ? wrap_pi(pm + PI) : pm, gap = l ? 1.0 + (U[2] - rho) : 1.0 - (U[2] + rho);
                    ext[4 * nx] = px, ext[4 * nx + 1] = gap, ext[4 * nx + 2] = l ? -1.0 : 1.0;
                    ext[4 * nx + 3] = 2 * e + t;
                    nx++;
                    info[3] = fmin(info[3], gap);
                    if (!(gap < a->refine_gap) || !(rho > 0)) continue;
                    double width = sqrt(2.0 * fmax(gap, 0.0) / rho), h = TWO_PI / G;
                    double floor_ = fmax(0.05 * width, a->refine_floor);
                    if (ns < MAX_SAMPLES) smp[ns++] = px;
                    for (double d = 0.5 * h; d > floor_ && ns + 2 <= MAX_SAMPLES; d *= 0.5) {
                        smp[ns++] = wrap_pi(px + d);
                        smp[ns++] = wrap_pi(px - d);
                    }
                }
            }
    qsort(smp, ns, sizeof(double), cmp_double);
    /* distances at every sample, all branches */
    double Dv[MAX_SAMPLES][8];
    for (int i = 0; i < ns; i++) {
        double Q[8][7], s = sin(smp[i]), c = cos(smp[i]);
        elbow_angles(a, p, 0, s, c, Q);
        elbow_angles(a, p, 1, s, c, Q + 4);
        for (int b = 0; b < 8; b++) {
            double d = 0.0;
            for (int j = 0; j < 7; j++) {
                double x = Q[b][j] - ref[j];
                d += w[j] * x * x;
            }
            Dv[i][b] = d;
        }
    }
    Search S = {a, p, ref, w, INFINITY, 0.0, -1, {0}};
    int iters = (int)a->newton_iters;
    double ts[MAX_SAMPLES + 2], ds[MAX_SAMPLES + 2];
    for (int b = 0; b < 8; b++)
        for (int v = 0; v < counts[b]; v++) {
            double lo = ivs[b][v][0], hi = ivs[b][v][1], q[7];
            branch_at(&S, b, lo, q);
            double d_lo = distance(&S, q);
            offer(&S, b, lo, q);
            branch_at(&S, b, hi, q);
            double d_hi = distance(&S, q);
            offer(&S, b, hi, q);
            if (!(hi > lo)) continue;
            int m = 0;
            ts[m] = lo, ds[m++] = d_lo;
            for (int i = 0; i < ns; i++)
                if (smp[i] > lo && smp[i] < hi && smp[i] > ts[m - 1]) ts[m] = smp[i], ds[m++] = Dv[i][b];
            ts[m] = hi, ds[m++] = d_hi;
            for (int i = 0; i < m; i++) {
                double l = i > 0 ? ds[i - 1] : INFINITY, r = i + 1 < m ? ds[i + 1] : INFINITY;
                if (ds[i] <= l && ds[i] <= r)
                    newton(&S, b, ts[i], ts[i > 0 ? i - 1 : 0], ts[i + 1 < m ? i + 1 : m - 1], iters);
            }
        }
    for (int x = 0; x < nx; x++) { /* the aligned families */
        double px = ext[4 * x];
        if (!(ext[4 * x + 1] <= a->family_gap) || px < wlo || px > whi) continue;
        int code = (int)ext[4 * x + 3];
        family_candidates(&S, code >> 1, code & 1, px, ext[4 * x + 2]);
    }
    if (S.best_b < 0) return -3;
    for (int j = 0; j < 7; j++) q_out[j] = clip(S.best_q[j], a->lower[j], a->upper[j]);
    info[0] = S.best_b, info[1] = S.best_psi, info[2] = S.best;
    return passes(a, p->T, p->defect, q_out) ? 1 : -2;
}
