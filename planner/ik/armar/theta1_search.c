/*
 * The θ1 scan, interval refinement and nearest-solution search of the ARMAR closed-form IK,
 * in C: the same algorithm, constants and equations as planner/ik/armar/closed_form.py
 * (solve_scalar, branch_scalar, scanned_margin), planner/ik/armar/intervals.py (scan_theta1
 * and its helpers) and planner/ik/armar/solver.py (ArmarIK.nearest, _nearest_in and its
 * helpers, _newton_min), which document the mathematics; the Python code is the reference
 * and the fallback. Built with the package (setup.py) or at first use by
 * planner/ik/armar/native.py, and called through ctypes.
 *
 * Inputs shared by every entry point:
 *   T      (16)  hand pose, row-major 4×4 (validated by the caller)
 *   arm    (18)  l_h, l_s, l_u, l_f [m], lower (7), upper (7) [rad]
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LIMIT_TOL 1e-10
#define COND_GAIN 64.0 /* closed_form.COND_GAIN: θ3, θ5 tolerance near the stretched elbow */
#define COND_CAP 1e-6
#define WRAP_SLACK (LIMIT_TOL + COND_CAP) /* closed_form._WRAP_SLACK */
#define ULP 2.220446049250313e-16
#define SNAP_GAIN 4.0 /* closed_form.SNAP_GAIN */
#define EPS 1e-14
#define BAND_SPAN 1e-11 /* closed_form.BAND_SPAN: rad of θ3, θ5 across δ's band that make it searched */
#define BAND_POSE 1e-10 /* closed_form.BAND_POSE: m, the pose error of the band searched */
#define REACH_GAIN 8.0  /* closed_form.REACH_GAIN: no member within the limits beyond this × the band's reach */
#define KEEP (0.25 * LIMIT_TOL) /* closed_form._KEEP: a band member this far outside at most is preferred */
#define SECTIONS 33
#define BRACKET_TOL 1e-13
#define DOUBLE_ROOT 1e-9 /* intervals._DOUBLE_ROOT */
#define DOUBLE_PROBES 6 /* intervals._DOUBLE_PROBES */
#define END_SLACK (-0.5 * LIMIT_TOL) /* intervals._END_SLACK */
#define MAX_ITER 200
#define PROBE_FIRST 1e-13 /* intervals._PROBE_FIRST: the first probe past an event, then ×8 */
#define EVENT_ULPS 64.0 /* intervals._EVENT_ULPS */
#define MAX_ROUNDS 16
#define FD_STEP 1e-7
#define NEWTON_ITERS 30
#define SAME_TOL 1e-9
#define REACH_PROBE 1e-10 /* solver._REACH_PROBE */
#define EDGE_GAP 1e-9 /* solver._EDGE_GAP */
#define PROBE_LEVELS 7
#define SMOOTH 0.05 /* rad: a cell over which a limit margin changes more is subdivided */
#define SUBDIV_MAX 32
#define SUBDIV_ROUNDS 3
#define MIXED_SPLIT 8 /* intervals._MIXED_SPLIT */

static const double TWO_PI = 2.0 * 3.141592653589793;
static const double PI = 3.141592653589793;
static const int SCANNED[4] = {2, 4, 5, 6};

typedef struct {
    double ls, lu, lf;
    double lo[7], hi[7];
    double w[3];
    double R[3][3];
} Pose;

typedef struct {
    double c1, s1, vx, vy, c4, s4, th4, gamma, delta;
    double cg, sg, cd, sd; /* cos and sin of γ and δ (θ2 = γ ± δ) */
    double dlo, dhi;       /* δ's band: |cos δ' − k/r| ≤ EPS (closed_form._elbow) */
    int fold;              /* the band reaches 0 or π: the branches meet (closed_form.is_fold) */
    int banded;            /* the band moves θ3, θ5 by more than BAND_SPAN (closed_form.is_banded) */
} Elbow;

static int fold_pick(const Pose *P, const Elbow *e, double th1, int s, const double *qr, const double *wt, double *q);
static double pair_margin(const Pose *P, double th3, double th5);

/* Python's float x % m (result with the sign of m) */
static double pymod(double x, double m) {
    if (x >= 0.0 && x < m) return x; /* |x| < m: fmod(x, m) = x exactly (m > 0 here) */
    if (x < 0.0 && x >= -m) return x + m;
    double r = fmod(x, m);
    if (r != 0.0) {
        if ((m < 0.0) != (r < 0.0)) r += m;
    } else {
        r = copysign(0.0, m);
    }
    return r;
}

static double wrap(double x, double lo) { return lo - LIMIT_TOL + pymod(x - lo + LIMIT_TOL, TWO_PI); }

/* closed_form._wrap35: θ3 and θ5 into [lo − WRAP_SLACK, lo − WRAP_SLACK + 2π) */
static double wrap35(double x, double lo) { return lo - WRAP_SLACK + pymod(x - lo + WRAP_SLACK, TWO_PI); }

/* closed_form.conditioned_tol: the extra limit tolerance of θ3 and θ5 at sin θ4 = s4 */
static double conditioned_tol(double s4) {
    double s2 = s4 * s4;
    return s2 * COND_CAP <= COND_GAIN * ULP ? COND_CAP : COND_GAIN * ULP / s2;
}

/* min, max and clamp of numbers that are not NaN (fmin/fmax are library calls at -O2) */
static inline double dmin(double a, double b) { return a < b ? a : b; }
static inline double dmax(double a, double b) { return a > b ? a : b; }
static inline double clamp(double x, double lo, double hi) { return x < lo ? lo : x > hi ? hi : x; }

static void make_pose(const double *T, const double *arm, Pose *P) {
    double lh = arm[0];
    P->ls = arm[1];
    P->lu = arm[2];
    P->lf = arm[3];
    for (int j = 0; j < 7; j++) {
        P->lo[j] = arm[4 + j];
        P->hi[j] = arm[11 + j];
    }
    for (int i = 0; i < 3; i++) {
        P->w[i] = T[4 * i + 3] - lh * T[4 * i];
        for (int j = 0; j < 3; j++) P->R[i][j] = T[4 * i + j];
    }
}

/* closed_form._elbow: 0 where no elbow closes the chain at θ1 */
static int elbow(const Pose *P, double th1, Elbow *e) {
    double ls = P->ls, lu = P->lu, lf = P->lf;
    double c1 = cos(th1), s1 = sin(th1);
    double wx = P->w[0], wy = P->w[1], wz = P->w[2];
    double vx = wx - ls * c1, vy = wy - ls * s1;
    double d2 = vx * vx + vy * vy + wz * wz;
    double c4 = (d2 - lu * lu - lf * lf) / (2.0 * lu * lf);
    double a = c1 * wx + s1 * wy - ls, b = -wz;
    double rr = sqrt(a * a + b * b);
    double k = (d2 + lu * lu - lf * lf) / (2.0 * lu);
    if (rr == 0.0 || fabs(k) > rr * (1.0 + EPS) || c4 > 1.0 + EPS) return 0;
    c4 = clamp(c4, -1.0, 1.0);
    e->c1 = c1;
    e->s1 = s1;
    e->vx = vx;
    e->vy = vy;
    e->c4 = c4;
    e->s4 = sqrt(dmax(0.0, 1.0 - c4 * c4));
    e->th4 = acos(c4);
    e->gamma = atan2(b, a);
    double ratio = k / rr;
    e->cd = clamp(ratio, -1.0, 1.0);
    e->delta = acos(e->cd);
    e->dlo = acos(dmin(1.0, ratio + EPS));
    e->dhi = acos(dmax(-1.0, ratio - EPS));
    e->fold = e->dlo == 0.0 || ratio - EPS <= -1.0;
    e->cg = a / rr;
    e->sg = b / rr;
    e->sd = sqrt(dmax(0.0, 1.0 - e->cd * e->cd));
    e->banded = (e->dhi - e->dlo) * lu > BAND_SPAN * lf * e->s4;
    return 1;
}

/* closed_form.snapped_delta: e with δ replaced by d putting θ2 = γ + σd on θ2's limit where
 * |d − δ| sin δ <= SNAP_GAIN ε (θ2's own accuracy), into f; f = e elsewhere */
static void snap_theta2(const Pose *P, const Elbow *e, int s, Elbow *f) {
    double sig = s == 0 ? 1.0 : -1.0;
    *f = *e;
    for (int k = 0; k < 2; k++) {
        double lim = k == 0 ? P->lo[1] : P->hi[1];
        double d = sig * (pymod(lim - e->gamma + PI, TWO_PI) - PI);
        if (fabs(d - e->delta) * e->sd <= SNAP_GAIN * ULP) {
            f->delta = d;
            f->cd = cos(d);
            f->sd = sin(d);
            return;
        }
    }
}

/* closed_form._forearm_and_wrist for branch s (θ2 = γ + σδ, σ = +1 for s = 0, −1 for s = 1):
 * θ3, θ5, θ6, θ7 into q[2], q[4], q[5], q[6]; with check, 0 as soon as one of them exceeds
 * its limits. cos and sin of θ2, θ3, θ5 come from the addition formulas and the atan2
 * arguments (no trigonometric calls): equal to the Python values to ~1e-16. */
