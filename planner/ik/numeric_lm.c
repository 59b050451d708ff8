/*
 * The box-constrained Levenberg–Marquardt reach and the nearest-solution descent of
 * planner.ik.solve_numeric, in C: the same algorithm, constants and equations as
 * planner/ik/numeric_lm.py (box_lm_step, reach, _restore, _nearest_step, nearest), which
 * documents the mathematics; the Python code is the reference and the fallback. Compiled
 * at first use by planner/ik/numeric_lm.py and called through ctypes.
 *
 * The chain (packed by numeric_lm.Chain): n, then the joint placements (n × 16, row-major
 * 4×4, relative to the previous joint), the unit joint axes (n × 3, joint frame), the
 * revolute flags (n; 1 revolute, 0 prismatic) and the tip placement (16):
 *
 *     T(q) = Π_j M_j · Rot(u_j, q_j) (or Trans(u_j q_j)) · M_tip.
 *
 * The target is a row-major 4×4 pose; pose = 0 uses its translation only (m = 3 error rows).
 */
#include <math.h>
#include <string.h>

#define MAXN 32
#define MAXM 6
#define MAX_STEP 0.5
#define DAMPING_FLOOR 1e-12
#define REACH_CAP 20
#define MU_MAX 1e8
#define TIGHT 1e-14
#define RESTORE_STEPS 8
#define NEAREST_RADIUS 0.5
#define STEP_TINY 1e-13
#define RESOLUTION 2.2e-8
#define BETA_MIN 0.05
#define BETA_MAX 20.0

/* T (16) and J (6 × n, row-major: linear rows then angular, base-aligned) at q. */
static void fk_jac(const double *ch, const double *q, double *T, double *J)
{
    int n = (int)ch[0];
    const double *M = ch + 1, *U = ch + 1 + 16 * n, *rev = ch + 1 + 19 * n, *tip = ch + 1 + 20 * n;
    double A[16], B[16], o[3 * MAXN], w[3 * MAXN];
    int prismatic[MAXN];
    memset(A, 0, sizeof A);
    A[0] = A[5] = A[10] = A[15] = 1.0;
    for (int j = 0; j < n; j++) {
        const double *P = M + 16 * j, *u = U + 3 * j;
        for (int r = 0; r < 3; r++) /* B = A · P (last row of A stays 0 0 0 1) */
            for (int c = 0; c < 4; c++)
                B[4 * r + c] = A[4 * r] * P[c] + A[4 * r + 1] * P[4 + c] + A[4 * r + 2] * P[8 + c] +
                               (c == 3 ? A[4 * r + 3] : 0.0);
        for (int r = 0; r < 3; r++) {
            o[3 * j + r] = B[4 * r + 3];
            w[3 * j + r] = B[4 * r] * u[0] + B[4 * r + 1] * u[1] + B[4 * r + 2] * u[2];
        }
        prismatic[j] = rev[j] == 0.0;
        if (prismatic[j]) {
            for (int r = 0; r < 3; r++) {
                for (int c = 0; c < 3; c++)
                    A[4 * r + c] = B[4 * r + c];
                A[4 * r + 3] = B[4 * r + 3] + q[j] * w[3 * j + r];
            }
        } else { /* Rodrigues: Rot = I + s K + (1 − c) K², K = [u]× */
            double s = sin(q[j]), c1 = 1.0 - cos(q[j]);
            double K[9] = {0.0, -u[2], u[1], u[2], 0.0, -u[0], -u[1], u[0], 0.0}, R[9];
            for (int r = 0; r < 3; r++)
                for (int c = 0; c < 3; c++) {
                    double k2 = K[3 * r] * K[c] + K[3 * r + 1] * K[3 + c] + K[3 * r + 2] * K[6 + c];
                    R[3 * r + c] = (r == c ? 1.0 : 0.0) + s * K[3 * r + c] + c1 * k2;
                }
            for (int r = 0; r < 3; r++) {
                for (int c = 0; c < 3; c++)
                    A[4 * r + c] = B[4 * r] * R[c] + B[4 * r + 1] * R[3 + c] + B[4 * r + 2] * R[6 + c];
                A[4 * r + 3] = B[4 * r + 3];
            }
        }
    }
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 4; c++)
            T[4 * r + c] = A[4 * r] * tip[c] + A[4 * r + 1] * tip[4 + c] + A[4 * r + 2] * tip[8 + c] +
                           (c == 3 ? A[4 * r + 3] : 0.0);
    T[12] = T[13] = T[14] = 0.0;
    T[15] = 1.0;
    if (!J)
        return;
    for (int j = 0; j < n; j++) {
        const double *wj = w + 3 * j;
        if (prismatic[j]) {
            for (int r = 0; r < 3; r++) {
                J[r * n + j] = wj[r];
                J[(r + 3) * n + j] = 0.0;
            }
        } else {
            double d0 = T[3] - o[3 * j], d1 = T[7] - o[3 * j + 1], d2 = T[11] - o[3 * j + 2];
            J[0 * n + j] = wj[1] * d2 - wj[2] * d1;
            J[1 * n + j] = wj[2] * d0 - wj[0] * d2;
            J[2 * n + j] = wj[0] * d1 - wj[1] * d0;
            for (int r = 0; r < 3; r++)
                J[(r + 3) * n + j] = wj[r];
        }
    }
}

