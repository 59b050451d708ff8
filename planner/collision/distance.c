/*
 * The proxy distances of planner.collision (the compiled kernel): signed distances of an arm's
 * spheres to the world's solids and to each other, their Jacobians ∂d/∂q, the proxy minimum of
 * each exact pair, and the collision screen of CollisionModel.in_collision. The same equations,
 * constants and pair order as planner/collision/distance.py, which documents the mathematics
 * and is the reference and the fallback; called through ctypes with buffers allocated there.
 *
 * Frames: T_0 = I (the base), T_j = T_{j−1} · M_j · Rot(u_j, q_j) (or · Trans(u_j q_j)) for the
 * arm's joints j = 1 … n. A sphere, a solid or a witness point is fixed in one frame T_j.
 * Matrices are row-major; a pose is 12 doubles: the rotation (9) then the translation (3).
 */
#include <math.h>
#include <string.h>

#define MAX_MAGNITUDE 1e6 /* a joint value beyond this is refused (planner._checks) */
#define PROOF_TOL 1e-6    /* [m] a witness point proves contact when its distance < margin − this */

enum { BOX = 0, SPHERE = 1, CYLINDER = 2, CAPSULE = 3, HULL = 4 };

typedef struct {
    int n;                       /* joints */
    const double *placement;     /* n × 12: M_j */
    const double *axis;          /* n × 3: u_j, unit, in the frame after M_j */
    const int *revolute;         /* n: 1 revolute, 0 prismatic */
    int n_spheres;               /* S */
    const int *sphere_joint;     /* S: frame 0 … n */
    const double *sphere_center; /* S × 3, in that frame */
    const double *sphere_radius; /* S */
    int n_solids;                /* K: the world's shapes and the arm's shapes that are solids */
    const int *solid_kind;       /* K: BOX … HULL */
    const int *solid_joint;      /* K: frame 0 … n (0 for the world) */
    const double *solid_pose;    /* K × 12, in that frame */
    const double *solid_dims;    /* K × 3: box half sizes; sphere r; cylinder, capsule r, half length */
    const int *solid_hull;       /* K × 4: first plane, planes, first triangle, triangles */
    const double *planes;        /* × 4: unit normal ν, offset β: ν·x + β ≤ 0 inside */
    const double *triangles;     /* × 9: three corners */
    int n_pairs;                 /* P proxy pairs */
    const int *pair_a;           /* P: sphere */
    const int *pair_b;           /* P: solid (world pair) or sphere (self pair) */
    const int *pair_self;        /* P: 0 world, 1 self */
    const int *pair_rows;        /* P × 3: sphere s, lo, hi: ∂d/∂q_j = ± nᵀ J_c(s)[:, j] for lo ≤ j < hi, else 0 */
    const double *pair_sign;     /* P: that ± */
    int n_exact;                 /* E exact pairs */
    const int *exact_proxy;      /* E + 1: its proxy pairs are exact_proxy[e] … exact_proxy[e+1] − 1 */
    const int *exact_test;       /* E + 1: its witness tests, likewise */
    const int *test_cloud;       /* the point cloud tested */
    const int *test_solid;       /* against this solid */
    const int *test_inner;       /* 1: run even where the proxy clears the pair (containment) */
    int n_clouds;                /* C: the bodies' witness points, then the world shapes' */
    const int *cloud_joint;      /* C: frame */
    const int *cloud_points;     /* C + 1: ranges into points */
    const int *cloud_probes;     /* C: its first points that are probes, one per connected part */
    const double *cloud_ball;    /* C × 4: a ball holding the cloud, centre in its frame, radius */
    const double *solid_ball;    /* K: radius of a ball about the solid's origin holding it */
    const double *points;        /* × 3: witness points (points of the solid), in the cloud's frame */
} Model;

/* The workspace: offsets into one buffer of doubles. */
typedef struct {
    double *R, *p;   /* (n + 1) × 9, × 3: the frames T_j */
    double *w, *o;   /* n × 3: joint axis and origin in the base frame */
    double *c;       /* S × 3: sphere centres */
    double *Jc;      /* S × 3 × n: point Jacobians of the centres */
    double *solid;   /* K × 12: solid poses in the base frame */
    double *pts;     /* witness points in the base frame */
    double *stamp;   /* C: how many of the cloud's points are in pts for this q */
} Work;