static int forearm_and_wrist(const Pose *P, const Elbow *e, int s, int check, double *q) {
    double lu = P->lu, lf = P->lf, wz = P->w[2];
    double c1 = e->c1, s1 = e->s1, c4 = e->c4, s4 = e->s4;
    const double(*R)[3] = P->R;
    double sig = s == 0 ? 1.0 : -1.0;
    double c2 = e->cg * e->cd - sig * e->sg * e->sd, s2 = e->sg * e->cd + sig * e->cg * e->sd;
    double ux = c1 * c2, uy = s1 * c2, uz = -s2;
    double fx = (e->vx - lu * ux) / lf, fy = (e->vy - lu * uy) / lf, fz = (wz - lu * uz) / lf;
    double x2x = s2 * c1, x2y = s2 * s1, x2z = c2;
    double y3 = fx * x2x + fy * x2y + fz * x2z, x3 = -(fx * s1 - fy * c1);
    double th3 = wrap35(atan2(y3, x3), P->lo[2]);
    double tol35 = LIMIT_TOL + conditioned_tol(s4);
    if (check && !(th3 >= P->lo[2] - tol35 && th3 <= P->hi[2] + tol35)) return 0;
    double r3 = sqrt(x3 * x3 + y3 * y3);
    double c3 = r3 > 0.0 ? x3 / r3 : 1.0, s3 = r3 > 0.0 ? y3 / r3 : 0.0;
    double X3x = -s3 * x2x + c3 * s1, X3y = -s3 * x2y - c3 * c1, X3z = -s3 * x2z;
    double Z3x = c3 * x2x + s3 * s1, Z3y = c3 * x2y - s3 * c1, Z3z = c3 * x2z;
    double X4x = c4 * X3x + s4 * ux, X4y = c4 * X3y + s4 * uy, X4z = c4 * X3z + s4 * uz;
    double Z4x = -s4 * X3x + c4 * ux, Z4y = -s4 * X3y + c4 * uy, Z4z = -s4 * X3z + c4 * uz;
    double nx = X4x * R[0][0] + X4y * R[1][0] + X4z * R[2][0];
    double ox = X4x * R[0][1] + X4y * R[1][1] + X4z * R[2][1];
    double ax = X4x * R[0][2] + X4y * R[1][2] + X4z * R[2][2];
    double ny = -(Z3x * R[0][0] + Z3y * R[1][0] + Z3z * R[2][0]);
    double oy = -(Z3x * R[0][1] + Z3y * R[1][1] + Z3z * R[2][1]);
    double ay = -(Z3x * R[0][2] + Z3y * R[1][2] + Z3z * R[2][2]);
    double oz = Z4x * R[0][1] + Z4y * R[1][1] + Z4z * R[2][1];
    double r5 = sqrt(ox * ox + oy * oy);
    double c5 = r5 > 0.0 ? -ox / r5 : 1.0, s5 = r5 > 0.0 ? -oy / r5 : 0.0;
    double th5 = wrap35(atan2(-oy, -ox), P->lo[4]);
    if (check && !(th5 >= P->lo[4] - tol35 && th5 <= P->hi[4] + tol35)) return 0;
    if (check && pair_margin(P, th3, th5) < -LIMIT_TOL) return 0;
    double th6 = atan2(-oz, -c5 * ox - s5 * oy);
    if (check && (th6 < P->lo[5] - LIMIT_TOL || th6 > P->hi[5] + LIMIT_TOL)) return 0;
    double th7 = atan2(-s5 * nx + c5 * ny, s5 * ax - c5 * ay);
    if (check && (th7 < P->lo[6] - LIMIT_TOL || th7 > P->hi[6] + LIMIT_TOL)) return 0;
    q[2] = th3;
    q[4] = th5;
    q[5] = th6;
    q[6] = th7;
    return 1;
}

/* closed_form.clip_to_limits: q (7) clipped into the limits in place, θ3 + θ5 kept where
 * θ4 < 60° ((θ3, θ5) moved along θ3 − θ5 to the nearest point within both ranges, if any;
 * else both on the limits Σ passes) */
static void clip_q(const Pose *P, double *q) {
    double raw3 = q[2], raw5 = q[4];
    int bent = q[3] < PI / 3;
    for (int j = 0; j < 7; j++) q[j] = clamp(q[j], P->lo[j], P->hi[j]);
    if (!bent || (q[2] == raw3 && q[4] == raw5)) return;
    double total = raw3 + raw5;
    double a = dmax(P->lo[2], total - P->hi[4]), b = dmin(P->hi[2], total - P->lo[4]);
    /* a > b: Σ is outside [l3 + l5, u3 + u5], both go to the limits it passes */
    q[2] = a <= b ? clamp(raw3, a, b) : (total < P->lo[2] + P->lo[4] ? P->lo[2] : P->hi[2]);
    q[4] = clamp(total - q[2], P->lo[4], P->hi[4]);
}

/* closed_form.solve_scalar: the (0–2) solutions within the limits at θ1, clipped; count (qr, wt:
 * q_ref and weights of fold_pick, or NULL) */
static int solve_at(const Pose *P, double th1, double (*sols)[7], const double *qr, const double *wt) {
    if (th1 < P->lo[0] - LIMIT_TOL || th1 > P->hi[0] + LIMIT_TOL) return 0;
    th1 = clamp(th1, P->lo[0], P->hi[0]);
    Elbow e;
    if (!elbow(P, th1, &e) || e.th4 > P->hi[3] + LIMIT_TOL) return 0;
    int n = 0;
    for (int s = 0; s < 2; s++) {
        if (e.fold || e.banded) { /* the branches meet, or the band moves θ3, θ5: its member within the limits */
            if (fold_pick(P, &e, th1, s, qr, wt, sols[n])) clip_q(P, sols[n++]);
            continue;
        }
        Elbow f;
        snap_theta2(P, &e, s, &f);
        double th2 = wrap(s == 0 ? f.gamma + f.delta : f.gamma - f.delta, P->lo[1]);
        if (th2 > P->hi[1] + LIMIT_TOL) continue;
        double *q = sols[n];
        if (!forearm_and_wrist(P, &f, s, 1, q)) continue;
        q[0] = th1;
        q[1] = th2;
        q[3] = e.th4;
        clip_q(P, q);
        n++;
    }
    return n;
}

/* closed_form.branch_scalar: branch s at θ1, limits not applied (at a fold, fold_pick's member
 * with q_ref qr and weights wt, or NULL); 0 where it does not exist */
static int branch_near(const Pose *P, double th1, int s, const double *qr, const double *wt, double *q) {
    Elbow e;
    if (!elbow(P, th1, &e)) return 0;
    if (e.fold || e.banded) {
        fold_pick(P, &e, th1, s, qr, wt, q);
        return 1;
    }
    Elbow f;
    snap_theta2(P, &e, s, &f);
    double th2 = wrap(s == 0 ? f.gamma + f.delta : f.gamma - f.delta, P->lo[1]);
    forearm_and_wrist(P, &f, s, 0, q);
    q[0] = th1;
    q[1] = th2;
    q[3] = e.th4;
    return 1;
}

static int branch(const Pose *P, double th1, int s, double *q) { return branch_near(P, th1, s, NULL, NULL, q); }

/* signed circular distance of joint j's angle x to its range: > 0 inside, < 0 outside */
static double joint_margin(const Pose *P, int j, double x) {
    double lo = P->lo[j], hi = P->hi[j];
    x = lo + pymod(x - lo, TWO_PI);
    return x <= hi ? dmin(x - lo, hi - x) : -dmin(x - hi, lo + TWO_PI - x);
}

/* closed_form.pair_margin: how far θ3 + θ5 is inside [l3 + l5, u3 + u5], plus LIMIT_TOL */
static double pair_margin(const Pose *P, double th3, double th5) {
    double m3 = 0.5 * (P->lo[2] + P->hi[2]), m5 = 0.5 * (P->lo[4] + P->hi[4]);
    double x3 = m3 + (pymod(th3 - m3 + PI, TWO_PI) - PI), x5 = m5 + (pymod(th5 - m5 + PI, TWO_PI) - PI);
    return dmin((x3 - P->lo[2]) + (x5 - P->lo[4]), (P->hi[2] - x3) + (P->hi[4] - x5)) + LIMIT_TOL;
}

/* the margins of θ3, θ5, θ6, θ7 into mg (4): each its signed distance, θ3's and θ5's widened by
 * conditioned_tol(s4) and at most pair_margin (solve_arrays' margins) */
static void scanned_margins(const Pose *P, const double *q, double s4, double *mg) {
    double extra = conditioned_tol(s4), pair = pair_margin(P, q[2], q[4]);
    for (int k = 0; k < 4; k++) mg[k] = joint_margin(P, SCANNED[k], q[SCANNED[k]]) + (k < 2 ? extra : 0.0);
    mg[0] = dmin(mg[0], pair);
    mg[1] = dmin(mg[1], pair);
}

/* closed_form.scanned_margin: the smallest of those of θ3, θ5, θ6, θ7 */
static double margin_of(const Pose *P, const double *q) {
    double m = pair_margin(P, q[2], q[4]), extra = conditioned_tol(sin(q[3]));
    for (int k = 0; k < 4; k++) m = dmin(m, joint_margin(P, SCANNED[k], q[SCANNED[k]]) + (k < 2 ? extra : 0.0));
    return m;
}

/* the joints within their limits to LIMIT_TOL, θ3's and θ5's widened by conditioned_tol(s4);
 * all seven (n = 7): also θ3 + θ5 within its range (pair_margin ≥ −LIMIT_TOL) */
static int within(const Pose *P, const double *q, const int *joints, int n, double s4) {
    double wide = LIMIT_TOL + conditioned_tol(s4);
    for (int k = 0; k < n; k++) {
        int j = joints[k];
        double tol = (j == 2 || j == 4) ? wide : LIMIT_TOL;
        if (!(q[j] >= P->lo[j] - tol && q[j] <= P->hi[j] + tol)) return 0;
    }
    return n < 7 || pair_margin(P, q[2], q[4]) >= -LIMIT_TOL;
}

static const int ALL[7] = {0, 1, 2, 3, 4, 5, 6};
static const int CLOSED[3] = {0, 1, 3};

/* branch s at θ1 with δ replaced by d ∈ δ's band (θ2 = γ + σd), limits not applied */
static void fold_at(const Pose *P, const Elbow *e, double th1, int s, double d, double *q) {
    Elbow f = *e;
    f.delta = d;
    f.cd = cos(d);
    f.sd = sin(d);
    q[0] = th1;
    q[1] = wrap(s == 0 ? e->gamma + d : e->gamma - d, P->lo[1]);
    q[3] = e->th4;
    forearm_and_wrist(P, &f, s, 0, q);
}

/* closed_form._linear_range: the δ' within [dlo, dhi] where q0 + g (δ' − d0) is within the
 * limits (a quarter LIMIT_TOL; else θ3's and θ5's conditioned_tol too; else the middle of the
 * range at half LIMIT_TOL, one point) into ab; 0 where none */