/* ω = log₃(R) (3) of a rotation R (9, row-major), |ω| ≤ π. */
static void log3(const double *R, double *w)
{
    double c = 0.5 * (R[0] + R[4] + R[8] - 1.0);
    double v[3] = {0.5 * (R[7] - R[5]), 0.5 * (R[2] - R[6]), 0.5 * (R[3] - R[1])};
    double s = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double th = atan2(s, c);
    if (c > -0.9) { /* v = sin θ · u is accurate away from θ = π */
        double k = s > 0.0 ? th / s : 1.0;
        for (int i = 0; i < 3; i++)
            w[i] = k * v[i];
        return;
    }
    /* near π: R + Rᵀ = 2 c I + 2 (1 − c) u uᵀ; the largest diagonal gives the best component */
    int i = 0;
    if (R[4] > R[i * 4])
        i = 1;
    if (R[8] > R[i * 4])
        i = 2;
    double u[3], one_c = 1.0 - c;
    u[i] = sqrt(fmax(0.0, (R[4 * i] - c) / one_c));
    for (int k = 0; k < 3; k++)
        if (k != i)
            u[k] = (R[3 * i + k] + R[3 * k + i]) / (2.0 * one_c * u[i]);
    double norm = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    double sign = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) < 0.0 ? -1.0 : 1.0;
    for (int k = 0; k < 3; k++)
        w[k] = sign * th * u[k] / norm;
}

/* e (m) and J (m × n) at q; returns ‖e‖. */
static double error_jacobian(const double *ch, const double *target, int pose, const double *q, double *e,
                             double *J)
{
    double T[16];
    fk_jac(ch, q, T, J);
    e[0] = target[3] - T[3];
    e[1] = target[7] - T[7];
    e[2] = target[11] - T[11];
    double s = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
    if (pose) { /* R* Rᵀ */
        double E[9];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++)
                E[3 * r + c] = target[4 * r] * T[4 * c] + target[4 * r + 1] * T[4 * c + 1] +
                               target[4 * r + 2] * T[4 * c + 2];
        log3(E, e + 3);
        s += e[3] * e[3] + e[4] * e[4] + e[5] * e[5];
    }
    return sqrt(s);
}

/* x (k) = argmin ‖A x − b‖² + λ‖x‖² for A (m × k, row-major with row stride lda, the columns
 * cols[0..k)), by Householder QR of the augmented system [A; √λ I] x = [b; 0]. Below its
 * diagonal, column c of the partly reduced system is nonzero only in rows c … m + c (the rows
 * of A and the √λ rows of columns 0 … c, which the earlier reflections filled): each
 * reflection works on those rows only. */