int cd_work_size(const Model *m)
{
    int n = m->n, S = m->n_spheres, K = m->n_solids, C = m->n_clouds;
    int npts = m->cloud_points[C];
    return 12 * (n + 1) + 6 * n + 3 * S + 3 * S * n + 12 * K + 3 * npts + C;
}

static Work layout(const Model *m, double *buf)
{
    Work w;
    int n = m->n, S = m->n_spheres, K = m->n_solids;
    w.R = buf;
    w.p = w.R + 9 * (n + 1);
    w.w = w.p + 3 * (n + 1);
    w.o = w.w + 3 * n;
    w.c = w.o + 3 * n;
    w.Jc = w.c + 3 * S;
    w.solid = w.Jc + 3 * S * n;
    w.pts = w.solid + 12 * K;
    w.stamp = w.pts + 3 * m->cloud_points[m->n_clouds];
    return w;
}

static int bad_q(int n, const double *q)
{
    for (int j = 0; j < n; j++)
        if (!(fabs(q[j]) <= MAX_MAGNITUDE))
            return 1;
    return 0;
}

static inline void mat_vec(const double *R, const double *x, double *y)
{
    for (int r = 0; r < 3; r++)
        y[r] = R[3 * r] * x[0] + R[3 * r + 1] * x[1] + R[3 * r + 2] * x[2];
}

static inline void mat_t_vec(const double *R, const double *x, double *y)
{
    for (int r = 0; r < 3; r++)
        y[r] = R[r] * x[0] + R[3 + r] * x[1] + R[6 + r] * x[2];
}

static inline void mat_mat(const double *A, const double *B, double *C)
{
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++)
            C[3 * r + k] = A[3 * r] * B[k] + A[3 * r + 1] * B[3 + k] + A[3 * r + 2] * B[6 + k];
}

static inline void place(const double *R, const double *p, const double *x, double *y)
{
    mat_vec(R, x, y);
    y[0] += p[0];
    y[1] += p[1];
    y[2] += p[2];
}

/* The frames, the joint axes and origins, the sphere centres (and their Jacobians when jac),
   the poses of the arm's solids in the base frame when solids (the world's are their own:
   solid_frame); the witness points are placed lazily (points_of). */
static void kinematics(const Model *m, const double *q, Work *w, int jac, int solids)
{
    int n = m->n;
    memset(w->R, 0, 9 * sizeof(double));
    w->R[0] = w->R[4] = w->R[8] = 1.0;
    w->p[0] = w->p[1] = w->p[2] = 0.0;
    for (int j = 0; j < n; j++) {
        const double *M = m->placement + 12 * j, *u = m->axis + 3 * j;
        const double *Rj = w->R + 9 * j, *pj = w->p + 3 * j;
        double B[9], *Rn = w->R + 9 * (j + 1), *pn = w->p + 3 * (j + 1), *wj = w->w + 3 * j, *oj = w->o + 3 * j;
        mat_mat(Rj, M, B);
        place(Rj, pj, M + 9, oj);
        mat_vec(B, u, wj);
        if (m->revolute[j]) { /* Rot(u, θ) = I + sin θ K + (1 − cos θ) K², K = [u]× */
            double s = sin(q[j]), c1 = 1.0 - cos(q[j]);
            double K[9] = {0.0, -u[2], u[1], u[2], 0.0, -u[0], -u[1], u[0], 0.0}, K2[9], Rot[9];
            mat_mat(K, K, K2);
            for (int i = 0; i < 9; i++)
                Rot[i] = (i % 4 == 0 ? 1.0 : 0.0) + s * K[i] + c1 * K2[i];
            mat_mat(B, Rot, Rn);
            memcpy(pn, oj, 3 * sizeof(double));
        } else {
            memcpy(Rn, B, 9 * sizeof(double));
            for (int r = 0; r < 3; r++)
                pn[r] = oj[r] + q[j] * wj[r];
        }
    }
    for (int s = 0; s < m->n_spheres; s++) {
        int js = m->sphere_joint[s];
        double *c = w->c + 3 * s;
        place(w->R + 9 * js, w->p + 3 * js, m->sphere_center + 3 * s, c);
        if (!jac)
            continue;
        double *J = w->Jc + 3 * n * s; /* J[a·n + j] = ∂c_a/∂q_j */
        for (int j = 0; j < n; j++) {
            double col[3] = {0.0, 0.0, 0.0};
            if (j < js) {
                const double *wj = w->w + 3 * j, *oj = w->o + 3 * j;
                if (m->revolute[j]) { /* w_j × (c − o_j) */
                    double r[3] = {c[0] - oj[0], c[1] - oj[1], c[2] - oj[2]};
                    col[0] = wj[1] * r[2] - wj[2] * r[1];
                    col[1] = wj[2] * r[0] - wj[0] * r[2];
                    col[2] = wj[0] * r[1] - wj[1] * r[0];
                } else {
                    col[0] = wj[0];
                    col[1] = wj[1];
                    col[2] = wj[2];
                }
            }
            J[j] = col[0];
            J[n + j] = col[1];
            J[2 * n + j] = col[2];
        }
    }
    for (int k = 0; solids && k < m->n_solids; k++) {
        int jk = m->solid_joint[k];
        if (!jk)
            continue;
        const double *P = m->solid_pose + 12 * k;
        double *out = w->solid + 12 * k;
        mat_mat(w->R + 9 * jk, P, out);
        place(w->R + 9 * jk, w->p + 3 * jk, P + 9, out + 9);
    }
    for (int b = 0; b < m->n_clouds; b++)
        w->stamp[b] = 0.0;
}