static int linear_range(const Pose *P, const double *q0, const double *g, double d0, double dlo, double dhi,
                        double *ab) {
    static const int J[5] = {1, 2, 4, 5, 6};
    double x[6], gg[6], lo[6], hi[6];
    int jj[6];
    for (int k = 0; k < 5; k++) {
        int j = J[k];
        double m = 0.5 * (P->lo[j] + P->hi[j]);
        x[k] = m + (pymod(q0[j] - m + PI, TWO_PI) - PI);
        gg[k] = g[j];
        lo[k] = P->lo[j];
        hi[k] = P->hi[j];
        jj[k] = j;
    }
    x[5] = x[1] + x[2];
    gg[5] = g[2] + g[4];
    lo[5] = P->lo[2] + P->lo[4];
    hi[5] = P->hi[2] + P->hi[4];
    jj[5] = 0;
    double cond = conditioned_tol(sin(q0[3]));
    for (int pass = 0; pass < 3; pass++) {
        double base = pass < 2 ? 0.25 * LIMIT_TOL : 0.5 * LIMIT_TOL;
        double extra = pass == 0 ? 0.0 : cond, a = dlo, b = dhi;
        for (int k = 0; k < 6; k++) {
            double t = base + ((jj[k] == 2 || jj[k] == 4) ? extra : 0.0);
            if (gg[k] == 0.0) {
                if (!(lo[k] - t <= x[k] && x[k] <= hi[k] + t)) {
                    a = 1.0;
                    b = 0.0;
                }
                continue;
            }
            double u = d0 + (lo[k] - t - x[k]) / gg[k], v = d0 + (hi[k] + t - x[k]) / gg[k];
            a = dmax(a, dmin(u, v));
            b = dmin(b, dmax(u, v));
        }
        if (a <= b) {
            ab[0] = pass < 2 ? a : 0.5 * (a + b);
            ab[1] = pass < 2 ? b : 0.5 * (a + b);
            return 1;
        }
    }
    return 0;
}

/* closed_form._band_candidates: members of δ's band from the linear model through q0 = the member
 * at d0, appended to qs from index n; the new count (found: the model has a range within the
 * limits; the last member appended is the one nearest d0, when there is one) */
static int band_candidates(const Pose *P, const Elbow *e, double th1, int s, const double *q0, double d0,
                           const double *qr, const double *wt, double (*qs)[7], int n, int *found) {
    double h = (e->dhi - e->dlo) / 32.0, d1 = d0 + h <= e->dhi ? d0 + h : d0 - h, q1[7], g[7], ab[2];
    for (int it = 0; it < 2; it++) {
        fold_at(P, e, th1, s, d1, q1);
        for (int j = 0; j < 7; j++) g[j] = (pymod(q1[j] - q0[j] + PI, TWO_PI) - PI) / (d1 - d0);
        int span = linear_range(P, q0, g, d0, e->dlo, e->dhi, ab);
        if (qr) {
            double num = 0.0, den = 0.0;
            for (int j = 0; j < 7; j++) den += wt[j] * g[j] * g[j];
            if (den > 0.0) {
                for (int j = 0; j < 7; j++) num += wt[j] * g[j] * (pymod(q0[j] - qr[j] + PI, TWO_PI) - PI);
                double lo = span ? ab[0] : e->dlo, hi = span ? ab[1] : e->dhi;
                fold_at(P, e, th1, s, clamp(d0 - num / den, lo, hi), qs[n++]);
            }
        }
        *found = span;
        if (!span) return n;
        double d = clamp(d0, ab[0], ab[1]);
        if (d == d0) return n;
        fold_at(P, e, th1, s, d, qs[n]);
        if (within(P, qs[n++], ALL, 7, sin(q0[3]))) return n;
        d1 = d;
    }
    return n;
}

/* closed_form.fold_member: branch s at a fold or a banded elbow, the member of δ's band within the
 * limits (with qr, wt: the one of least D = Σ w (q − qr)²) into q; 1 when it is within */
static int fold_pick(const Pose *P, const Elbow *e0, double th1, int s, const double *qr, const double *wt, double *q) {
    double sig = s == 0 ? 1.0 : -1.0, qs[10][7];
    Elbow band = *e0, *e = &band;
    { /* closed_form.pose_band */
        double h = dmin(EPS, BAND_POSE * P->lf * e0->s4 / ((P->lu + P->lf) * (P->lu + P->lf)));
        band.dlo = acos(dmin(1.0, e0->cd + h));
        band.dhi = acos(dmax(-1.0, e0->cd - h));
    }
    /* the computed δ as on the regular path (its cos and sin from k/r, not from acos; snapped
     * onto θ2's limit off a fold) */
    Elbow f = *e;
    if (!e->fold) snap_theta2(P, e, s, &f);
    qs[0][0] = th1;
    qs[0][1] = wrap(s == 0 ? f.gamma + f.delta : f.gamma - f.delta, P->lo[1]);
    qs[0][3] = e->th4;
    forearm_and_wrist(P, &f, s, 0, qs[0]);
    double s4 = sin(qs[0][3]);
    int in0 = within(P, qs[0], ALL, 7, s4);
    if (!qr && in0 && margin_of(P, qs[0]) >= (e->fold ? -KEEP : 0.0)) {
        memcpy(q, qs[0], sizeof(qs[0]));
        return 1;
    }
    int n = 1;
    if (!e->fold && e->dhi > e->dlo && !qr && e->s4 != 0.0) { /* closed_form._beyond_reach */
        double reach = (e->dhi - e->dlo) * P->lu / (P->lf * e->s4);
        if (dmin(margin_of(P, qs[0]), joint_margin(P, 1, qs[0][1])) < -REACH_GAIN * reach) {
            memcpy(q, qs[0], sizeof(qs[0]));
            return in0;
        }
    }
    if (!e->fold && e->dhi > e->dlo) { /* off a fold the linear model first */
        int found = 0;
        n = band_candidates(P, e, th1, s, qs[0], f.delta, qr, wt, qs, n, &found);
        if (!qr) {
            if (n > 1 && within(P, qs[n - 1], ALL, 7, s4)) {
                memcpy(q, qs[n - 1], sizeof(qs[0]));
                return 1;
            }
            if (in0 || !found) {
                memcpy(q, qs[0], sizeof(qs[0]));
                return in0;
            }
        }
    }
    int e0i = n; /* the θ2-limit members, then the band's ends */
    for (int k = 0; k < 2; k++) {
        double lim = k == 0 ? P->lo[1] : P->hi[1];
        fold_at(P, e, th1, s, clamp(sig * (pymod(lim - e->gamma + PI, TWO_PI) - PI), e->dlo, e->dhi), qs[n++]);
    }
    fold_at(P, e, th1, s, e->dlo, qs[n++]);
    fold_at(P, e, th1, s, e->dhi, qs[n++]);
    if (qr && e->dhi > e->dlo) {
        double num = 0.0, den = 0.0, h = e->dhi - e->dlo;
        const double *a = qs[e0i + 2], *b = qs[e0i + 3];
        for (int j = 0; j < 7; j++) {
            double g = (pymod(b[j] - a[j] + PI, TWO_PI) - PI) / h;
            den += wt[j] * g * g;
            num += wt[j] * g * (pymod(a[j] - qr[j] + PI, TWO_PI) - PI);
        }
        if (den > 0.0) fold_at(P, e, th1, s, clamp(e->dlo - num / den, e->dlo, e->dhi), qs[n++]);
    }
    if (e->fold && e->dhi > e->dlo) {
        int found = 0;
        n = band_candidates(P, e, th1, s, qs[0], e->delta, qr, wt, qs, n, &found);
    }
    int best = -1, best_in = 0;
    double best_d = INFINITY;
    for (int k = 0; k < n; k++) {
        int in = within(P, qs[k], ALL, 7, sin(qs[k][3]));
        double d = 0.0; /* without qr: 0 inside by −KEEP, else 1 (closed_form.fold_member) */
        if (qr)
            for (int j = 0; j < 7; j++) d += wt[j] * (qs[k][j] - qr[j]) * (qs[k][j] - qr[j]);
        else
            d = margin_of(P, qs[k]) >= -KEEP ? 0.0 : 1.0;
        if (best < 0 || (in && !best_in) || (in == best_in && d < best_d)) {
            best = k;
            best_in = in;
            best_d = d;
        }
    }
    memcpy(q, qs[best], sizeof(qs[best]));
    return best_in;
}

/* one branch at one θ1: exists, θ1/θ2/θ4 within limits (base), all within (ok), margins of
 * θ3, θ5, θ6, θ7 (each its own signed distance), q unclipped */
typedef struct {
    int exists, base, ok;
    double mg[4];
    double q[7];
} Point;

static void evaluate_branch(const Pose *P, const Elbow *e, double th1, int s, Point *pt) {
    double *q = pt->q;
    if (e->fold || e->banded) { /* the branches meet, or the band moves θ3, θ5: its member within the limits */
        pt->exists = 1;
        pt->ok = fold_pick(P, e, th1, s, NULL, NULL, q);
        pt->base = within(P, q, CLOSED, 3, e->s4);
        scanned_margins(P, q, e->s4, pt->mg);
        return;
    }
    Elbow f;
    snap_theta2(P, e, s, &f);
    q[0] = th1;
    q[1] = wrap(s == 0 ? f.gamma + f.delta : f.gamma - f.delta, P->lo[1]);
    q[3] = e->th4;
    pt->exists = 1;
    pt->ok = 0;
    pt->base = within(P, q, CLOSED, 3, e->s4);
    if (!pt->base) { /* the wrist is not needed where θ1, θ2 or θ4 already fail */
        q[2] = q[4] = q[5] = q[6] = NAN;
        return;
    }
    forearm_and_wrist(P, &f, s, 0, q);
    pt->ok = within(P, q, ALL, 7, e->s4);
    scanned_margins(P, q, e->s4, pt->mg);
}

/* branch s at θ1 (s = 2: both, into pt[0] and pt[1]) */
static void evaluate(const Pose *P, double th1, int s, Point *pt) {
    Elbow e;
    int n = s == 2 ? 2 : 1;
    if (!elbow(P, th1, &e)) {
        for (int k = 0; k < n; k++) pt[k].exists = pt[k].base = pt[k].ok = 0;
        return;
    }
    for (int k = 0; k < n; k++) evaluate_branch(P, &e, th1, n == 2 ? k : s, &pt[k]);
}

/* ---------------------------------------------------------------- closed-form events */