static void damped_lstsq(int m, int lda, const double *A, const int *cols, int k, const double *b, double lam,
                         double *x)
{
    int rows = m + k;
    double Q[(MAXM + MAXN) * MAXN], y[MAXM + MAXN], v[MAXM + MAXN], sl = sqrt(lam);
    for (int r = 0; r < rows; r++)
        for (int c = 0; c < k; c++)
            Q[r * k + c] = r < m ? A[r * lda + cols[c]] : (r - m == c ? sl : 0.0);
    for (int r = 0; r < rows; r++)
        y[r] = r < m ? b[r] : 0.0;
    for (int c = 0; c < k; c++) {
        int end = m + c + 1; /* rows c … end − 1 */
        double norm = 0.0;
        for (int r = c; r < end; r++)
            norm += Q[r * k + c] * Q[r * k + c];
        norm = sqrt(norm);
        if (norm == 0.0)
            continue;
        double alpha = Q[c * k + c] > 0.0 ? -norm : norm;
        for (int r = c; r < end; r++)
            v[r] = Q[r * k + c];
        v[c] -= alpha;
        double vv = 0.0;
        for (int r = c; r < end; r++)
            vv += v[r] * v[r];
        if (vv == 0.0)
            continue;
        double scale = 2.0 / vv;
        for (int cc = c; cc < k; cc++) {
            double dot = 0.0;
            for (int r = c; r < end; r++)
                dot += v[r] * Q[r * k + cc];
            dot *= scale;
            for (int r = c; r < end; r++)
                Q[r * k + cc] -= dot * v[r];
        }
        double dot = 0.0;
        for (int r = c; r < end; r++)
            dot += v[r] * y[r];
        dot *= scale;
        for (int r = c; r < end; r++)
            y[r] -= dot * v[r];
    }
    for (int c = k - 1; c >= 0; c--) {
        double s = y[c];
        for (int cc = c + 1; cc < k; cc++)
            s -= Q[c * k + cc] * x[cc];
        x[c] = s / Q[c * k + c];
    }
}

/* numeric_lm.box_lm_step: dq (n) = argmin ½‖J dq − e‖² + ½λ‖dq‖² s.t. lb ≤ dq ≤ ub. The primal
 * active set starts from the unconstrained minimizer clipped into the box, the clipped
 * variables held at their bounds (a feasible point: usually the final active set). */
void nlm_box_step(int m, int n, const double *J, const double *e, double lam, const double *lb,
                  const double *ub, double *dq)
{
    int held[MAXN], cols[MAXN] = {0}, clipped = 0;
    double target[MAXN], r[MAXM], x[MAXN];
    for (int i = 0; i < n; i++)
        cols[i] = i;
    damped_lstsq(m, n, J, cols, n, e, lam, x);
    for (int i = 0; i < n; i++) {
        held[i] = x[i] > ub[i] || x[i] < lb[i];
        dq[i] = x[i] > ub[i] ? ub[i] : (x[i] < lb[i] ? lb[i] : x[i]);
        clipped += held[i];
    }
    if (!clipped)
        return;
    for (int round = 0; round < 4 * n + 4; round++) {
        int k = 0;
        for (int i = 0; i < n; i++)
            if (!held[i])
                cols[k++] = i;
        for (int a = 0; a < m; a++) {
            r[a] = e[a];
            for (int i = 0; i < n; i++)
                if (held[i])
                    r[a] -= J[a * n + i] * dq[i];
        }
        for (int i = 0; i < n; i++)
            target[i] = dq[i];
        if (k) {
            damped_lstsq(m, n, J, cols, k, r, lam, x);
            for (int c = 0; c < k; c++)
                target[cols[c]] = x[c];
        }
        double t = 1.0;
        int block = -1;
        for (int c = 0; c < k; c++) {
            int i = cols[c];
            double p = target[i] - dq[i], s;
            if (p > 0.0 && dq[i] + p > ub[i])
                s = (ub[i] - dq[i]) / p;
            else if (p < 0.0 && dq[i] + p < lb[i])
                s = (lb[i] - dq[i]) / p;
            else
                continue;
            if (s < t) {
                t = s;
                block = i;
            }
        }
        if (block >= 0) {
            int up = target[block] - dq[block] > 0.0;
            for (int c = 0; c < k; c++) {
                int i = cols[c];
                dq[i] = dq[i] + t * (target[i] - dq[i]);
            }
            dq[block] = up ? ub[block] : lb[block];
            held[block] = 1;
            continue;
        }
        for (int i = 0; i < n; i++)
            dq[i] = target[i];
        double res[MAXM];
        for (int a = 0; a < m; a++) {
            res[a] = -e[a];
            for (int i = 0; i < n; i++)
                res[a] += J[a * n + i] * dq[i];
        }
        double worst = 0.0;
        int release = -1;
        for (int i = 0; i < n; i++) {
            if (!held[i])
                continue;
            double g = lam * dq[i];
            for (int a = 0; a < m; a++)
                g += J[a * n + i] * res[a];
            double v = dq[i] >= ub[i] ? g : -g;
            if (v > worst) {
                worst = v;
                release = i;
            }
        }
        if (release < 0)
            break;
        held[release] = 0;
    }
}