/* The first count witness points of cloud b in the base frame (placed once per q). */
static const double *points_of(const Model *m, Work *w, int b, int count)
{
    int first = m->cloud_points[b], jb = m->cloud_joint[b], done = (int)w->stamp[b];
    for (int i = first + done; i < first + count; i++)
        place(w->R + 9 * jb, w->p + 3 * jb, m->points + 3 * i, w->pts + 3 * i);
    if (count > done)
        w->stamp[b] = count;
    return w->pts + 3 * first;
}

/* The closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection, 5.1.5). */
static void closest_on_triangle(const double *p, const double *t, double *out)
{
    const double *a = t, *b = t + 3, *c = t + 6;
    double ab[3], ac[3], ap[3], bp[3], cp[3];
    for (int i = 0; i < 3; i++) {
        ab[i] = b[i] - a[i];
        ac[i] = c[i] - a[i];
        ap[i] = p[i] - a[i];
        bp[i] = p[i] - b[i];
        cp[i] = p[i] - c[i];
    }
#define DOT(x, y) ((x)[0] * (y)[0] + (x)[1] * (y)[1] + (x)[2] * (y)[2])
    double d1 = DOT(ab, ap), d2 = DOT(ac, ap);
    if (d1 <= 0.0 && d2 <= 0.0) {
        memcpy(out, a, 3 * sizeof(double));
        return;
    }
    double d3 = DOT(ab, bp), d4 = DOT(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) {
        memcpy(out, b, 3 * sizeof(double));
        return;
    }
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        double v = d1 / (d1 - d3);
        for (int i = 0; i < 3; i++)
            out[i] = a[i] + v * ab[i];
        return;
    }
    double d5 = DOT(ab, cp), d6 = DOT(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) {
        memcpy(out, c, 3 * sizeof(double));
        return;
    }
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        double v = d2 / (d2 - d6);
        for (int i = 0; i < 3; i++)
            out[i] = a[i] + v * ac[i];
        return;
    }
    double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        double v = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (int i = 0; i < 3; i++)
            out[i] = b[i] + v * (c[i] - b[i]);
        return;
    }
    double den = 1.0 / (va + vb + vc), v = vb * den, u = vc * den;
    for (int i = 0; i < 3; i++)
        out[i] = a[i] + v * ab[i] + u * ac[i];
#undef DOT
}

/* Signed distance [m] of the point x (solid frame) to solid k, and its unit gradient g (solid
   frame; NULL: not wanted). Where it is not differentiable, g is the gradient of one of the
   smooth pieces meeting there (distance.py, point_distance, says which). */