static int quadratic_roots(double a2, double a1, double a0, double *roots) {
    double scale = fmax(fabs(a2), fmax(fabs(a1), fabs(a0)));
    if (scale == 0.0) return 0;
    if (fabs(a2) <= 1e-14 * scale) {
        if (fabs(a1) <= 1e-14 * scale) return 0;
        roots[0] = -a0 / a1;
        return 1;
    }
    double disc = a1 * a1 - 4.0 * a2 * a0;
    if (disc < 0.0) return 0;
    double sq = sqrt(disc);
    double t = -0.5 * (a1 + copysign(sq, a1));
    roots[0] = t / a2;
    if (t != 0.0) {
        roots[1] = a0 / t;
        return 2;
    }
    return 1;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* intervals.closed_form_breakpoints: sorted unique θ1 of the reach, θ4 and θ2 events and
 * θ1's limits (at most 2 + 3·5 values) */
static double event_error(const Pose *P, double th);

/* intervals.closed_form_breakpoints into pts (room for 2 + 5 (3 + 2 DOUBLE_PROBES)); count */
static int breakpoints(const Pose *P, double *pts) {
    double ls = P->ls, lu = P->lu, lf = P->lf;
    double wx = P->w[0], wy = P->w[1], wz = P->w[2];
    double rho = sqrt(wx * wx + wy * wy);
    double lo1 = P->lo[0], hi1 = P->hi[0];
    double cs[5];
    int nc = 0;
    if (rho > 1e-12) {
        double k0 = rho * rho + ls * ls + wz * wz + lu * lu - lf * lf;
        double a2 = rho * rho * (ls * ls / (lu * lu) - 1.0);
        double a1 = ls * rho * (2.0 - k0 / (lu * lu));
        double a0 = k0 * k0 / (4.0 * lu * lu) - ls * ls - wz * wz;
        nc = quadratic_roots(a2, a1, a0, cs);
        double d2max = lu * lu + lf * lf + 2.0 * lu * lf * cos(P->hi[3]);
        cs[nc++] = (rho * rho + ls * ls + wz * wz - d2max) / (2.0 * ls * rho);
        cs[nc++] = (k0 + 2.0 * lu * wz) / (2.0 * ls * rho);
        cs[nc++] = (k0 - 2.0 * lu * wz) / (2.0 * ls * rho);
    }
    double psi = atan2(wy, wx);
    int n = 0;
    pts[n++] = lo1;
    pts[n++] = hi1;
    for (int i = 0; i < nc; i++) {
        /* a root within DOUBLE_ROOT of ±1: the event's two θ1 meet at ψ (ψ + π), where the
         * condition can hold at that one point only (intervals.closed_form_breakpoints) */
        if (fabs(fabs(cs[i]) - 1.0) <= DOUBLE_ROOT) {
            double th = pymod((cs[i] > 0.0 ? psi : psi + PI) + PI, TWO_PI) - PI;
            if (lo1 < th && th < hi1) {
                pts[n++] = th;
                double e = event_error(P, th); /* and θ1 at its rounding E / 8^k on either side */
                for (int k = 0; k < DOUBLE_PROBES; k++) {
                    double x[2] = {th - e / pow(8.0, k), th + e / pow(8.0, k)};
                    for (int j = 0; j < 2; j++)
                        if (lo1 < x[j] && x[j] < hi1) pts[n++] = x[j];
                }
            }
        }
        if (!(cs[i] >= -1.0 && cs[i] <= 1.0)) continue;
        double a = acos(cs[i]);
        double ths[2] = {psi + a, psi - a};
        for (int k = 0; k < 2; k++) {
            double th = pymod(ths[k] + PI, TWO_PI) - PI;
            if (lo1 < th && th < hi1) pts[n++] = th;
        }
    }
    qsort(pts, n, sizeof(double), cmp_double);
    int m = 0;
    for (int i = 0; i < n; i++)
        if (m == 0 || pts[i] != pts[m - 1]) pts[m++] = pts[i];
    return m;
}

/* intervals._closed_form_ok: reach, θ2 and θ4 hold at θ1 for at least one branch */
static int closed_form_ok(const Pose *P, double th1) {
    double ls = P->ls, lu = P->lu, lf = P->lf;
    double wx = P->w[0], wy = P->w[1], wz = P->w[2];
    double c1 = cos(th1), s1 = sin(th1);
    double vx = wx - ls * c1, vy = wy - ls * s1;
    double d2 = vx * vx + vy * vy + wz * wz;
    double c4 = (d2 - lu * lu - lf * lf) / (2.0 * lu * lf);
    double a = c1 * wx + s1 * wy - ls, b = -wz;
    double rr = sqrt(a * a + b * b);
    double k = (d2 + lu * lu - lf * lf) / (2.0 * lu);
    if (rr == 0.0 || fabs(k) > rr || c4 > 1.0 || acos(fmax(c4, -1.0)) > P->hi[3] + LIMIT_TOL) return 0;
    double gamma = atan2(b, a), delta = acos(k / rr);
    double lo2 = P->lo[1], hi2 = P->hi[1];
    return lo2 + pymod(gamma + delta - lo2, TWO_PI) <= hi2 || lo2 + pymod(gamma - delta - lo2, TWO_PI) <= hi2;
}

/* ---------------------------------------------------------------- the grid */

typedef struct {
    int n, cap;
    double *th;
    Point *pt; /* 2 per θ1: pt[2 i + s] */
} Grid;

static int grid_reserve(Grid *g, int cap) {
    if (cap <= g->cap) return 1;
    double *th = realloc(g->th, (size_t)cap * sizeof(double));
    if (!th) return 0;
    g->th = th;
    Point *pt = realloc(g->pt, (size_t)cap * 2 * sizeof(Point));
    if (!pt) return 0;
    g->pt = pt;
    g->cap = cap;
    return 1;
}

static void grid_free(Grid *g) {
    free(g->th);
    free(g->pt);
    g->th = NULL;
    g->pt = NULL;
    g->n = g->cap = 0;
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

/* intervals.scan_theta1, grid part: breakpoints, then at least 3 cells between two of them
 * (step ≤ (θ1max − θ1min)/n_scan) where the closed-form conditions hold at their middle;
 * a window keeps the points of that same grid inside it, and its two ends */
static int build_grid(const Pose *P, const double *window, int n_scan, const double *known, Grid *g) {
    double bps[96];
    int nb = breakpoints(P, bps);
    double step = (P->hi[0] - P->lo[0]) / n_scan;
    int ms[96];
    int total = 1;
    for (int i = 0; i + 1 < nb; i++) {
        double a = bps[i], b = bps[i + 1];
        int m = 2;
        if (closed_form_ok(P, 0.5 * (a + b))) {
            double c = ceil((b - a) / step);
            m = c > 3.0 ? (int)c : 3;
        }
        ms[i] = m;
        total += m;
    }
    if (!grid_reserve(g, total + 64)) return 0;
    int n = 0;
    g->th[n++] = bps[0];
    for (int i = 0; i + 1 < nb; i++) {
        double a = bps[i], b = bps[i + 1], d = (b - a) / ms[i];
        for (int k = 1; k < ms[i]; k++) g->th[n++] = a + k * d;
        g->th[n++] = b;
    }
    if (window) {
        double lo_w = fmax(window[0], P->lo[0]), hi_w = fmin(window[1], P->hi[0]);
        if (hi_w - lo_w < 1e-9) {
            double mid = 0.5 * (lo_w + hi_w);
            lo_w = fmax(mid - 1e-9, P->lo[0]);
            hi_w = fmin(mid + 1e-9, P->hi[0]);
        }
        int k = 0;
        double *th = g->th;
        int first = 0;
        while (first < n && th[first] <= lo_w) first++;
        th[k++] = lo_w; /* th[0] ≤ lo_w, so first ≥ 1: the copy never overtakes its source */
        for (int i = first; i < n && th[i] < hi_w; i++) th[k++] = th[i];
        th[k++] = hi_w;
        n = k;
    }
    /* scan_theta1's known: a θ1 with a solution within the limits joins the grid */
    if (known && g->th[0] < *known && *known < g->th[n - 1]) {
        int i = n;
        while (g->th[i - 1] > *known) i--;
        if (g->th[i - 1] != *known) {
            memmove(g->th + i + 1, g->th + i, (size_t)(n - i) * sizeof(double));
            g->th[i] = *known;
            n++;
        }
    }
    g->n = n;
    for (int i = 0; i < n; i++) evaluate(P, g->th[i], 2, &g->pt[2 * i]);
    return 1;
}

/* the margins of θ3, θ5, θ6, θ7 of branch s at θ1 as evaluate_branch gives them, also where θ1,
 * θ2 or θ4 fail (which evaluate skips); NaN where the branch does not exist */
static void margins_at(const Pose *P, double th1, int s, double *mg) {
    Elbow e;
    double q[7];
    if (!elbow(P, th1, &e)) {
        for (int i = 0; i < 4; i++) mg[i] = NAN;
        return;
    }
    forearm_and_wrist(P, &e, s, 0, q);
    scanned_margins(P, q, e.s4, mg);
}

/* intervals._section_search for one bracket [a, b] of branch s: maximize v = sign × (smallest
 * margin) by 33-point sections until a point of the opposite feasibility appears (a window:
 * one with v ≥ END_SLACK), or the samples show v cannot reach that; the points of opposite
 * feasibility found are pushed onto hits */
static int section_search(const Pose *P, double a, double b, int s, double sign, Vec *hits) {
    double pts[SECTIONS], val[SECTIONS], mgs[SECTIONS][4];
    for (int round = 0; round < MAX_ROUNDS; round++) {
        int hit = 0;
        for (int k = 0; k < SECTIONS; k++) {
            double frac = (double)k / (SECTIONS - 1);
            pts[k] = a + (b - a) * frac;
            Point pt;
            evaluate(P, pts[k], s, &pt);
            if (pt.ok == (sign > 0)) {
                hit = 1;
                if (!vec_push(hits, pts[k])) return 0;
            }
            if (pt.base) {
                double m = dmin(dmin(pt.mg[0], pt.mg[1]), dmin(pt.mg[2], pt.mg[3]));
                val[k] = sign * m;
                for (int i = 0; i < 4; i++) mgs[k][i] = pt.mg[i];
            } else {
                val[k] = -INFINITY;
                margins_at(P, pts[k], s, mgs[k]);
            }
        }
        int j = 0;
        for (int k = 1; k < SECTIONS; k++)
            if (val[k] > val[j]) j = k;
        int jl = j > 0 ? j - 1 : 0, jr = j < SECTIONS - 1 ? j + 1 : SECTIONS - 1;
        double s1 = fabs(val[j] - val[jl]), s2 = fabs(val[jr] - val[j]);
        double change = fmax(isfinite(s1) ? s1 : 0.0, isfinite(s2) ? s2 : 0.0);
        /* a maximum at a bracket end zooms into the end section: the peak can sit within it;
         * a window goes on until a point the end refinement accepts (val ≥ END_SLACK) */
        int done = sign > 0 ? val[j] >= END_SLACK : hit;
        double target = sign > 0 ? END_SLACK : 0.0;
        int reach = val[j] + 2.0 * change >= target;
        if (sign > 0 && !reach) { /* joint by joint (the smallest margin has kinks) */
            int joints = 1;
            for (int i = 0; i < 4; i++) {
                double m0 = mgs[jl][i], m1 = mgs[j][i], m2 = mgs[jr][i];
                double rise = dmax(fabs(m1 - m0), fabs(m2 - m1));
                if (isnan(m0) || isnan(m1) || isnan(m2) || !(dmax(dmax(m0, m1), m2) + 2.0 * rise >= target))
                    joints = 0;
            }
            reach = joints;
        }
        if (done || !reach || !(b - a > BRACKET_TOL)) break;
        double na = pts[jl], nb = pts[jr];
        a = na;
        b = nb;
    }
    return 1;
}

/* the change of each margin of branch s over each cell into d (M − 1, 4): −∞ where an end fails
 * θ1, θ2 or θ4 (the NaN of the Python version, which no comparison below accepts either) */
static void cell_changes(const Grid *g, int s, double (*d)[4]) {
    for (int c = 0; c + 1 < g->n; c++) {
        const Point *p0 = &g->pt[2 * c + s], *p1 = &g->pt[2 * (c + 1) + s];
        for (int k = 0; k < 4; k++) d[c][k] = (p0->base && p1->base) ? fabs(p1->mg[k] - p0->mg[k]) : -INFINITY;
    }
}

/* the margins of θ3, θ5, θ6, θ7 at a grid point all within LIMIT_TOL of their limits (≥ −LIMIT_TOL) */
static int margins_within(const Point *p) {
    for (int k = 0; k < 4; k++)
        if (p->mg[k] + LIMIT_TOL < 0.0) return 0;
    return 1;
}

/* intervals._cell_bounds' S: the largest change of margin k over cell c and its two neighbours */
static double cell_bound(double (*d)[4], int M, int c, int k) {
    int cl = c > 0 ? c - 1 : 0, cr = c + 2 < M ? c + 1 : c;
    return dmax(dmax(d[cl][k], d[c][k]), d[cr][k]);
}

/* intervals._hidden_windows: cells where feasibility may differ from both ends (see there; the
 * margins plus LIMIT_TOL, ≥ 0 where a joint counts as within its limits) */
static int hidden_windows(const Pose *P, const Grid *g, Vec *hits) {
    int M = g->n;
    if (M < 2) return 1;
    double(*d)[4] = malloc((size_t)(M - 1) * sizeof(*d));
    if (!d) return 0;
    int okay = 1;
    for (int s = 0; s < 2 && okay; s++) {
        cell_changes(g, s, d);
        for (int pass = 0; pass < 2 && okay; pass++) { /* windows, then dips (the Python order) */
            for (int c = 0; c + 1 < M; c++) {
                const Point *p0 = &g->pt[2 * c + s], *p1 = &g->pt[2 * (c + 1) + s];
                if (!(p0->base && p1->base)) continue;
                int feas0 = margins_within(p0), feas1 = margins_within(p1);
                if (pass == 0 ? (feas0 || feas1) : !(feas0 && feas1)) continue;
                int search = pass == 0;
                for (int k = 0; k < 4; k++) {
                    double S = cell_bound(d, M, c, k);
                    if (pass == 0) {
                        double m0 = p0->mg[k] + LIMIT_TOL, m1 = p1->mg[k] + LIMIT_TOL;
                        if ((m0 < 0.0 || m1 < 0.0) && !(dmax(m0, m1) + 2.0 * S >= 0.0)) search = 0;
                    } else if (dmin(p0->mg[k], p1->mg[k]) + LIMIT_TOL - 2.0 * S <= 0.0) {
                        search = 1;
                    }
                }
                if (search && !section_search(P, g->th[c], g->th[c + 1], s, pass == 0 ? 1.0 : -1.0, hits))
                    okay = 0;
            }
        }
    }
    free(d);
    return okay;
}

/* merge the hidden-window points into the (sorted) grid and evaluate them */
static int grid_insert(const Pose *P, Grid *g, Vec *hits) {
    if (!hits->n) return 1;
    qsort(hits->v, hits->n, sizeof(double), cmp_double);
    int n = g->n, m = hits->n;
    if (!grid_reserve(g, n + m)) return 0;
    int i = n - 1, k = m - 1, out = n + m - 1;
    while (k >= 0) {
        if (i >= 0 && g->th[i] > hits->v[k]) {
            g->th[out] = g->th[i];
            g->pt[2 * out] = g->pt[2 * i];
            g->pt[2 * out + 1] = g->pt[2 * i + 1];
            i--;
        } else {
            g->th[out] = hits->v[k];
            evaluate(P, hits->v[k], 2, &g->pt[2 * out]);
            k--;
        }
        out--;
    }
    g->n = n + m;
    return 1;
}

/* intervals._refine_ends: one bracket (good feasible, bad infeasible) moved to the
 * feasibility change by Illinois regula falsi on the margin, or bisection by an event; an
 * end at a θ2 or θ4 event moved past it by at most its rounding (intervals._past_event) */
static void base_and_f(const Pose *P, double th, int s, int *exists, int *base, double *f) {
    double q[7];
    if (!branch(P, th, s, q)) {
        *exists = *base = 0;
        *f = -1.0;
        return;
    }
    *exists = 1;
    *base = P->lo[0] - LIMIT_TOL <= th && th <= P->hi[0] + LIMIT_TOL && q[1] <= P->hi[1] + LIMIT_TOL &&
            q[3] <= P->hi[3] + LIMIT_TOL;
    *f = margin_of(P, q) - END_SLACK;
}

/* intervals._refine_ends' past: f with θ2's and θ4's margins (−inf: no branch); ok: f ≥ 0 */
static int past(const Pose *P, double th, int s, double *f) {
    double q[7];
    if (!branch(P, th, s, q) || !(P->lo[0] - LIMIT_TOL <= th && th <= P->hi[0] + LIMIT_TOL)) {
        *f = -INFINITY;
        return 0;
    }
    double m = dmin(margin_of(P, q), dmin(joint_margin(P, 1, q[1]), P->hi[3] - q[3]));
    *f = m - END_SLACK;
    return m >= END_SLACK;
}

/* intervals._event_error: the rounding bound of a θ2 / θ4 event's θ1, at most √(2 |δc|) (that
 * at a double root) */
static double event_error(const Pose *P, double th) {
    double wx = P->w[0], wy = P->w[1], wz = P->w[2];
    double rho = sqrt(wx * wx + wy * wy);
    if (rho <= 1e-12) return 0.0;
    double sn = fabs(sin(th - atan2(wy, wx)));
    double terms = rho * rho + P->ls * P->ls + wz * wz + P->lu * P->lu + P->lf * P->lf + 2.0 * P->lu * fabs(wz);
    double dc = EVENT_ULPS * ULP * terms / (2.0 * P->ls * rho), root = sqrt(2.0 * dc);
    if (sn * sn <= 2.0 * DOUBLE_ROOT) return root;
    return dmin(dc / sn, root);
}

/* intervals._past_event */
static double past_event(const Pose *P, double a, double b, int s, double E) {
    double lim = dmin(E, 0.5 * fabs(b - a));
    if (!(lim > 0.0)) return a;
    double x0 = a, d = b > a ? 1.0 : -1.0, h = dmin(PROBE_FIRST, lim), f, f_a = 0.0, f_b, c, fc;
    int have_a = 0;
    for (;;) {
        if (!past(P, x0 + d * h, s, &f)) {
            b = x0 + d * h;
            f_b = f;
            break;
        }
        a = x0 + d * h;
        f_a = f;
        have_a = 1;
        if (h >= lim) return a;
        h = dmin(8.0 * h, lim);
    }
    int side = 0;
    for (int it = 0; it < MAX_ITER; it++) {
        if (fabs(b - a) <= BRACKET_TOL) break;
        if (have_a && isfinite(f_b) && f_a > f_b) {
            c = b - f_b * (b - a) / (f_b - f_a);
            double w = fabs(b - a);
            c = fmin(fmax(c, fmin(a, b) + 0.01 * w), fmax(a, b) - 0.01 * w);
        } else {
            c = 0.5 * (a + b);
        }
        if (past(P, c, s, &fc)) {
            a = c;
            f_a = fc;
            have_a = 1;
            if (side == 1) f_b *= 0.5;
            side = 1;
        } else {
            b = c;
            f_b = fc;
            if (side == -1 && have_a) f_a *= 0.5;
            side = -1;
        }
    }
    return a;
}

static double refine_end(const Pose *P, double a, double b, int s) {
    int ex_b, base_b, ex_c, base_c;
    double fa, fb, fc, c;
    base_and_f(P, a, s, &ex_c, &base_c, &fa);
    base_and_f(P, b, s, &ex_b, &base_b, &fb);
    if (!base_b) {
        base_and_f(P, 0.5 * (a + b), s, &ex_c, &base_c, &fc);
        if (!base_c) return past_event(P, a, b, s, event_error(P, a)); /* a reach end too */
        c = b + (a - b) * 1e-11 / fabs(b - a);
        base_and_f(P, c, s, &ex_c, &base_c, &fc);
        if (base_c && fc >= 0.0) {
            a = c;
            fa = fc;
        }
    }
    int side = 0;
    for (int it = 0; it < MAX_ITER; it++) {
        if (fabs(b - a) <= BRACKET_TOL) break;
        if (base_b && fa > fb) {
            c = b - fb * (b - a) / (fb - fa);
            double w = fabs(b - a);
            c = fmin(fmax(c, fmin(a, b) + 0.01 * w), fmax(a, b) - 0.01 * w);
        } else {
            c = 0.5 * (a + b);
        }
        base_and_f(P, c, s, &ex_c, &base_c, &fc);
        if (base_c && fc >= 0.0) {
            a = c;
            fa = fc;
            if (side == 1) fb *= 0.5;
            side = 1;
        } else {
            b = c;
            if (base_c) fb = fc;
            base_b = base_c;
            if (side == -1) fa *= 0.5;
            side = -1;
        }
    }
    return a;
}

/* intervals._refine: the runs of feasible grid points of branch s, ends refined, into
 * iv[2 k], iv[2 k + 1] (room for one per run); returns their count */
static int refine(const Pose *P, const Grid *g, int s, double *iv) {
    int n = 0, M = g->n;
    for (int i = 0; i < M; i++) {
        if (!g->pt[2 * i + s].ok || (i > 0 && g->pt[2 * (i - 1) + s].ok)) continue;
        int e = i;
        while (e + 1 < M && g->pt[2 * (e + 1) + s].ok) e++;
        double lo = i > 0 ? refine_end(P, g->th[i], g->th[i - 1], s) : g->th[i];
        double hi = e < M - 1 ? refine_end(P, g->th[e], g->th[e + 1], s) : g->th[e];
        iv[2 * n] = lo;
        iv[2 * n + 1] = hi;
        n++;
        i = e;
    }
    return n;
}

/* intervals._subdivide: cells over which a margin changes by Δ > SMOOTH are cut into
 * min(⌈Δ / SMOOTH⌉, SUBDIV_MAX) equal sub-cells, for up to SUBDIV_ROUNDS rounds */
static int subdivide(const Pose *P, Grid *g) {
    for (int round = 0; round < SUBDIV_ROUNDS; round++) {
        Vec add = {0, 0, NULL};
        for (int c = 0; c + 1 < g->n; c++) {
            double change = 0.0;
            for (int s = 0; s < 2; s++) {
                const Point *p0 = &g->pt[2 * c + s], *p1 = &g->pt[2 * (c + 1) + s];
                if (!(p0->base && p1->base)) continue;
                for (int k = 0; k < 4; k++) change = dmax(change, fabs(p1->mg[k] - p0->mg[k]));
            }
            double kk = ceil(change / SMOOTH);
            int k = kk < SUBDIV_MAX ? (int)kk : SUBDIV_MAX;
            double a = g->th[c], b = g->th[c + 1];
            for (int i = 1; i < k; i++)
                if (!vec_push(&add, a + (b - a) * ((double)i / k))) {
                    free(add.v);
                    return 0;
                }
        }
        int n_add = add.n, okay = grid_insert(P, g, &add);
        free(add.v);
        if (!okay) return 0;
        if (!n_add) break;
    }
    return 1;
}

/* intervals._split_mixed: a cell whose ends differ in feasibility (both within θ1, θ2, θ4) where
 * a joint within its limits at both ends could leave them inside (min of its margins plus
 * LIMIT_TOL at the ends − 2 S ≤ 0) is cut into MIXED_SPLIT equal sub-cells, up to
 * SUBDIV_ROUNDS rounds: a window or dip there then lies in a cell whose ends agree */
static int split_mixed(const Pose *P, Grid *g) {
    for (int round = 0; round < SUBDIV_ROUNDS; round++) {
        int M = g->n;
        if (M < 2) return 1;
        double(*ds)[4] = malloc((size_t)(M - 1) * sizeof(*ds));
        int *cut = calloc((size_t)(M - 1), sizeof(int));
        if (!ds || !cut) {
            free(ds);
            free(cut);
            return 0;
        }
        for (int s = 0; s < 2; s++) {
            cell_changes(g, s, ds);
            for (int c = 0; c + 1 < M; c++) {
                const Point *p0 = &g->pt[2 * c + s], *p1 = &g->pt[2 * (c + 1) + s];
                if (!(p0->base && p1->base)) continue;
                if (margins_within(p0) == margins_within(p1)) continue;
                for (int k = 0; k < 4; k++) {
                    double m0 = p0->mg[k] + LIMIT_TOL, m1 = p1->mg[k] + LIMIT_TOL;
                    if (!(m0 < 0.0) && !(m1 < 0.0) && dmin(m0, m1) - 2.0 * cell_bound(ds, M, c, k) <= 0.0) cut[c] = 1;
                }
            }
        }
        Vec add = {0, 0, NULL};
        int okay = 1;
        for (int c = 0; c + 1 < M && okay; c++) {
            if (!cut[c]) continue;
            double a = g->th[c], b = g->th[c + 1];
            for (int i = 1; i < MIXED_SPLIT && okay; i++) okay = vec_push(&add, a + (b - a) * ((double)i / MIXED_SPLIT));
        }
        free(ds);
        free(cut);
        int n_add = add.n;
        okay = okay && grid_insert(P, g, &add);
        free(add.v);
        if (!okay) return 0;
        if (!n_add) break;
    }
    return 1;
}

/* the whole scan: grid, hidden windows, and the refined intervals of both branches */
typedef struct {
    Grid g;
    double *iv[2];
    int niv[2];
} Scan;

static void scan_free(Scan *sc) {
    grid_free(&sc->g);
    free(sc->iv[0]);
    free(sc->iv[1]);
    sc->iv[0] = sc->iv[1] = NULL;
}

static int run_scan(const Pose *P, const double *window, int n_scan, const double *known, Scan *sc) {
    memset(sc, 0, sizeof(*sc));
    Vec hits = {0, 0, NULL};
    int okay = build_grid(P, window, n_scan, known, &sc->g) && subdivide(P, &sc->g) && split_mixed(P, &sc->g) && hidden_windows(P, &sc->g, &hits) &&
               grid_insert(P, &sc->g, &hits);
    free(hits.v);
    if (!okay) return 0;
    for (int s = 0; s < 2; s++) {
        int runs = 0;
        for (int i = 0; i < sc->g.n; i++)
            runs += sc->g.pt[2 * i + s].ok && !(i > 0 && sc->g.pt[2 * (i - 1) + s].ok);
        sc->iv[s] = malloc((size_t)(2 * runs + 2) * sizeof(double));
        if (!sc->iv[s]) return 0;
        sc->niv[s] = refine(P, &sc->g, s, sc->iv[s]);
    }
    return 1;
}

/* ---------------------------------------------------------------- nearest */

typedef struct {
    const Pose *P;
    const double *qr, *wt;
    int s;
    int in_u;        /* the argument is u = √|θ1 − end|: θ1 = end + sgn u² (a reach end) */
    double end, sgn;
} Dist;

static double dist(const Dist *D, double th, double *q) {
    double buf[7];
    double *x = q ? q : buf;
    if (D->in_u) th = D->end + D->sgn * th * th;
    if (!branch_near(D->P, th, D->s, D->qr, D->wt, x)) return NAN;
    double v = 0.0;
    for (int j = 0; j < 7; j++) v += D->wt[j] * (x[j] - D->qr[j]) * (x[j] - D->qr[j]);
    return v;
}

/* armar._newton_min: safeguarded Newton for min D on [a, b] inside the interval [lo, hi] */
static double newton_min(const Dist *D, double t, double a, double b, double lo, double hi) {
    double a0 = a, b0 = b;
    int checked_a = 0, checked_b = 0;
    for (int it = 0; it < NEWTON_ITERS; it++) {
        double h = fmax(fmin(FD_STEP, fmin(0.1 * (t - lo), 0.1 * (hi - t))), 1e-12);
        double dm = dist(D, t - h, NULL), d0 = dist(D, t, NULL), dp = dist(D, t + h, NULL);
        double d1 = (dp - dm) / (2.0 * h);
        double d2 = (dp - 2.0 * d0 + dm) / (h * h);
        if (d1 > 0) b = t;
        else if (d1 < 0) a = t;
        double nw = (d2 > 0 && isfinite(d1)) ? t - d1 / d2 : 0.5 * (a + b);
        if (!(a < nw && nw < b) || it >= 2) {
            int use_b = d1 < 0 && b == b0, use_a = d1 > 0 && a == a0;
            if ((use_b && !checked_b) || (!use_b && use_a && !checked_a)) {
                double end = use_b ? b0 : a0;
                if (use_b) checked_b = 1;
                else checked_a = 1;
                double e = fmax(fmin(FD_STEP, 0.1 * (b - a)), 1e-12);
                double inner = use_b ? end - e : end + e;
                double d_end = dist(D, end, NULL);
                if (d_end < dist(D, inner, NULL) && d_end <= d0) return end;
            }
        }
        if (!(a < nw && nw < b)) nw = 0.5 * (a + b);
        if (fabs(nw - t) < 1e-12 || b - a < 1e-12) return nw;
        t = nw;
    }
    return t;
}

typedef struct {
    double val, t;
    int s;
    double q[7];
} Result;

typedef struct {
    double dgrid, bound;
    int s;
    double t0, a, b, lo, hi;
    double end; /* the cell's reach end (solver._edge_cells), or NAN */
} Candidate;

static int cmp_candidate(const void *x, const void *y) {
    const Candidate *u = x, *v = y;
    const double ku[7] = {u->dgrid, u->bound, (double)u->s, u->t0, u->a, u->b, u->lo};
    const double kv[7] = {v->dgrid, v->bound, (double)v->s, v->t0, v->a, v->b, v->lo};
    for (int i = 0; i < 7; i++)
        if (ku[i] != kv[i]) return ku[i] < kv[i] ? -1 : 1;
    return (u->hi > v->hi) - (u->hi < v->hi);
}

typedef struct {
    int n, cap;
    void *v;
    size_t size;
} List;

static void *list_push(List *l) {
    if (l->n == l->cap) {
        int cap = l->cap ? 2 * l->cap : 32;
        void *p = realloc(l->v, (size_t)cap * l->size);
        if (!p) return NULL;
        l->v = p;
        l->cap = cap;
    }
    return (char *)l->v + (size_t)(l->n++) * l->size;
}

/* ArmarIK._nearest_in (no restriction): 0 found (q, s, θ1 written), 1 no candidate, 2 no
 * candidate within the limits, -1 memory */
static int nearest_in(const Pose *P, const Scan *sc, const double *qr, const double *wt, double *q_out,
                      double *info) {
    const Grid *g = &sc->g;
    int M = g->n;
    List results = {0, 0, NULL, sizeof(Result)}, cands = {0, 0, NULL, sizeof(Candidate)};
    double upper_bound = INFINITY;
    int status = 0;
    double *d = malloc((size_t)(M > 0 ? M : 1) * sizeof(double));
    if (!d) return -1;
    for (int s = 0; s < 2 && status == 0; s++) {
        int niv = sc->niv[s];
        const double *iv = sc->iv[s];
        if (!niv) continue;
        Dist D = {P, qr, wt, s, 0, 0.0, 0.0};
        /* distances on the grid, from the clipped feasible configurations */
        for (int i = 0; i < M; i++) {
            const Point *pt = &g->pt[2 * i + s];
            if (!pt->ok) {
                d[i] = INFINITY;
                continue;
            }
            double v = 0.0;
            for (int j = 0; j < 7; j++) {
                double x = clamp(pt->q[j], P->lo[j], P->hi[j]) - qr[j];
                v += wt[j] * x * x;
            }
            d[i] = v;
        }
        for (int k = 0; k < niv && status == 0; k++) {
            double lo = iv[2 * k], hi = iv[2 * k + 1];
            double ends[2] = {lo, hi}, vals[2] = {NAN, NAN};
            int have[2] = {0, 0};
            for (int e = 0; e < (hi > lo ? 2 : 1); e++) {
                Result r;
                r.val = dist(&D, ends[e], r.q);
                if (isnan(r.val)) continue; /* the branch does not exist there */
                r.t = ends[e];
                r.s = s;
                Result *slot = list_push(&results);
                if (!slot) {
                    status = -1;
                    break;
                }
                *slot = r;
                vals[e] = r.val;
                have[e] = 1;
            }
            if (hi <= lo) {
                have[1] = have[0];
                vals[1] = vals[0];
            }
            /* the first and last cell of the interval */
            int first = -1, last = -1;
            for (int i = 0; i < M; i++)
                if (g->th[i] > lo && g->th[i] < hi) {
                    if (first < 0) first = i;
                    last = i;
                }
            if (!have[0] || !have[1] || status || hi <= lo) continue;
            /* reach ends: the branch stops REACH_PROBE beyond them (searched in u = √|θ1 − end|) */
            int reach[2];
            for (int e = 0; e < 2; e++) reach[e] = isnan(dist(&D, ends[e] + (e == 0 ? -REACH_PROBE : REACH_PROBE), NULL));
            if (first < 0) { /* an interval within one grid cell: search all of it */
                Candidate *c = list_push(&cands);
                if (!c) {
                    status = -1;
                    break;
                }
                c->dgrid = fmin(vals[0], vals[1]);
                c->bound = c->dgrid - 2.0 * fabs(vals[1] - vals[0]);
                c->s = s;
                c->t0 = 0.5 * (lo + hi);
                c->a = c->lo = lo;
                c->b = c->hi = hi;
                c->end = reach[0] ? lo : reach[1] ? hi : NAN;
                continue;
            }
            /* the first (last) grid point beyond EDGE_GAP of the end (solver._edge_cells) */
            int far_first = -1, far_last = -1;
            for (int i = first; i <= last; i++)
                if (g->th[i] > lo + EDGE_GAP && g->th[i] < hi) {
                    far_first = i;
                    break;
                }
            for (int i = last; i >= first; i--)
                if (g->th[i] < hi - EDGE_GAP && g->th[i] > lo) {
                    far_last = i;
                    break;
                }
            for (int e = 0; e < 2; e++) {
                int k = e == 0 ? far_first : far_last;
                double end = ends[e], nxt = k >= 0 ? g->th[k] : ends[1 - e];
                double d_end = vals[e], d_nxt = dist(&D, nxt, NULL);
                if (!isfinite(d_nxt)) continue;
                Candidate *c = list_push(&cands);
                if (!c) {
                    status = -1;
                    break;
                }
                c->dgrid = fmin(d_end, d_nxt);
                c->bound = fmin(d_end, d_nxt) - 2.0 * fabs(d_nxt - d_end);
                c->s = s;
                c->a = fmin(end, nxt);
                c->b = fmax(end, nxt);
                c->t0 = 0.5 * (c->a + c->b);
                c->lo = lo;
                c->hi = hi;
                c->end = reach[e] ? end : NAN;
            }
        }
        if (status) break;
        /* grid local minima inside an interval */
        int kk = -1;
        for (int i = 0; i < M; i++) {
            double th = g->th[i];
            while (kk + 1 < niv && iv[2 * (kk + 1)] <= th) kk++;
            int allowed = kk >= 0 && th <= iv[2 * kk + 1] && isfinite(d[i]);
            if (!allowed) continue;
            upper_bound = fmin(upper_bound, d[i]);
            if (i == 0 || i == M - 1) continue;
            if (!(d[i] <= d[i - 1] && d[i] <= d[i + 1])) continue;
            double lo = iv[2 * kk], hi = iv[2 * kk + 1];
            if (!(lo < th && th < hi)) continue;
            double t_l = g->th[i - 1], t_m = th, t_r = g->th[i + 1];
            double d_l = d[i - 1], d_m = d[i], d_r = d[i + 1];
            double rise = 0.0;
            int any = 0;
            if (isfinite(d_l)) {
                rise = d_l - d_m;
                any = 1;
            }
            if (isfinite(d_r)) rise = any ? fmax(rise, d_r - d_m) : d_r - d_m;
            double t0 = t_m;
            if (isfinite(d_l) && isfinite(d_r)) {
                double den = (t_m - t_l) * (d_m - d_r) - (t_m - t_r) * (d_m - d_l);
                if (den != 0.0) {
                    double num = (t_m - t_l) * (t_m - t_l) * (d_m - d_r) - (t_m - t_r) * (t_m - t_r) * (d_m - d_l);
                    t0 = fmin(fmax(t_m - 0.5 * num / den, t_l), t_r);
                }
            }
            Candidate *c = list_push(&cands);
            if (!c) {
                status = -1;
                break;
            }
            c->dgrid = d_m;
            c->bound = d_m - 2.0 * rise;
            c->s = s;
            c->t0 = t0;
            c->a = fmax(lo, t_l);
            c->b = fmin(hi, t_r);
            c->lo = lo;
            c->hi = hi;
            c->end = NAN;
        }
    }
    free(d);
    if (status == 0 && !results.n && !cands.n) status = 1;
    if (status == 0) {
        for (int i = 0; i < results.n; i++) upper_bound = fmin(upper_bound, ((Result *)results.v)[i].val);
        qsort(cands.v, cands.n, sizeof(Candidate), cmp_candidate);
        int nc = cands.n;
        for (int i = 0; i < nc && status == 0; i++) {
            Candidate c = ((Candidate *)cands.v)[i];
            if (c.bound > upper_bound) continue;
            Dist D = {P, qr, wt, c.s, 0, 0.0, 0.0};
            Result r;
            if (isnan(c.end)) {
                r.t = newton_min(&D, c.t0, c.a, c.b, c.lo, c.hi);
            } else { /* next to a reach event q is √-singular in θ1 and smooth in u */
                Dist Du = {P, qr, wt, c.s, 1, c.end, c.end == c.a ? 1.0 : -1.0};
                double top = sqrt(c.b - c.a);
                double u = newton_min(&Du, sqrt(fabs(c.t0 - c.end)), 0.0, top, 0.0, top);
                r.t = clamp(c.end + Du.sgn * u * u, c.a, c.b);
            }
            r.s = c.s;
            r.val = dist(&D, r.t, r.q);
            if (isnan(r.val)) continue;
            Result *slot = list_push(&results);
            if (!slot) {
                status = -1;
                break;
            }
            *slot = r;
            upper_bound = fmin(upper_bound, r.val);
        }
    }
    if (status == 0) {
        const Result *rs = results.v, *best = NULL;
        for (int i = 0; i < results.n; i++) /* the candidates within the limits only */
            if (within(P, rs[i].q, ALL, 7, sin(rs[i].q[3])) && (!best || rs[i].val < best->val)) best = &rs[i];
        if (!best) {
            status = 2; /* intervals, but no candidate within the limits: an inconsistent scan */
        } else {
            memcpy(q_out, best->q, 7 * sizeof(double));
            clip_q(P, q_out);
            info[0] = best->s;
            info[1] = best->t;
            info[2] = best->val;
        }
    }
    free(results.v);
    free(cands.v);
    return status;
}

/* ---------------------------------------------------------------- entry points */

/* ArmarIK.nearest after input validation: 0 found (q_out (7), info = branch, θ1, D),
 * 1 no solution within the limits, 2 intervals without a candidate within the limits,
 * -1 out of memory */
int armar_nearest(const double *T, const double *arm, const double *qr, const double *wt, int n_scan,
                  double *q_out, double *info) {
    Pose P;
    make_pose(T, arm, &P);
    double sols[4][7]; /* at θ1 = q_ref[0], else at the first probe θ1 ± 0.03·2^i with any */
    int ns = solve_at(&P, qr[0], sols, qr, wt), same = -1;
    double same_dev = SAME_TOL;
    for (int k = 0; k < ns; k++) { /* the nearer of the solutions within SAME_TOL of q_ref */
        double dev = 0.0;
        for (int j = 0; j < 7; j++) dev = fmax(dev, fabs(sols[k][j] - qr[j]));
        if (dev <= same_dev) {
            same = k;
            same_dev = dev;
        }
    }
    if (same >= 0) {
        memcpy(q_out, sols[same], sizeof(sols[same]));
        info[0] = -1.0; /* q_ref itself: branch not looked up */
        info[1] = sols[same][0];
        info[2] = 0.0;
        return 0;
    }
    for (int i = 0; i < PROBE_LEVELS && !ns && wt[0] > 0; i++) {
        double dd = 0.03 * ldexp(1.0, i);
        int n1 = solve_at(&P, qr[0] - dd, sols, qr, wt);
        ns = n1 + solve_at(&P, qr[0] + dd, sols + n1, qr, wt);
    }
    double window[2], known = ns ? sols[0][0] : 0.0; /* a feasible θ1: on the grid */
    int use_window = 0;
    if (ns && wt[0] > 0) {
        double bound = INFINITY;
        for (int k = 0; k < ns; k++) {
            double v = 0.0;
            for (int j = 0; j < 7; j++) v += wt[j] * (sols[k][j] - qr[j]) * (sols[k][j] - qr[j]);
            bound = fmin(bound, v);
        }
        double r = sqrt(bound / wt[0]) * (1 + 1e-9) + 1e-12;
        window[0] = qr[0] - r;
        window[1] = qr[0] + r;
        use_window = 1;
    }
    Scan sc;
    if (!run_scan(&P, use_window ? window : NULL, n_scan, ns ? &known : NULL, &sc)) {
        scan_free(&sc);
        return -1;
    }
    if (use_window && !sc.niv[0] && !sc.niv[1]) {
        scan_free(&sc);
        if (!run_scan(&P, NULL, n_scan, ns ? &known : NULL, &sc)) {
            scan_free(&sc);
            return -1;
        }
    }
    int status = (!sc.niv[0] && !sc.niv[1]) ? 1 : nearest_in(&P, &sc, qr, wt, q_out, info);
    scan_free(&sc);
    return status;
}

/* ArmarIK.scan: the grid theta (M), q (M, 2, 7) clipped and NaN where the branch does not
 * exist, ok (M, 2), and the intervals of both branches, iv (2, cap_iv, 2) with counts
 * n_iv (2). Returns 0, or -2 when a capacity is too small (m_out and n_iv then say what
 * is needed), or -1 out of memory. */
int armar_scan(const double *T, const double *arm, const double *window, int n_scan, int cap, double *theta,
               double *q, unsigned char *ok, int *m_out, int cap_iv, double *iv, int *n_iv) {
    Pose P;
    make_pose(T, arm, &P);
    Scan sc;
    if (!run_scan(&P, window, n_scan, NULL, &sc)) {
        scan_free(&sc);
        return -1;
    }
    int M = sc.g.n;
    *m_out = M;
    n_iv[0] = sc.niv[0];
    n_iv[1] = sc.niv[1];
    if (M > cap || sc.niv[0] > cap_iv || sc.niv[1] > cap_iv) {
        scan_free(&sc);
        return -2;
    }
    for (int i = 0; i < M; i++) {
        theta[i] = sc.g.th[i];
        for (int s = 0; s < 2; s++) {
            const Point *pt = &sc.g.pt[2 * i + s];
            ok[2 * i + s] = (unsigned char)pt->ok;
            double full[7];
            const double *x = pt->q;
            if (pt->exists && !pt->base) { /* its wrist angles were skipped by the scan */
                branch(&P, sc.g.th[i], s, full);
                x = full;
            }
            double *out = q + 14 * i + 7 * s;
            memcpy(out, x, 7 * sizeof(double));
            if (pt->exists) clip_q(&P, out);
            else
                for (int j = 0; j < 7; j++) out[j] = NAN;
        }
    }
    for (int s = 0; s < 2; s++)
        memcpy(iv + (size_t)2 * cap_iv * s, sc.iv[s], (size_t)2 * sc.niv[s] * sizeof(double));
    scan_free(&sc);
    return 0;
}

/* ArmarIK.solve: the solutions within the limits at θ1, clipped, into q (2, 7); their count */
int armar_solve(const double *T, const double *arm, double th1, double *q) {
    Pose P;
    make_pose(T, arm, &P);
    return solve_at(&P, th1, (double(*)[7])q, NULL, NULL);
}

/* ArmarIK.solve_batch: for n poses Ts (n, 4, 4) and θ1s (n), both branches q (n, 2, 7),
 * clipped into the limits, NaN where not ok; ok (n, 2) exists and within all limits */
void armar_solve_batch(int n, const double *Ts, const double *arm, const double *th1s, double *q,
                       unsigned char *ok) {
    for (int i = 0; i < n; i++) {
        Pose P;
        Point pt[2];
        make_pose(Ts + 16 * i, arm, &P);
        evaluate(&P, th1s[i], 2, pt);
        for (int s = 0; s < 2; s++) {
            double *out = q + 14 * i + 7 * s;
            ok[2 * i + s] = (unsigned char)pt[s].ok;
            memcpy(out, pt[s].q, 7 * sizeof(double));
            if (pt[s].ok) clip_q(&P, out);
            else
                for (int j = 0; j < 7; j++) out[j] = NAN;
        }
    }
}

/* ---------------------------------------------------------------- verification */

static void dh_fk_trig(const double *dh, const double *ca_, const double *sa_, const double *q, double M[3][4]);

/* forward kinematics (eqs 1–2, standard DH) of the table dh = (a, α, d, offset), 4 × 7
 * row-major, at q (7): the top 3 rows of T_tcp */
static void dh_fk(const double *dh, const double *q, double M[3][4]) {
    double A[3][4], N[3][4], ca_[7], sa_[7];
    for (int i = 0; i < 7; i++) {
        ca_[i] = cos(dh[7 + i]);
        sa_[i] = sin(dh[7 + i]);
    }
    dh_fk_trig(dh, ca_, sa_, q, M);
    (void)A;
    (void)N;
}

/* dh_fk with cos α and sin α given (ca, sa: 7 each) */
static void dh_fk_trig(const double *dh, const double *ca_, const double *sa_, const double *q, double M[3][4]) {
    double A[3][4], N[3][4];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 4; c++) M[r][c] = r == c ? 1.0 : 0.0;
    for (int i = 0; i < 7; i++) {
        double th = q[i] + dh[21 + i], ct = cos(th), st = sin(th);
        double ca = ca_[i], sa = sa_[i], a = dh[i], d = dh[14 + i];
        A[0][0] = ct, A[0][1] = -ca * st, A[0][2] = sa * st, A[0][3] = a * ct;
        A[1][0] = st, A[1][1] = ca * ct, A[1][2] = -sa * ct, A[1][3] = a * st;
        A[2][0] = 0.0, A[2][1] = sa, A[2][2] = ca, A[2][3] = d;
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 4; c++)
                N[r][c] = M[r][0] * A[0][c] + M[r][1] * A[1][c] + M[r][2] * A[2][c] + (c == 3 ? M[r][3] : 0.0);
        memcpy(M, N, sizeof(N));
    }
}