static void clip(int n, double *q, const double *lower, const double *upper)
{
    for (int i = 0; i < n; i++)
        q[i] = q[i] < lower[i] ? lower[i] : (q[i] > upper[i] ? upper[i] : q[i]);
}

/* numeric_lm.reach: q (n, in/out) from q within [lower, upper]; returns ‖e(q)‖. evals[0]
 * counts the FK/Jacobian evaluations. */
double nlm_reach(const double *ch, const double *lower, const double *upper, const double *target, int pose,
                 double *q, double tol, int patience, double *evals)
{
    int n = (int)ch[0], m = pose ? 6 : 3;
    double e[MAXM], J[MAXM * MAXN], e_new[MAXM], J_new[MAXM * MAXN], q_new[MAXN], lb[MAXN], ub[MAXN],
        dq[MAXN];
    clip(n, q, lower, upper);
    double err = error_jacobian(ch, target, pose, q, e, J), mu = 1.0, milestone = err;
    int last_progress = 0;
    evals[0] += 1;
    for (int it = 1; it <= REACH_CAP * patience; it++) {
        if (err <= tol || it - last_progress > patience)
            break;
        double lam = mu * 0.5 * err * err + DAMPING_FLOOR;
        for (int i = 0; i < n; i++) {
            lb[i] = fmax(lower[i] - q[i], -MAX_STEP);
            ub[i] = fmin(upper[i] - q[i], MAX_STEP);
        }
        nlm_box_step(m, n, J, e, lam, lb, ub, dq);
        double step = 0.0;
        for (int i = 0; i < n; i++) {
            q_new[i] = q[i] + dq[i];
            step = fmax(step, fabs(dq[i]));
        }
        clip(n, q_new, lower, upper);
        double err_new = error_jacobian(ch, target, pose, q_new, e_new, J_new);
        evals[0] += 1;
        if (err_new < err) {
            memcpy(q, q_new, n * sizeof(double));
            memcpy(e, e_new, m * sizeof(double));
            memcpy(J, J_new, m * n * sizeof(double));
            err = err_new;
            mu = fmax(0.1 * mu, 1.0);
            if (err <= 0.5 * milestone) {
                milestone = err;
                last_progress = it;
            }
        } else {
            mu *= 10.0;
            if (mu > MU_MAX || step < 1e-15)
                break;
        }
    }
    return err;
}

/* numeric_lm._restore: Gauss–Newton box steps from q (in/out) back onto e = 0; e (m) and J (m × n)
 * receive the error and Jacobian at the returned q. Returns ‖e(q)‖. */