static inline __attribute__((always_inline)) double point_distance(const Model *m, int k, const double *x, double *g)
{
    const double *h = m->solid_dims + 3 * k;
    double tmp[3]; /* g = NULL (a constant at every call: inlined, the gradient is dropped) */
    if (!g)
        g = tmp;
    switch (m->solid_kind[k]) {
    case BOX: {
        double s[3], e[3], out = 0.0, worst = -INFINITY;
        int face = 0;
        for (int i = 0; i < 3; i++) {
            s[i] = x[i] < 0.0 ? -1.0 : 1.0;
            e[i] = fabs(x[i]) - h[i];
            if (e[i] > worst) {
                worst = e[i];
                face = i;
            }
            if (e[i] > 0.0)
                out += e[i] * e[i];
        }
        if (worst > 0.0) {
            out = sqrt(out);
            double inv = 1.0 / out;
            for (int i = 0; i < 3; i++)
                g[i] = e[i] > 0.0 ? s[i] * e[i] * inv : 0.0;
            return out;
        }
        g[0] = g[1] = g[2] = 0.0;
        g[face] = s[face];
        return worst;
    }
    case SPHERE: {
        double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        if (r > 0.0) {
            g[0] = x[0] / r;
            g[1] = x[1] / r;
            g[2] = x[2] / r;
        } else {
            g[0] = 1.0;
            g[1] = g[2] = 0.0;
        }
        return r - h[0];
    }
    case CYLINDER: {
        double rho = sqrt(x[0] * x[0] + x[1] * x[1]), ux = 1.0, uy = 0.0;
        double sz = x[2] < 0.0 ? -1.0 : 1.0, er = rho - h[0], ez = fabs(x[2]) - h[1];
        if (rho > 0.0) {
            ux = x[0] / rho;
            uy = x[1] / rho;
        }
        if (er > 0.0 || ez > 0.0) {
            double a = er > 0.0 ? er : 0.0, b = ez > 0.0 ? ez : 0.0, out = sqrt(a * a + b * b);
            g[0] = a * ux / out;
            g[1] = a * uy / out;
            g[2] = sz * b / out;
            return out;
        }
        if (er >= ez) {
            g[0] = ux;
            g[1] = uy;
            g[2] = 0.0;
            return er;
        }
        g[0] = g[1] = 0.0;
        g[2] = sz;
        return ez;
    }
    case CAPSULE: {
        double z = x[2] > h[1] ? h[1] : (x[2] < -h[1] ? -h[1] : x[2]);
        double v[3] = {x[0], x[1], x[2] - z}, r = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (r > 0.0) {
            g[0] = v[0] / r;
            g[1] = v[1] / r;
            g[2] = v[2] / r;
        } else {
            g[0] = 1.0;
            g[1] = g[2] = 0.0;
        }
        return r - h[0];
    }
    default: { /* HULL */
        const int *H = m->solid_hull + 4 * k;
        const double *pl = m->planes + 4 * H[0];
        double worst = -INFINITY;
        int face = 0;
        for (int f = 0; f < H[1]; f++) {
            double v = pl[4 * f] * x[0] + pl[4 * f + 1] * x[1] + pl[4 * f + 2] * x[2] + pl[4 * f + 3];
            if (v > worst) {
                worst = v;
                face = f;
            }
        }
        g[0] = pl[4 * face];
        g[1] = pl[4 * face + 1];
        g[2] = pl[4 * face + 2];
        if (worst <= 0.0)
            return worst;
        /* the nearest point is on a facet that faces x (ν·x + β > 0): the others are skipped;
           facet f is triangle f (the hull's facets are its triangles, in the same order) */
        double best = INFINITY, near[3] = {0.0, 0.0, 0.0};
        const double *tri = m->triangles + 9 * H[2];
        for (int t = 0; t < H[3]; t++) {
            if (pl[4 * t] * x[0] + pl[4 * t + 1] * x[1] + pl[4 * t + 2] * x[2] + pl[4 * t + 3] <= 0.0)
                continue;
            double cp[3];
            closest_on_triangle(x, tri + 9 * t, cp);
            double d2 = (x[0] - cp[0]) * (x[0] - cp[0]) + (x[1] - cp[1]) * (x[1] - cp[1]) +
                        (x[2] - cp[2]) * (x[2] - cp[2]);
            if (d2 < best) {
                best = d2;
                memcpy(near, cp, sizeof near);
            }
        }
        best = sqrt(best);
        if (best > 0.0) {
            g[0] = (x[0] - near[0]) / best;
            g[1] = (x[1] - near[1]) / best;
            g[2] = (x[2] - near[2]) / best;
        }
        return best;
    }
    }
}

/* row[j] = ± gᵀ J_c(s)[:, j] for lo ≤ j < hi; the other entries of the row are left as they
   are (the caller passes a zeroed J: the derivative is 0 there). */