/* ArmarIK._passes: for n poses Ts (n, 4, 4) with k configurations each, q (n, k, 7): the
 * position error ‖p_fk − p‖ [m] and the largest rotation-entry error of every configuration
 * (n, k) (∞ where q has a NaN), and the pose's defect max |RᵀR − I| (n) */
void armar_fk_errors(int n, int k, const double *Ts, const double *q, const double *dh, double *pos, double *rot,
                     double *defect) {
    for (int i = 0; i < n; i++) {
        const double *T = Ts + 16 * i;
        double dmax_ = 0.0;
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                double g = T[a] * T[b] + T[4 + a] * T[4 + b] + T[8 + a] * T[8 + b] - (a == b ? 1.0 : 0.0);
                dmax_ = dmax(dmax_, fabs(g));
            }
        defect[i] = dmax_;
        for (int j = 0; j < k; j++) {
            const double *x = q + 7 * (k * i + j);
            int finite = 1;
            for (int m = 0; m < 7; m++) finite &= isfinite(x[m]);
            if (!finite) {
                pos[k * i + j] = rot[k * i + j] = INFINITY;
                continue;
            }
            double M[3][4];
            dh_fk(dh, x, M);
            double e = 0.0, r = 0.0;
            for (int a = 0; a < 3; a++) {
                double dp = M[a][3] - T[4 * a + 3];
                e += dp * dp;
                for (int b = 0; b < 3; b++) r = dmax(r, fabs(M[a][b] - T[4 * a + b]));
            }
            pos[k * i + j] = sqrt(e);
            rot[k * i + j] = r;
        }
    }
}