static double restore(const double *ch, const double *lower, const double *upper, const double *target,
                      int pose, double *q, double *e, double *J, double *evals)
{
    int n = (int)ch[0], m = pose ? 6 : 3;
    double e_new[MAXM], J_new[MAXM * MAXN], q_new[MAXN], lb[MAXN], ub[MAXN], dq[MAXN];
    double err = error_jacobian(ch, target, pose, q, e, J);
    evals[0] += 1;
    for (int s = 0; s < RESTORE_STEPS; s++) {
        if (err <= TIGHT)
            break;
        for (int i = 0; i < n; i++) {
            lb[i] = lower[i] - q[i];
            ub[i] = upper[i] - q[i];
        }
        nlm_box_step(m, n, J, e, DAMPING_FLOOR, lb, ub, dq);
        for (int i = 0; i < n; i++)
            q_new[i] = q[i] + dq[i];
        clip(n, q_new, lower, upper);
        double err_new = error_jacobian(ch, target, pose, q_new, e_new, J_new);
        evals[0] += 1;
        if (!(err_new < err))
            break;
        memcpy(q, q_new, n * sizeof(double));
        memcpy(e, e_new, m * sizeof(double));
        memcpy(J, J_new, m * n * sizeof(double));
        err = err_new;
    }
    return err;
}

static double distance(int n, const double *a, const double *b)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += (a[i] - b[i]) * (a[i] - b[i]);
    return sqrt(s);
}

/* numeric_lm._nearest_step: dq (n) with dq_F = argmin ½‖dq_F + d_F‖² s.t. J_F dq_F = e − J_H dq_H, the
 * joints H that would leave their box [lower − q, upper − q] held at its end. */
static void nearest_step(int m, int n, const double *J, const double *e, const double *q, const double *q_ref,
                         const double *lower, const double *upper, double *dq)
{
    double d[MAXN], b[MAXM], x[MAXN];
    int cols[MAXN], held[MAXN];
    for (int i = 0; i < n; i++) {
        d[i] = q[i] - q_ref[i];
        dq[i] = 0.0;
        held[i] = 0;
    }
    for (int round = 0; round < n; round++) {
        int k = 0, leaving = 0;
        for (int i = 0; i < n; i++)
            if (!held[i])
                cols[k++] = i;
        if (k) {
            for (int a = 0; a < m; a++) {
                b[a] = e[a];
                for (int i = 0; i < n; i++)
                    b[a] += J[a * n + i] * (held[i] ? -dq[i] : d[i]);
            }
            damped_lstsq(m, n, J, cols, k, b, DAMPING_FLOOR, x);
            for (int c = 0; c < k; c++)
                dq[cols[c]] = -d[cols[c]] + x[c];
        }
        for (int i = 0; i < n; i++) {
            double lo = lower[i] - q[i], hi = upper[i] - q[i];
            if (!held[i] && (dq[i] < lo || dq[i] > hi)) {
                dq[i] = dq[i] < lo ? lo : hi;
                held[i] = 1;
                leaving = 1;
            }
        }
        if (!leaving)
            break;
    }
}

/* numeric_lm._projected: g (n) = d − J⁺ J d, d = q − q_ref projected onto the null space of J. */
static void projected(int m, int n, const double *J, const double *q, const double *q_ref, double *g)
{
    double d[MAXN], b[MAXM], x[MAXN];
    int cols[MAXN];
    for (int i = 0; i < n; i++) {
        d[i] = q[i] - q_ref[i];
        cols[i] = i;
    }
    for (int a = 0; a < m; a++) {
        b[a] = 0.0;
        for (int i = 0; i < n; i++)
            b[a] += J[a * n + i] * d[i];
    }
    damped_lstsq(m, n, J, cols, n, b, DAMPING_FLOOR, x);
    for (int i = 0; i < n; i++)
        g[i] = d[i] - x[i];
}