static inline void normal_row(int n, const double *restrict Js, const double *g, double sign, int lo, int hi,
                              double *restrict row)
{
    double g0 = sign * g[0], g1 = sign * g[1], g2 = sign * g[2];
    const double *restrict J0 = Js, *restrict J1 = Js + n, *restrict J2 = Js + 2 * n;
    for (int j = lo; j < hi; j++)
        row[j] = g0 * J0[j] + g1 * J1[j] + g2 * J2[j];
}

/* The pose of solid k in the base frame: its own for the world's (frame 0), else as placed. */
static inline const double *solid_frame(const Model *m, const Work *w, int k)
{
    return m->solid_joint[k] ? w->solid + 12 * k : m->solid_pose + 12 * k;
}

/* Proxy pair i: its signed distance, and (when row) its Jacobian row (n), from its plan
   (pair_rows, pair_sign). A self pair's row is 0 for the joints below both spheres (they move
   the pair rigidly: gᵀ (u × (c_s − c_t)) = 0 for g along c_s − c_t) and for those above both;
   between, only the higher sphere moves. */
static inline __attribute__((always_inline)) double pair_distance(const Model *m, const Work *w, int i, double *row)
{
    int a = m->pair_a[i], b = m->pair_b[i];
    const double *ca = w->c + 3 * a;
    double g[3], d;
    if (m->pair_self[i]) {
        const double *cb = w->c + 3 * b;
        double v[3] = {ca[0] - cb[0], ca[1] - cb[1], ca[2] - cb[2]};
        double r = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        if (r > 0.0) {
            double inv = 1.0 / r;
            g[0] = v[0] * inv;
            g[1] = v[1] * inv;
            g[2] = v[2] * inv;
        } else { /* coincident centres: the base frame's z axis, one of the one-sided normals */
            g[0] = g[1] = 0.0;
            g[2] = 1.0;
        }
        d = r - m->sphere_radius[a] - m->sphere_radius[b];
    } else {
        const double *T = solid_frame(m, w, b);
        double rel[3] = {ca[0] - T[9], ca[1] - T[10], ca[2] - T[11]}, x[3], gl[3];
        mat_t_vec(T, rel, x);
        d = point_distance(m, b, x, row ? gl : NULL) - m->sphere_radius[a];
        if (row)
            mat_vec(T, gl, g);
    }
    if (row) {
        const int *plan = m->pair_rows + 3 * i;
        normal_row(m->n, w->Jc + 3 * m->n * plan[0], g, m->pair_sign[i], plan[1], plan[2], row);
    }
    return d;
}

/* d (count) and J (count × n, row-major, zeroed by the caller; NULL: not wanted) of the proxy
   pairs idx (NULL: all P, count ignored). Returns 0, or −1 when q is not finite or beyond
   MAX_MAGNITUDE. */
int cd_distances(const Model *m, const double *q, int count, const int *idx, double *d, double *J, double *buf)
{
    if (bad_q(m->n, q))
        return -1;
    Work w = layout(m, buf);
    kinematics(m, q, &w, J != NULL, 0);
    if (!idx)
        count = m->n_pairs;
    if (J)
        for (int k = 0; k < count; k++)
            d[k] = pair_distance(m, &w, idx ? idx[k] : k, J + (long)m->n * k);
    else
        for (int k = 0; k < count; k++)
            d[k] = pair_distance(m, &w, idx ? idx[k] : k, NULL);
    return 0;
}

/* φ_k(x) where it is below thr; elsewhere a lower bound on it that is ≥ thr (a hull stops at the
   first facet plane at least thr away). */
static double distance_below(const Model *m, int k, const double *x, double thr)
{
    if (m->solid_kind[k] == HULL) {
        const int *H = m->solid_hull + 4 * k;
        const double *pl = m->planes + 4 * H[0];
        for (int f = 0; f < H[1]; f++) {
            double v = pl[4 * f] * x[0] + pl[4 * f + 1] * x[1] + pl[4 * f + 2] * x[2] + pl[4 * f + 3];
            if (v >= thr)
                return v;
        }
    }
    return point_distance(m, k, x, NULL);
}

/* The least signed distance of the witness points of exact pair e's tests to their solids, where
   it is below reach (else a lower bound ≥ reach): with inner_only, only the inner tests and only
   the clouds' probes (one point per connected part: a part inside a solid has all its points
   inside). A test whose two balls are farther apart than reach is skipped; stops as soon as a
   point is below stop. +inf when no point was measured. */