/* the check of one configuration x (7) against pose T (16): within the limits of arm exactly,
 * forward kinematics within fk_tol + gain_p·d [m] and fk_tol + gain_r·d per rotation entry,
 * d = max |RᵀR − I| of T; ctx (63) = DH rows a, α, d, offset (28), fk_tol, gain_p, gain_r,
 * the arm (18, as everywhere), cos α (7), sin α (7) */
static int check_one(const double *T, const double *x, const double *ctx, double defect) {
    const double *lo = ctx + 31 + 4, *hi = ctx + 31 + 11;
    for (int m = 0; m < 7; m++)
        if (!(x[m] >= lo[m] && x[m] <= hi[m])) return 0; /* false for NaN */
    double M[3][4];
    dh_fk_trig(ctx, ctx + 49, ctx + 56, x, M);
    double e = 0.0, r = 0.0;
    for (int a = 0; a < 3; a++) {
        double dp = M[a][3] - T[4 * a + 3];
        e += dp * dp;
        for (int b = 0; b < 3; b++) r = dmax(r, fabs(M[a][b] - T[4 * a + b]));
    }
    return sqrt(e) <= ctx[28] + ctx[29] * defect && r <= ctx[28] + ctx[30] * defect;
}

static double rotation_defect(const double *T) {
    double d = 0.0;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            d = dmax(d, fabs(T[a] * T[b] + T[4 + a] * T[4 + b] + T[8 + a] * T[8 + b] - (a == b ? 1.0 : 0.0)));
    return d;
}