/* numeric_lm.nearest: descent from the solution q (in/out) toward q_ref. */
void nlm_nearest(const double *ch, const double *lower, const double *upper, const double *target, int pose,
                 double *q, const double *q_ref, double tol, int max_iter, double *evals)
{
    int n = (int)ch[0], m = pose ? 6 : 3;
    double q_r[MAXN], e[MAXM], J[MAXM * MAXN], e_r[MAXM], J_r[MAXM * MAXN], dq[MAXN], q_new[MAXN];
    double g[MAXN], g_new[MAXN], scaled[MAXN];
    memcpy(q_r, q, n * sizeof(double));
    if (restore(ch, lower, upper, target, pose, q_r, e_r, J_r, evals) <= tol) {
        memcpy(q, q_r, n * sizeof(double));
        memcpy(e, e_r, m * sizeof(double));
        memcpy(J, J_r, m * n * sizeof(double));
    } else {
        error_jacobian(ch, target, pose, q, e, J);
        evals[0] += 1;
    }
    double radius = NEAREST_RADIUS, beta = 1.0, dist = distance(n, q, q_ref);
    projected(m, n, J, q, q_ref, g);
    for (int it = 0; it < max_iter; it++) {
        for (int i = 0; i < n; i++) /* the model dᵀδ + ½β‖δ‖²: the unit-model step of q_ref + d/β */
            scaled[i] = q[i] - (q[i] - q_ref[i]) / beta;
        nearest_step(m, n, J, e, q, scaled, lower, upper, dq);
        double step = 0.0, length = 0.0;
        for (int i = 0; i < n; i++) {
            step = fmax(step, fabs(dq[i]));
            length += dq[i] * dq[i];
        }
        if (step < STEP_TINY)
            break;
        length = sqrt(length);
        for (int i = 0; i < n; i++)
            q_new[i] = q[i] + (dq[i] < -radius ? -radius : (dq[i] > radius ? radius : dq[i]));
        double err_new = restore(ch, lower, upper, target, pose, q_new, e_r, J_r, evals);
        double dist_new = distance(n, q_new, q_ref);
        if (err_new <= tol && dist_new < dist) {
            double sy = 0.0, ss = 0.0;
            projected(m, n, J_r, q_new, q_ref, g_new);
            for (int i = 0; i < n; i++) {
                double s = q_new[i] - q[i];
                sy += s * (g_new[i] - g[i]);
                ss += s * s;
            }
            beta = sy > 0.0 ? fmin(fmax(sy / ss, BETA_MIN), BETA_MAX) : 1.0; /* numeric_lm._curvature */
            memcpy(q, q_new, n * sizeof(double));
            memcpy(e, e_r, m * sizeof(double));
            memcpy(J, J_r, m * n * sizeof(double));
            memcpy(g, g_new, n * sizeof(double));
            dist = dist_new;
            radius = fmin(2.0 * radius, 1.0);
        } else {
            if (length * sqrt(beta) < RESOLUTION * dist) /* below the distance's resolution: the KKT point */
                break;
            radius = 0.25 * fmin(radius, step);
            if (radius < 1e-12)
                break;
        }
    }
}

/* The shift of q_i by a multiple of 2π nearest to near_i (the search's start), or, outside [lower_i,
 * upper_i], the one a turn further into it; where neither is within the limits, one that is (the lowest),
 * else the representative nearest to the range (numeric._wrap_into_limits), for the revolute joints. */
static void wrap_into_limits(const double *ch, const double *lower, const double *upper, const double *near,
                             double *q)
{
    int n = (int)ch[0];
    const double *rev = ch + 1 + 19 * n;
    const double turn = 6.283185307179586; /* 2π, as numpy.pi * 2 */
    for (int i = 0; i < n; i++) {
        if (rev[i] == 0.0)
            continue;
        double x = q[i] - turn * nearbyint((q[i] - near[i]) / turn);
        if (x > upper[i])
            x -= turn;
        else if (x < lower[i])
            x += turn;
        if (!(x >= lower[i] && x <= upper[i])) {
            double r = fmod(q[i] - lower[i], turn);
            x = lower[i] + (r < 0.0 ? r + turn : r);
            if (!(x <= upper[i] || x - upper[i] <= lower[i] - (x - turn)))
                x -= turn;
        }
        q[i] = x;
    }
}