static double witness_minimum(const Model *m, Work *w, int e, int inner_only, double reach, double stop)
{
    double least = INFINITY;
    for (int t = m->exact_test[e]; t < m->exact_test[e + 1]; t++) {
        if (inner_only && !m->test_inner[t])
            continue;
        int b = m->test_cloud[t], k = m->test_solid[t], jb = m->cloud_joint[b];
        const double *T = solid_frame(m, w, k), *ball = m->cloud_ball + 4 * b;
        double centre[3];
        place(w->R + 9 * jb, w->p + 3 * jb, ball, centre);
        double gap = sqrt((centre[0] - T[9]) * (centre[0] - T[9]) + (centre[1] - T[10]) * (centre[1] - T[10]) +
                          (centre[2] - T[11]) * (centre[2] - T[11])) -
                     ball[3] - m->solid_ball[k];
        if (gap > reach)
            continue;
        int count = inner_only ? m->cloud_probes[b] : m->cloud_points[b + 1] - m->cloud_points[b];
        const double *P = points_of(m, w, b, count);
        for (int i = 0; i < count; i++) {
            double rel[3] = {P[3 * i] - T[9], P[3 * i + 1] - T[10], P[3 * i + 2] - T[11]}, x[3];
            mat_t_vec(T, rel, x);
            double d = distance_below(m, k, x, reach);
            if (d < least) {
                least = d;
                if (least < stop)
                    return least;
            }
        }
    }
    return least;
}

static double proxy_minimum(const Model *m, const Work *w, int e)
{
    double least = INFINITY;
    for (int i = m->exact_proxy[e]; i < m->exact_proxy[e + 1]; i++) {
        double d = pair_distance(m, w, i, NULL);
        if (d < least)
            least = d;
    }
    return least;
}

/* The proven lower bound of exact pair e from the proxy: its proxy minimum, or less where a
   point of one side lies inside the other side's solid (the spheres hold the surfaces only). */
static double pair_bound(const Model *m, Work *w, int e)
{
    double low = proxy_minimum(m, w, e), inner = witness_minimum(m, w, e, 1, 0.0, -INFINITY);
    return inner < 0.0 && inner < low ? inner : low;
}

static int screen(const Model *m, Work *w, double margin, int *cand, double *low, int *n_cand)
{
    int found = 0;
    for (int e = 0; e < m->n_exact; e++) {
        double least = proxy_minimum(m, w, e);
        int cleared = least >= margin;
        double wit = witness_minimum(m, w, e, cleared, margin, margin - PROOF_TOL);
        if (wit < margin - PROOF_TOL)
            return 1;
        if (cleared && wit >= margin)
            continue;
        if (cand) {
            cand[found] = e;
            low[found] = least < wit ? least : wit;
        }
        found++;
    }
    if (n_cand)
        *n_cand = found;
    return found ? 2 : 0;
}

/* The proven lower bound of each exact pair from the proxy (E, pair_bound). 0, or −1 (bad q). */
int cd_pair_minima(const Model *m, const double *q, double *out, double *buf)
{
    if (bad_q(m->n, q))
        return -1;
    Work w = layout(m, buf);
    kinematics(m, q, &w, 0, 1);
    for (int e = 0; e < m->n_exact; e++)
        out[e] = pair_bound(m, &w, e);
    return 0;
}

/* The collision screen at q: 0 every exact pair is cleared by the proxy (free), 1 a witness
   point proves a contact, 2 undecided: the exact pairs the proxy does not clear, unproven, are
   cand[0 … *n_cand − 1] with their proxy minima low[] (E each). −1: bad q. */
int cd_screen(const Model *m, const double *q, double margin, int *cand, double *low, int *n_cand, double *buf)
{
    if (bad_q(m->n, q))
        return -1;
    Work w = layout(m, buf);
    kinematics(m, q, &w, 0, 1);
    *n_cand = 0;
    return screen(m, &w, margin, cand, low, n_cand);
}

/* The screen of M configurations Q (M × n): status[k] ∈ {0, 1, 2} as cd_screen, −1 bad q. */
void cd_screen_batch(const Model *m, int M, const double *Q, double margin, signed char *status, double *buf)
{
    Work w = layout(m, buf);
    for (int k = 0; k < M; k++) {
        const double *q = Q + (long)m->n * k;
        if (bad_q(m->n, q)) {
            status[k] = -1;
            continue;
        }
        kinematics(m, q, &w, 0, 1);
        status[k] = (signed char)screen(m, &w, margin, NULL, NULL, NULL);
    }
}