/* ArmarIK._passes: ok (n, k) for q (n, k, 7) against poses Ts (n, 4, 4) by check_one;
 * returns the failures */
int armar_verify(int n, int k, const double *Ts, const double *q, const double *ctx, unsigned char *ok) {
    int bad = 0;
    for (int i = 0; i < n; i++) {
        double defect = rotation_defect(Ts + 16 * i);
        for (int j = 0; j < k; j++) {
            int good = check_one(Ts + 16 * i, q + 7 * (k * i + j), ctx, defect);
            ok[k * i + j] = (unsigned char)good;
            bad += !good;
        }
    }
    return bad;
}

/* closed_form.stretch_gap: ‖w − S(ψ)‖ − (l_u + l_f) [m] (the same operations) */
static double stretch_gap(const double *w, double ls, double lu, double lf) {
    double dr = sqrt(w[0] * w[0] + w[1] * w[1]) - ls;
    return sqrt(dr * dr + w[2] * w[2]) - (lu + lf);
}

/* ArmarIK.solve in one call: −2 when the wrist is within tau [m] of the stretched distance
 * (closed_form.stretch_gap; the caller solves that case), else the count k of solutions at
 * θ1 (q (2, 7)), or −3 when one of them fails check_one (the caller reports it) */
int armar_solve_checked(const double *T, const double *ctx, double tau, double th1, double *q) {
    const double *arm = ctx + 31;
    double lh = arm[0], ls = arm[1], lu = arm[2], lf = arm[3];
    double w[3];
    for (int i = 0; i < 3; i++) w[i] = T[4 * i + 3] - lh * T[4 * i];
    if (fabs(stretch_gap(w, ls, lu, lf)) <= tau) return -2;
    int k = armar_solve(T, arm, th1, q);
    double defect = rotation_defect(T);
    for (int j = 0; j < k; j++)
        if (!check_one(T, q + 7 * j, ctx, defect)) return -3;
    return k;
}