static int within(int n, const double *q, const double *lower, const double *upper)
{
    for (int i = 0; i < n; i++)
        if (!(q[i] >= lower[i] && q[i] <= upper[i]))
            return 0;
    return 1;
}

/* One start of numeric._search from s (n): the bounded reach (unless wraps: every solution wraps into
 * the limits), then, when it fails, the reach without limits, its solution wrapped into the limits and,
 * when within them, polished by a bounded reach (with wraps, the bounded reach from s comes last).
 * q (n) receives the configuration found; over (n) the first solution without limits that does not
 * wrap into them (state[2] set to 1 then). Returns ‖e(q)‖. */
static double one_start(const double *ch, const double *lower, const double *upper, const double *free_lower,
                        const double *free_upper, const double *target, int pose, const double *s, double tol,
                        int patience, int wraps, double *q, double *over, double *state)
{
    int n = (int)ch[0];
    double err = INFINITY, q_free[MAXN];
    memcpy(q, s, n * sizeof(double));
    if (!wraps)
        err = nlm_reach(ch, lower, upper, target, pose, q, tol, patience, state);
    if (err > tol) {
        memcpy(q_free, s, n * sizeof(double));
        if (nlm_reach(ch, free_lower, free_upper, target, pose, q_free, tol, patience, state) <= tol) {
            wrap_into_limits(ch, lower, upper, s, q_free);
            if (within(n, q_free, lower, upper)) {
                memcpy(q, q_free, n * sizeof(double));
                err = nlm_reach(ch, lower, upper, target, pose, q, tol, patience, state);
            } else if (state[2] == 0.0) {
                memcpy(over, q_free, n * sizeof(double));
                state[2] = 1.0;
            }
        }
        if (err > tol && wraps) {
            memcpy(q, s, n * sizeof(double));
            err = nlm_reach(ch, lower, upper, target, pose, q, tol, patience, state);
        }
    }
    return err;
}

/* numeric._search over the start `first` (n; may be NULL), clipped into the limits, and then the count rows of `starts`
 * (count × n), stopping at the first that reaches the target (‖e‖ ≤ tol); that solution, in q (n),
 * then descends toward q_ref (nlm_nearest) when nearest_iter > 0. Returns the index of that start
 * (−1 for first, 0 … count − 1 for the rows), or −2 when none succeeds (q then holds the last
 * configuration tried). state (3, in/out): [0] counts the FK/Jacobian evaluations, [1] keeps the
 * smallest error seen, [2] is set to 1 when over (n) holds a solution without limits that did not
 * wrap into them (the first one). */
int nlm_search(const double *ch, const double *lower, const double *upper, const double *free_lower,
               const double *free_upper, const double *target, int pose, const double *first,
               const double *starts, int count, double tol, int patience, int wraps, const double *q_ref,
               int nearest_iter, double *q, double *over, double *state)
{
    int n = (int)ch[0], found = -2;
    double clipped[MAXN];
    if (first) {
        memcpy(clipped, first, n * sizeof(double));
        clip(n, clipped, lower, upper);
    }
    for (int a = first ? -1 : 0; a < count && found == -2; a++) {
        const double *s = a < 0 ? clipped : starts + (size_t)a * n;
        double err =
            one_start(ch, lower, upper, free_lower, free_upper, target, pose, s, tol, patience, wraps, q, over, state);
        state[1] = fmin(state[1], err);
        if (err <= tol)
            found = a;
    }
    if (found != -2 && nearest_iter > 0)
        nlm_nearest(ch, lower, upper, target, pose, q, q_ref, tol, nearest_iter, state);
    return found;
}

/* Error e (m) and Jacobian (m × n) at q, for the tests. */
void nlm_error_jacobian(const double *ch, const double *target, const double *q, int pose, double *e, double *J)
{
    error_jacobian(ch, target, pose, q, e, J);
}