/* ArmarIK.solve_batch in one pass: armar_solve_batch, then ok (n, 2) = 2 for both branches of
 * a pose whose wrist is within tau [m] of the stretched distance (solved by the caller), and
 * ok = 0 (q NaN) for a solution that fails check_one */
void armar_solve_batch_checked(int n, const double *Ts, const double *ctx, double tau, const double *th1s,
                               double *q, unsigned char *ok) {
    const double *arm = ctx + 31;
    double lh = arm[0], ls = arm[1], lu = arm[2], lf = arm[3];
    armar_solve_batch(n, Ts, arm, th1s, q, ok);
    for (int i = 0; i < n; i++) {
        const double *T = Ts + 16 * i;
        double w[3];
        for (int a = 0; a < 3; a++) w[a] = T[4 * a + 3] - lh * T[4 * a];
        if (fabs(stretch_gap(w, ls, lu, lf)) <= tau) {
            ok[2 * i] = ok[2 * i + 1] = 2;
            continue;
        }
        double defect = -1.0;
        for (int s = 0; s < 2; s++) {
            if (!ok[2 * i + s]) continue;
            if (defect < 0.0) defect = rotation_defect(T);
            if (!check_one(T, q + 14 * i + 7 * s, ctx, defect)) {
                ok[2 * i + s] = 0;
                for (int j = 0; j < 7; j++) q[14 * i + 7 * s + j] = NAN;
            }
        }
    }
}
