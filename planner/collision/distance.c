/*
 * The proxy distances of planner.collision (the compiled kernel): signed distances of an arm's
 * spheres to the world's solids and to each other, their Jacobians ∂d/∂q, the proxy bound of
 * each exact pair, and the collision screen of CollisionModel.in_collision. The same equations,
 * constants and pair order as planner/collision/distance.py, which documents the mathematics
 * and is the reference and the fallback; called through ctypes with buffers allocated there.
 *
 * Frames: T_0 = I (the base), T_j = T_{j−1} · M_j · Rot(u_j, q_j) (or · Trans(u_j q_j)) for the
 * arm's joints j = 1 … n. A sphere, a solid or a witness point is fixed in one frame T_j.
 * Matrices are row-major; a pose is 12 doubles: the rotation (9) then the translation (3).
 *
 * Layout for speed: the spheres are numbered body by body, their centres are kept as three
 * arrays (x, y, z), their point Jacobians as J_c[(3 j + axis) S + s]; the proxy pairs of one
 * exact pair form a block (every sphere of a body against every shape of an object, or every
 * sphere of another body) evaluated by loops over the spheres that the compiler vectorizes;
 * J is column-major (J[j P + i] = ∂d_i/∂q_j), so each column of a block is written contiguously.
 * cd_signed_distances takes the world pairs of one body together (world_run): the objects side
 * by side, two per SSE2 register (x86-64's baseline; a plain loop elsewhere), and the Jacobian
 * rows of its minimizers from the joints' screws, two rows at a time.
 *
 * The file is built twice on x86-64: for the baseline (SSE2) and with -mavx2 -ffp-contract=off
 * (the loader takes that one where the CPU runs AVX2: cd_cpu_avx2). The AVX2 build widens the
 * single-precision bounds to eight objects per register, evaluates boxes and cylinders in lanes
 * of four and the Jacobian rows four at a time; every double-precision value is the same IEEE operation in the same order as
 * in the baseline build (no fused multiply-add), so the two builds agree bit for bit.
 */
#include <math.h>
#include <string.h>
#ifdef __SSE2__
#include <emmintrin.h>
#endif
#ifdef __AVX2__
#include <immintrin.h>
#endif

#define MAX_MAGNITUDE 1e6 /* a joint value beyond this is refused (planner._checks) */
#define PROOF_TOL 1e-6    /* [m] a witness point proves contact when its distance < margin − this */

enum { BOX = 0, SPHERE = 1, CYLINDER = 2, CAPSULE = 3, HULL = 4 };

typedef struct {
    int n;                       /* joints */
    const double *placement;     /* n × 12: M_j */
    const double *axis;          /* n × 3: u_j, unit, in the frame after M_j */
    const int *revolute;         /* n: 1 revolute, 0 prismatic */
    int n_spheres;               /* S, numbered body by body */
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
    int n_exact;                 /* E exact pairs */
    const int *exact_block;      /* E × 5: self, spheres a0 … a1 − 1, then solids (world) or spheres (self) b0 … b1 − 1 */
    const int *exact_proxy;      /* E + 1: its proxy pairs are exact_proxy[e] … exact_proxy[e+1] − 1, a-major */
    const double *exact_ball;    /* E × 8: a ball holding side a's spheres (centre in their frame, radius),
                                    then side b's (self pairs) */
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
    int n_supports;              /* U: the shapes as support functions (GJK), the bodies' then the world's */
    const int *supp_kind;        /* U: BOX, SPHERE, CYLINDER, CAPSULE, or HULL: the points below */
    const int *supp_joint;       /* U: frame */
    const double *supp_pose;     /* U × 12, in that frame */
    const double *supp_dims;     /* U × 3, as solid_dims */
    const int *supp_points;      /* U + 1: ranges into hull_points (HULL) */
    const double *hull_points;   /* × 3: the vertices of each mesh's convex hull, in the shape's frame */
    const int *exact_support;    /* E × 5: side a's supports a0 … a1 − 1, side b's b0 … b1 − 1, convex:
                                    1 when each side is one exact convex solid (a contact is provable) */
} Model;

/* The workspace: offsets into one buffer of doubles. */
typedef struct {
    double *R, *p;   /* (n + 1) × 9, × 3: the frames T_j */
    double *w, *o;   /* n × 3: joint axis and origin in the base frame */
    double *c;       /* 3 × S: sphere centres, x then y then z */
    double *Jc;      /* 3 n × S: ∂c/∂q_j of sphere s at Jc[(3 j + axis) S + s] (jacobian_row: at Jc[3 n s + 3 j + axis]) */
    double *solid;   /* K × 12: solid poses in the base frame */
    double *x;       /* 3 × S: a block's centres in a solid's frame */
    double *g;       /* 3 × S: a block's normals (self_minimum: a row's distances) */
    double *phi;     /* S: a block's φ */
    double *d;       /* P: every proxy distance (the screens) */
    double *pts;     /* witness points in the base frame */
    double *stamp;   /* C: how many of the cloud's points are in pts for this q */
    double *supp;    /* U × 12: support shapes' poses in the base frame */
    double *spts;    /* hull points in the base frame */
    double *sstamp;  /* U: 1 when the support's pose and points are placed for this q */
    double *lin;     /* K × 4: a solid's φ and base-frame gradient at a ball centre (world_minimum) */
    double *warm;    /* E: 1 + the proxy pair that was each exact pair's minimizer at the last call
                        (0: none), then that call's q (n) and 1 once there was one: kept between
                        calls (the buffer is the caller's), a starting point only */
    int near;        /* this call's q is within WARM_STEP of the last: start from its minimizers */
    double *jstamp;  /* S: 1 when the sphere's point Jacobian is in Jc (jacobian_row's layout) */
    double *run;     /* (8 + 5 + most) × (E + 2) + 10 S + 8: a body's objects side by side (world_run):
                        margins, which (E + 2 each), then in single precision (E + 4 each) planes a, g (3),
                        least, argmin, threshold, and the hits (int); the body's spheres, each coordinate
                        four times (float); E + 2 Best; the bounds (float, the most spheres of a body ×
                        (E + 3)) */
    double *rows;    /* 6 × (E + 2): a run's Jacobian rows, the points and normals (world_run) */
    double *screw;   /* 30 n: the joints' screws in the base frame (screws), then each component four times */
    float *cf;       /* 4 S: the sphere centres x, y, z and radii in single precision (self_minimum) */
    double *tab;     /* 16 × K: the world solids' poses (12) and dims (3) component by component,
                        tab[c K + k], and 1 for a box (the lanes of world_run) */
    double *lane;    /* 22 × (E + 8): a run's points, φ and base-frame gradients (world_run), and
                        a gathered table when its solids are not consecutive */
    int n;           /* the joints */
} Work;

static int cd_most(const Model *m) /* the most spheres on side a of an exact pair */
{
    int most = 0;
    for (int e = 0; e < m->n_exact; e++)
        most = m->exact_block[5 * e + 2] - m->exact_block[5 * e + 1] > most ? m->exact_block[5 * e + 2] - m->exact_block[5 * e + 1] : most;
    return most;
}

int cd_work_size(const Model *m)
{
    int n = m->n, S = m->n_spheres, K = m->n_solids, C = m->n_clouds;
    int U = m->n_supports, most = cd_most(m);
    return 12 * (n + 1) + 6 * n + 3 * S + 3 * S * n + 12 * K + 7 * S + m->n_pairs + 3 * m->cloud_points[C] + C +
           12 * U + 3 * m->supp_points[U] + U + 4 * K + m->n_exact + n + 1 + S + (8 + 5 + most + 6) * (m->n_exact + 2) + 10 * S + 8 + 30 * n + 2 * S +
           16 * K + 22 * (m->n_exact + 8);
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
    w.x = w.solid + 12 * K;
    w.g = w.x + 3 * S;
    w.phi = w.g + 3 * S;
    w.d = w.phi + S;
    w.pts = w.d + m->n_pairs;
    w.stamp = w.pts + 3 * m->cloud_points[m->n_clouds];
    w.supp = w.stamp + m->n_clouds;
    w.spts = w.supp + 12 * m->n_supports;
    w.sstamp = w.spts + 3 * m->supp_points[m->n_supports];
    w.lin = w.sstamp + m->n_supports;
    w.warm = w.lin + 4 * K;
    w.near = 0;
    w.jstamp = w.warm + m->n_exact + n + 1;
    w.rows = w.jstamp + S;
    w.screw = w.rows + 6 * (m->n_exact + 2);
    w.cf = (float *)(w.screw + 30 * n);
    w.tab = (double *)(w.cf + 4 * S);
    w.lane = w.tab + 16 * K;
    w.run = w.lane + 22 * (m->n_exact + 8); /* last: its size depends on cd_most */
    w.n = n;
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

/* Column j (3) of the point Jacobian at the world point c: u_j × (c − o_j) for a revolute joint,
   u_j for a prismatic one (u_j, o_j: joint j's world axis and origin, from kinematics). */
static inline void point_column(const Model *m, const Work *w, int j, const double *c, double col[3])
{
    const double *wj = w->w + 3 * j, *oj = w->o + 3 * j;
    if (m->revolute[j]) {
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

/* c_i = R x_i + t (place's operations in its order) for count points x (AoS, 3 each), into the
   coordinate arrays cx, cy, cz: a loop the compiler vectorizes. */
static void centres(const double *R, const double *t, int count, const double *restrict x, double *restrict cx,
                    double *restrict cy, double *restrict cz)
{
    double r0 = R[0], r1 = R[1], r2 = R[2], r3 = R[3], r4 = R[4], r5 = R[5], r6 = R[6], r7 = R[7], r8 = R[8];
    double t0 = t[0], t1 = t[1], t2 = t[2];
    for (int i = 0; i < count; i++) {
        const double *v = x + 3 * i;
        cx[i] = (r0 * v[0] + r1 * v[1] + r2 * v[2]) + t0;
        cy[i] = (r3 * v[0] + r4 * v[1] + r5 * v[2]) + t1;
        cz[i] = (r6 * v[0] + r7 * v[1] + r8 * v[2]) + t2;
    }
}

/* The frames, the joint axes and origins, the sphere centres (and their Jacobians when jac),
   the poses of the arm's solids in the base frame when solids (the world's are their own:
   solid_frame); the witness points are placed lazily (points_of). */
static void kinematics(const Model *m, const double *q, Work *w, int jac, int solids)
{
    int n = m->n, S = m->n_spheres;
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
    double *cx = w->c, *cy = w->c + S, *cz = w->c + 2 * S;
    for (int s = 0; s < S;) { /* the centres, the spheres of one frame at a time (place's arithmetic) */
        int js = m->sphere_joint[s], end = s + 1;
        while (end < S && m->sphere_joint[end] == js)
            end++;
        centres(w->R + 9 * js, w->p + 3 * js, end - s, m->sphere_center + 3 * s, cx + s, cy + s, cz + s);
        s = end;
    }
    for (int s = 0; jac && s < S; s++) {
        int js = m->sphere_joint[s];
        double c[3] = {cx[s], cy[s], cz[s]};
        for (int j = 0; j < n; j++) {
            double col[3] = {0.0, 0.0, 0.0};
            if (j < js)
                point_column(m, w, j, c, col);
            for (int a = 0; a < 3; a++)
                w->Jc[(long)(3 * j + a) * S + s] = col[a];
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
    for (int u = 0; u < m->n_supports; u++)
        w->sstamp[u] = 0.0;
}

/* The pose of solid k in the base frame: its own for the world's (frame 0), else as placed. */
static inline const double *solid_frame(const Model *m, const Work *w, int k)
{
    return m->solid_joint[k] ? w->solid + 12 * k : m->solid_pose + 12 * k;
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
    case BOX: { /* straight-line: the first axis of largest e on a tie; Σ e² over e > 0 in axis order */
        double ex = fabs(x[0]) - h[0], ey = fabs(x[1]) - h[1], ez = fabs(x[2]) - h[2];
        int face = ey > ex ? 1 : 0;
        double worst = face ? ey : ex;
        face = ez > worst ? 2 : face;
        worst = ez > worst ? ez : worst;
        if (worst > 0.0) {
            double px = ex > 0.0 ? ex : 0.0, py = ey > 0.0 ? ey : 0.0, pz = ez > 0.0 ? ez : 0.0;
            double out = sqrt(px * px + py * py + pz * pz), inv = 1.0 / out;
            g[0] = ex > 0.0 ? (x[0] < 0.0 ? -ex : ex) * inv : 0.0;
            g[1] = ey > 0.0 ? (x[1] < 0.0 ? -ey : ey) * inv : 0.0;
            g[2] = ez > 0.0 ? (x[2] < 0.0 ? -ez : ez) * inv : 0.0;
            return out;
        }
        g[0] = g[1] = g[2] = 0.0;
        g[face] = x[face] < 0.0 ? -1.0 : 1.0;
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

/* -- the blocks: the proxy pairs of one exact pair, vectorized over spheres ------------------- */

/* φ and its unit gradient (solid frame) of the points (x, y, z)[s], s < count, for a solid of
   a primitive kind (not HULL), branch-free so that the loop vectorizes; the choices on the
   kinks are point_distance's. */
static void primitive_loop(int kind, const double *h, int count, const double *restrict x, const double *restrict y,
                           const double *restrict z, double *restrict phi, double *restrict gx, double *restrict gy,
                           double *restrict gz, int grad)
{
    switch (kind) {
    case BOX:
        for (int s = 0; s < count; s++) {
            double sx = x[s] < 0.0 ? -1.0 : 1.0, sy = y[s] < 0.0 ? -1.0 : 1.0, sz = z[s] < 0.0 ? -1.0 : 1.0;
            double ex = fabs(x[s]) - h[0], ey = fabs(y[s]) - h[1], ez = fabs(z[s]) - h[2];
            double ox = ex > 0.0 ? ex : 0.0, oy = ey > 0.0 ? ey : 0.0, oz = ez > 0.0 ? ez : 0.0;
            double out = sqrt(ox * ox + oy * oy + oz * oz);
            int fx = ex >= ey && ex >= ez, fy = !fx && ey >= ez, fz = !fx && !fy;
            double worst = fx ? ex : (fy ? ey : ez);
            int outside = worst > 0.0;
            double inv = 1.0 / (outside ? out : 1.0);
            phi[s] = outside ? out : worst;
            if (grad) { /* loop-invariant: the compiler unswitches the loop */
                gx[s] = outside ? sx * ox * inv : (fx ? sx : 0.0);
                gy[s] = outside ? sy * oy * inv : (fy ? sy : 0.0);
                gz[s] = outside ? sz * oz * inv : (fz ? sz : 0.0);
            }
        }
        break;
    case SPHERE:
        for (int s = 0; s < count; s++) {
            double r = sqrt(x[s] * x[s] + y[s] * y[s] + z[s] * z[s]), inv = 1.0 / (r > 0.0 ? r : 1.0);
            phi[s] = r - h[0];
            if (grad) { /* loop-invariant: the compiler unswitches the loop */
                gx[s] = r > 0.0 ? x[s] * inv : 1.0;
                gy[s] = y[s] * inv;
                gz[s] = z[s] * inv;
            }
        }
        break;
    case CYLINDER:
        for (int s = 0; s < count; s++) {
            double rho = sqrt(x[s] * x[s] + y[s] * y[s]), irho = 1.0 / (rho > 0.0 ? rho : 1.0);
            double ux = rho > 0.0 ? x[s] * irho : 1.0, uy = y[s] * irho, sz = z[s] < 0.0 ? -1.0 : 1.0;
            double er = rho - h[0], ez = fabs(z[s]) - h[1];
            double a = er > 0.0 ? er : 0.0, b = ez > 0.0 ? ez : 0.0, out = sqrt(a * a + b * b);
            int outside = er > 0.0 || ez > 0.0, side = er >= ez;
            double inv = 1.0 / (outside ? out : 1.0);
            phi[s] = outside ? out : (side ? er : ez);
            if (grad) { /* loop-invariant: the compiler unswitches the loop */
                gx[s] = outside ? a * ux * inv : (side ? ux : 0.0);
                gy[s] = outside ? a * uy * inv : (side ? uy : 0.0);
                gz[s] = outside ? sz * b * inv : (side ? 0.0 : sz);
            }
        }
        break;
    default: /* CAPSULE */
        for (int s = 0; s < count; s++) {
            double zc = z[s] > h[1] ? h[1] : (z[s] < -h[1] ? -h[1] : z[s]), vz = z[s] - zc;
            double r = sqrt(x[s] * x[s] + y[s] * y[s] + vz * vz), inv = 1.0 / (r > 0.0 ? r : 1.0);
            phi[s] = r - h[0];
            if (grad) { /* loop-invariant: the compiler unswitches the loop */
                gx[s] = r > 0.0 ? x[s] * inv : 1.0;
                gy[s] = y[s] * inv;
                gz[s] = vz * inv;
            }
        }
    }
}

/* World block e (spheres a0 … a1 − 1 against solids b0 … b1 − 1): d at rows exact_proxy[e] +
   (s − a0)·(b1 − b0) + (k − b0), and (when J) their Jacobian columns j < the body's joint. */
static void world_block(const Model *m, Work *w, int e, double *d, double *J, int P)
{
    const int *B = m->exact_block + 5 * e;
    int a0 = B[1], count = B[2] - B[1], k0 = B[3], nk = B[4] - B[3], row0 = m->exact_proxy[e];
    int S = m->n_spheres, joint = m->sphere_joint[a0];
    const double *cx = w->c + a0, *cy = w->c + S + a0, *cz = w->c + 2 * S + a0, *r = m->sphere_radius + a0;
    double *lx = w->x, *ly = w->x + S, *lz = w->x + 2 * S; /* centres in the solid's frame */
    double *gx = w->g, *gy = w->g + S, *gz = w->g + 2 * S; /* normals: solid's frame, then base */
    double *phi = w->phi;
    for (int k = k0; k < k0 + nk; k++) {
        const double *T = solid_frame(m, w, k);
        for (int s = 0; s < count; s++) { /* x = Rᵀ (c − t) */
            double vx = cx[s] - T[9], vy = cy[s] - T[10], vz = cz[s] - T[11];
            lx[s] = T[0] * vx + T[3] * vy + T[6] * vz;
            ly[s] = T[1] * vx + T[4] * vy + T[7] * vz;
            lz[s] = T[2] * vx + T[5] * vy + T[8] * vz;
        }
        if (m->solid_kind[k] == HULL) {
            for (int s = 0; s < count; s++) {
                double x[3] = {lx[s], ly[s], lz[s]}, g[3] = {0.0, 0.0, 0.0};
                phi[s] = point_distance(m, k, x, J ? g : NULL);
                gx[s] = g[0];
                gy[s] = g[1];
                gz[s] = g[2];
            }
        } else {
            primitive_loop(m->solid_kind[k], m->solid_dims + 3 * k, count, lx, ly, lz, phi, gx, gy, gz, J != NULL);
        }
        double *dk = d + row0 + (k - k0);
        for (int s = 0; s < count; s++)
            dk[(long)s * nk] = phi[s] - r[s];
        if (!J)
            continue;
        for (int s = 0; s < count; s++) { /* the normal in the base frame: R g */
            double ux = gx[s], uy = gy[s], uz = gz[s];
            gx[s] = T[0] * ux + T[1] * uy + T[2] * uz;
            gy[s] = T[3] * ux + T[4] * uy + T[5] * uz;
            gz[s] = T[6] * ux + T[7] * uy + T[8] * uz;
        }
        for (int j = 0; j < joint; j++) {
            const double *Jx = w->Jc + (long)(3 * j) * S + a0, *Jy = Jx + S, *Jz = Jy + S;
            double *col = J + (long)j * P + row0 + (k - k0);
            for (int s = 0; s < count; s++)
                col[(long)s * nk] = gx[s] * Jx[s] + gy[s] * Jy[s] + gz[s] * Jz[s];
        }
    }
}

/* Self block e (spheres a0 … a1 − 1 against spheres b0 … b1 − 1): d = ‖c_s − c_t‖ − r_s − r_t at
   rows exact_proxy[e] + (s − a0)·(b1 − b0) + (t − b0); J columns between the two joints (below
   both, the pair moves rigidly: gᵀ (u × (c_s − c_t)) = 0 for g along c_s − c_t; above both, 0):
   only the sphere on the higher joint moves there. */
static void self_block(const Model *m, Work *w, int e, double *d, double *J, int P)
{
    const int *B = m->exact_block + 5 * e;
    int a0 = B[1], a1 = B[2], b0 = B[3], count = B[4] - B[3], row = m->exact_proxy[e];
    int S = m->n_spheres, ja = m->sphere_joint[a0], jb = m->sphere_joint[b0];
    int lo = ja < jb ? ja : jb, hi = ja < jb ? jb : ja;
    const double *cx = w->c, *cy = w->c + S, *cz = w->c + 2 * S, *rad = m->sphere_radius;
    const double *bx = cx + b0, *by = cy + b0, *bz = cz + b0, *rb = rad + b0;
    double *gx = w->g, *gy = w->g + S, *gz = w->g + 2 * S;
    for (int s = a0; s < a1; s++, row += count) {
        double sx = cx[s], sy = cy[s], sz = cz[s], rs = rad[s];
        double *ds = d + row;
        if (!J) {
            for (int t = 0; t < count; t++) {
                double vx = sx - bx[t], vy = sy - by[t], vz = sz - bz[t];
                ds[t] = sqrt(vx * vx + vy * vy + vz * vz) - rs - rb[t];
            }
            continue;
        }
        for (int t = 0; t < count; t++) {
            double vx = sx - bx[t], vy = sy - by[t], vz = sz - bz[t];
            double r = sqrt(vx * vx + vy * vy + vz * vz), inv = 1.0 / (r > 0.0 ? r : 1.0);
            ds[t] = r - rs - rb[t];
            gx[t] = vx * inv; /* coincident centres: the base frame's z axis, a one-sided normal */
            gy[t] = vy * inv;
            gz[t] = r > 0.0 ? vz * inv : 1.0;
        }
        for (int j = lo; j < hi; j++) {
            double *col = J + (long)j * P + row;
            const double *Jx = w->Jc + (long)(3 * j) * S, *Jy = Jx + S, *Jz = Jy + S;
            if (ja > jb) { /* s moves: + nᵀ J_c(s) */
                double jx = Jx[s], jy = Jy[s], jz = Jz[s];
                for (int t = 0; t < count; t++)
                    col[t] = gx[t] * jx + gy[t] * jy + gz[t] * jz;
            } else { /* t moves: − nᵀ J_c(t) */
                const double *tx = Jx + b0, *ty = Jy + b0, *tz = Jz + b0;
                for (int t = 0; t < count; t++)
                    col[t] = -(gx[t] * tx[t] + gy[t] * ty[t] + gz[t] * tz[t]);
            }
        }
    }
}

static void block(const Model *m, Work *w, int e, double *d, double *J);

static void all_pairs(const Model *m, Work *w, double *d, double *J)
{
    for (int e = 0; e < m->n_exact; e++)
        block(m, w, e, d, J);
}

static double pair_distance(const Model *m, Work *w, int i, double *J, long stride);

/* d (count) and J (count × n, column-major: J[j·count + k], zeroed by the caller; NULL: not
   wanted) of the proxy pairs idx (NULL: all P in order, count ignored). Returns 0, or −1 when q
   is not finite or beyond MAX_MAGNITUDE. */
int cd_distances(const Model *m, const double *q, int count, const int *idx, double *d, double *J, double *buf)
{
    if (bad_q(m->n, q))
        return -1;
    Work w = layout(m, buf);
    kinematics(m, q, &w, J != NULL && !idx, 0);
    if (!idx) {
        all_pairs(m, &w, d, J);
        return 0;
    }
    if (J)
        memset(w.jstamp, 0, (size_t)m->n_spheres * sizeof(double));
    for (int k = 0; k < count; k++)
        d[k] = pair_distance(m, &w, idx[k], J ? J + k : NULL, count);
    return 0;
}

#define BOUND_SLACK 1e-9 /* [m] a bound must exceed the least so far by this (rounding) to skip */

/* A float ≥ x (x a double, not −inf): y = x + |x| 2⁻²² + 2⁻¹⁰⁰ rounds to the nearest float,
   which is ≥ y − |y| 2⁻²⁴ > x (the double sum's own rounding is 2⁻⁵³ relative). */
static inline float up32(double x)
{
    return (float)(x + fabs(x) * 0x1p-22 + 0x1p-100);
}

/* The minimizer found so far of one exact pair: its distance (the clip far before any), proxy
   pair (−1: none) and unit normal g (base frame: ∇φ_k for a world pair, c_s − c_t normalized
   for a self pair). */
typedef struct {
    double least;
    int arg;
    double g[3];
} Best;

/* Keep row (distance dist, normal g) when it is below the least so far, or equal to it and
   earlier in proxy_pairs order (the first minimizer, whatever order the rows come in). */
static inline void consider(Best *b, double dist, int row, const double *g)
{
    if (dist < b->least || (dist == b->least && b->arg >= 0 && row < b->arg)) {
        b->least = dist;
        b->arg = row;
        b->g[0] = g[0];
        b->g[1] = g[1];
        b->g[2] = g[2];
    }
}

/* φ_k and its unit gradient (solid frame) at the base-frame point (px, py, pz), x its solid-frame
   coordinates: as world_block computes them (primitive_loop on one point: branch-free, the same
   rounding; point_distance for a hull). */
static inline double solid_point(const Model *m, int k, const double *T, double px, double py, double pz, double *x,
                                 double *g)
{
    double rel[3] = {px - T[9], py - T[10], pz - T[11]}, phi;
    x[0] = T[0] * rel[0] + T[3] * rel[1] + T[6] * rel[2];
    x[1] = T[1] * rel[0] + T[4] * rel[1] + T[7] * rel[2];
    x[2] = T[2] * rel[0] + T[5] * rel[1] + T[8] * rel[2];
    if (m->solid_kind[k] == HULL)
        return point_distance(m, k, x, g);
    primitive_loop(m->solid_kind[k], m->solid_dims + 3 * k, 1, x, x + 1, x + 2, &phi, g, g + 1, g + 2, 1);
    return phi;
}

/* World row: sphere s against solid k, d = φ_k(c_s) − r_s and the normal g in the base frame,
   as the blocks compute them (the same rounding). */
static inline double world_row(const Model *m, const Work *w, int s, int k, double *g)
{
    int S = m->n_spheres;
    const double *T = solid_frame(m, w, k);
    double rel[3] = {w->c[s] - T[9], w->c[S + s] - T[10], w->c[2 * S + s] - T[11]}, x[3], gl[3];
    mat_t_vec(T, rel, x);
    double d = point_distance(m, k, x, gl) - m->sphere_radius[s];
    mat_vec(T, gl, g);
    return d;
}

/* The least proxy distance of world pair e (body spheres a0 … a1 − 1, solids b0 … b1 − 1),
   clipped at far. φ_k is convex and g_k(C) a subgradient at the centre C of the ball (C, R)
   holding the spheres, so φ_k(c_s) − r_s ≥ φ_k(C) + g_k·(c_s − C) − r_s (the supporting plane),
   and φ_k ≥ φ_k(C) − R on the ball (1-Lipschitz). The block is skipped when the ball bound is
   ≥ far; the row of least plane bound is evaluated first; every other row whose bound is above
   the least so far is skipped. */
static void world_minimum(const Model *m, Work *w, int e, const double *C, double radius, Best *best)
{
    const int *B = m->exact_block + 5 * e;
    int S = m->n_spheres, a0 = B[1], na = B[2] - B[1], b0 = B[3], nk = B[4] - B[3], row0 = m->exact_proxy[e];
    const double *cx = w->c + a0, *cy = w->c + S + a0, *cz = w->c + 2 * S + a0, *rad = m->sphere_radius + a0;
    double low = INFINITY, far = best->least;
    int warm = w->near ? (int)w->warm[e] - 1 - row0 : -1; /* the last call's minimizer in the block */
    if (nk == 1 && warm >= 0 && warm < na) {
        /* its plane: φ(c_s) ≥ φ(c_w) + g_w·(c_s − c_w), g_w the gradient at its centre c_w */
        const double *T = solid_frame(m, w, b0);
        if (far < INFINITY) { /* the ball test first: most far pairs end there */
            double rel[3] = {C[0] - T[9], C[1] - T[10], C[2] - T[11]}, x[3];
            mat_t_vec(T, rel, x);
            if (point_distance(m, b0, x, NULL) - radius >= far + BOUND_SLACK)
                return;
        }
        double g[3], dist = world_row(m, w, a0 + warm, b0, g);
        consider(best, dist, row0 + warm, g);
        double gx = g[0], gy = g[1], gz = g[2];
        double base = dist + rad[warm] - gx * cx[warm] - gy * cy[warm] - gz * cz[warm];
        for (int s = 0; s < na; s++)
            if (s != warm && base + gx * cx[s] + gy * cy[s] + gz * cz[s] - rad[s] <= best->least + BOUND_SLACK) {
                double h[3], d = world_row(m, w, a0 + s, b0, h);
                consider(best, d, row0 + s, h);
            }
        return;
    }
    for (int k = b0; k < b0 + nk; k++) { /* lin[4 k …]: φ_k(C), then g_k(C) in the base frame */
        const double *T = solid_frame(m, w, k);
        double rel[3] = {C[0] - T[9], C[1] - T[10], C[2] - T[11]}, x[3], g[3], *L = w->lin + 4 * k;
        mat_t_vec(T, rel, x);
        L[0] = point_distance(m, k, x, g);
        mat_vec(T, g, L + 1);
        low = L[0] < low ? L[0] : low;
    }
    if (na * nk == 0 || low - radius >= far + BOUND_SLACK)
        return;
    double *bound = w->d + row0; /* the bound of sphere a0 + s against solid b0 + k at bound[k na + s] */
    for (int k = 0; k < nk; k++) {
        const double *L = w->lin + 4 * (b0 + k);
        double base = L[0] - L[1] * C[0] - L[2] * C[1] - L[3] * C[2], *bk = bound + k * na;
        for (int s = 0; s < na; s++)
            bk[s] = base + L[1] * cx[s] + L[2] * cy[s] + L[3] * cz[s] - rad[s];
    }
    int first = 0;
    for (int f = 1; f < na * nk; f++)
        first = bound[f] < bound[first] ? f : first;
    if (bound[first] >= far + BOUND_SLACK)
        return;
    for (int pass = 0; pass < 2; pass++)
        for (int f = pass ? 0 : first; f < (pass ? na * nk : first + 1); f++) {
            if (pass && (f == first || bound[f] > best->least + BOUND_SLACK))
                continue;
            int s = f % na, k = f / na;
            double g[3], dist = world_row(m, w, a0 + s, b0 + k, g);
            consider(best, dist, row0 + s * nk + k, g);
        }
}

/* Self row (s, t): d = ‖c_s − c_t‖ − r_s − r_t (as self_block rounds it) and its unit normal g
   (coincident centres: the base frame's z axis). */
static inline double self_row(const Model *m, const Work *w, int s, int t, double *g)
{
    int S = m->n_spheres;
    double vx = w->c[s] - w->c[t], vy = w->c[S + s] - w->c[S + t], vz = w->c[2 * S + s] - w->c[2 * S + t];
    double r = sqrt(vx * vx + vy * vy + vz * vz), inv = 1.0 / (r > 0.0 ? r : 1.0);
    g[0] = vx * inv;
    g[1] = vy * inv;
    g[2] = r > 0.0 ? vz * inv : 1.0;
    return r - m->sphere_radius[s] - m->sphere_radius[t];
}

/* The projections p_i = u·c_i − r_i (lowest: α) or u·c_i + r_i (else: β) of spheres i < n (SoA x,
   y, z, r; n ≥ 1) at out[i], and the first i attaining the least (lowest) or the greatest of
   them; *top gets that value. Two spheres per SSE2 register where the compiler has them (lanes
   of even and odd i; a tie between them goes to the smaller i), the plain loop otherwise: the
   same operations in the same order, so p_i is as the scalar expression rounds it. */
static int project(int n, const double *restrict x, const double *restrict y, const double *restrict z,
                   const double *restrict r, const double *u, int lowest, double *restrict out, double *top)
{
    int i = 0, at = 0;
    double ext = lowest ? INFINITY : -INFINITY;
#ifdef __SSE2__
    if (n >= 2) {
        __m128d U0 = _mm_set1_pd(u[0]), U1 = _mm_set1_pd(u[1]), U2 = _mm_set1_pd(u[2]), E = _mm_set1_pd(ext);
        __m128d idx = _mm_set_pd(1.0, 0.0), two = _mm_set1_pd(2.0), A = _mm_setzero_pd();
        for (; i + 1 < n; i += 2) {
            __m128d v = _mm_add_pd(_mm_mul_pd(U0, _mm_loadu_pd(x + i)), _mm_mul_pd(U1, _mm_loadu_pd(y + i)));
            v = _mm_add_pd(v, _mm_mul_pd(U2, _mm_loadu_pd(z + i)));
            v = lowest ? _mm_sub_pd(v, _mm_loadu_pd(r + i)) : _mm_add_pd(v, _mm_loadu_pd(r + i));
            _mm_storeu_pd(out + i, v);
            __m128d better = lowest ? _mm_cmplt_pd(v, E) : _mm_cmpgt_pd(v, E);
            A = _mm_or_pd(_mm_and_pd(better, idx), _mm_andnot_pd(better, A));
            E = lowest ? _mm_min_pd(v, E) : _mm_max_pd(v, E);
            idx = _mm_add_pd(idx, two);
        }
        double e2[2], a2[2];
        _mm_storeu_pd(e2, E);
        _mm_storeu_pd(a2, A);
        int second = lowest ? e2[1] < e2[0] : e2[1] > e2[0];
        if (e2[1] == e2[0])
            second = a2[1] < a2[0];
        ext = e2[second];
        at = (int)a2[second];
    }
#endif
    for (; i < n; i++) {
        double v = u[0] * x[i] + u[1] * y[i] + u[2] * z[i];
        v = lowest ? v - r[i] : v + r[i];
        out[i] = v;
        if (lowest ? v < ext : v > ext) {
            ext = v;
            at = i;
        }
    }
    *top = ext;
    return at;
}

/* The least proxy distance of self pair e (spheres a0 … a1 − 1 against b0 … b1 − 1), clipped at
   far. For any unit u, ‖c_s − c_t‖ ≥ u·(c_s − c_t), so d_st ≥ α_s − β_t with α_s = u·c_s − r_s and
   β_t = u·c_t + r_t. The block is skipped when the balls (C_a, R_a), (C_b, R_b) holding the two
   sides are ≥ far apart; with u along C_a − C_b, the pair (argmin α, argmax β) is evaluated
   first; then u is the normal of that pair, and a row s whose bound α_s − max β is above the
   least so far is skipped (the others are computed whole: the loop vectorizes). */
static void self_minimum(const Model *m, Work *w, int e, const double *Ca, const double *ball, Best *best)
{
    const int *B = m->exact_block + 5 * e;
    int S = m->n_spheres, a0 = B[1], a1 = B[2], b0 = B[3], count = B[4] - B[3], row0 = m->exact_proxy[e];
    int jb = m->sphere_joint[b0];
    const double *cx = w->c, *cy = w->c + S, *cz = w->c + 2 * S, *rad = m->sphere_radius;
    double Cb[3], *alpha = w->phi, *beta = w->x, far = best->least;
    place(w->R + 9 * jb, w->p + 3 * jb, ball + 4, Cb);
    double u[3] = {Ca[0] - Cb[0], Ca[1] - Cb[1], Ca[2] - Cb[2]};
    double dist = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    if (a1 == a0 || count == 0 || dist - ball[3] - ball[7] >= far + BOUND_SLACK)
        return;
    double bottom, top; /* the least α, the greatest β */
    int s0 = a0, t0 = 0, warm = w->near ? (int)w->warm[e] - 1 - row0 : -1; /* the last call's minimizer */
    int start = warm >= 0 && warm < (a1 - a0) * count;
    if (start) { /* its normal is the second pass's u */
        s0 = a0 + warm / count;
        t0 = warm % count;
        double g[3], d0 = self_row(m, w, s0, b0 + t0, g);
        consider(best, d0, row0 + warm, g);
        u[0] = cx[s0] - cx[b0 + t0];
        u[1] = cy[s0] - cy[b0 + t0];
        u[2] = cz[s0] - cz[b0 + t0];
    }
    for (int pass = start; pass < 2; pass++) {
        double norm = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
        if (norm > 0.0) {
            u[0] /= norm;
            u[1] /= norm;
            u[2] /= norm;
        } else {
            u[0] = u[1] = 0.0;
            u[2] = 1.0;
        }
        s0 = a0 + project(a1 - a0, cx + a0, cy + a0, cz + a0, rad + a0, u, 1, alpha + a0, &bottom);
        t0 = project(count, cx + b0, cy + b0, cz + b0, rad + b0, u, 0, beta, &top);
        if (pass)
            break;
        double g[3], d0 = self_row(m, w, s0, b0 + t0, g);
        consider(best, d0, row0 + (s0 - a0) * count + t0, g);
        u[0] = cx[s0] - cx[b0 + t0];
        u[1] = cy[s0] - cy[b0 + t0];
        u[2] = cz[s0] - cz[b0 + t0];
    }
    /* A row's candidates, without square roots and in single precision: the row's distance
       d = ‖v‖ − r_s − r_t (v = c_s − c_t, as self_row rounds it) is ≤ the least so far L only if
       ‖v‖ ≤ τ = L + r_s + r_t + BOUND_SLACK (the slack exceeds d's rounding for lengths below
       10⁶ m). In floats (u = 2⁻²⁴; c̃ = fl(c), |c̃ − c| ≤ u cmax per coordinate, cmax a bound on
       every |coordinate| of both sides, from their balls) each difference is within 4u cmax, so
       ‖ṽ‖ ≤ ‖v‖ + 7u cmax, and the sums of squares, the threshold τ̃ (from up32(L + r_s +
       BOUND_SLACK + M) + fl(r_t)) and τ̃|τ̃| round by at most 4u relative each: with
       M = 2⁻²⁰ (cmax + |L| + 2 rmax) + 1e-9 ≥ 7u cmax (1 + 2u) + u r_t + 4u τ, every row with
       d ≤ L has fl(ṽ²) ≤ fl(τ̃|τ̃|). self_row then decides. Four columns per SSE register where
       the compiler has them, the plain loop (the same float operations) for the rest. */
    double cmax = fabs(Ca[0]) > fabs(Ca[1]) ? fabs(Ca[0]) : fabs(Ca[1]);
    cmax = (fabs(Ca[2]) > cmax ? fabs(Ca[2]) : cmax) + ball[3];
    for (int i = 0; i < 3; i++)
        cmax = fabs(Cb[i]) + ball[7] > cmax ? fabs(Cb[i]) + ball[7] : cmax;
    double rmax = ball[3] > ball[7] ? ball[3] : ball[7];
    const float *fx = w->cf, *fy = fx + S, *fz = fy + S, *fr = fz + S;
    const float *bx = fx + b0, *by = fy + b0, *bz = fz + b0, *rb = fr + b0;
    for (int s = a0; s < a1; s++) {
        double least = best->least;
        if (alpha[s] - top > least + BOUND_SLACK)
            continue;
        double M = 0x1p-20 * (cmax + fabs(least) + 2.0 * rmax) + 1e-9;
        float sx = fx[s], sy = fy[s], sz = fz[s], reach = up32(least + rad[s] + BOUND_SLACK + M);
        int t = 0;
#ifdef __AVX2__
        __m256 WX = _mm256_set1_ps(sx), WY = _mm256_set1_ps(sy), WZ = _mm256_set1_ps(sz), WR = _mm256_set1_ps(reach);
        __m256 WABS = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
        for (; t + 7 < count; t += 8) { /* eight columns per register: each lane as below */
            __m256 vx = _mm256_sub_ps(WX, _mm256_loadu_ps(bx + t)), vy = _mm256_sub_ps(WY, _mm256_loadu_ps(by + t));
            __m256 vz = _mm256_sub_ps(WZ, _mm256_loadu_ps(bz + t)), tau = _mm256_add_ps(WR, _mm256_loadu_ps(rb + t));
            __m256 v2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(vx, vx), _mm256_mul_ps(vy, vy)), _mm256_mul_ps(vz, vz));
            int hit = _mm256_movemask_ps(_mm256_cmp_ps(v2, _mm256_mul_ps(tau, _mm256_and_ps(tau, WABS)), _CMP_LE_OQ));
            for (int l = 0; hit; l++, hit >>= 1)
                if (hit & 1) {
                    double g[3], d = self_row(m, w, s, b0 + t + l, g);
                    consider(best, d, row0 + (s - a0) * count + t + l, g);
                }
        }
#endif
#ifdef __SSE2__
        __m128 SX = _mm_set1_ps(sx), SY = _mm_set1_ps(sy), SZ = _mm_set1_ps(sz), RE = _mm_set1_ps(reach);
        __m128 ABS = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
        for (; t + 3 < count; t += 4) {
            __m128 vx = _mm_sub_ps(SX, _mm_loadu_ps(bx + t)), vy = _mm_sub_ps(SY, _mm_loadu_ps(by + t));
            __m128 vz = _mm_sub_ps(SZ, _mm_loadu_ps(bz + t)), tau = _mm_add_ps(RE, _mm_loadu_ps(rb + t));
            __m128 v2 = _mm_add_ps(_mm_add_ps(_mm_mul_ps(vx, vx), _mm_mul_ps(vy, vy)), _mm_mul_ps(vz, vz));
            int hit = _mm_movemask_ps(_mm_cmple_ps(v2, _mm_mul_ps(tau, _mm_and_ps(tau, ABS))));
            for (int l = 0; hit; l++, hit >>= 1)
                if (hit & 1) {
                    double g[3], d = self_row(m, w, s, b0 + t + l, g);
                    consider(best, d, row0 + (s - a0) * count + t + l, g);
                }
        }
#endif
        for (; t < count; t++) {
            float vx = sx - bx[t], vy = sy - by[t], vz = sz - bz[t], tau = reach + rb[t];
            if (vx * vx + vy * vy + vz * vz <= tau * fabsf(tau)) {
                double g[3], d = self_row(m, w, s, b0 + t, g);
                consider(best, d, row0 + (s - a0) * count + t, g);
            }
        }
    }
}

/* The columns [lo, hi) in which proxy pair i's distance moves, the sphere src whose point
   Jacobian they take and its sign: a world pair's sphere a in the columns below its joint; a self
   pair's sphere on the higher joint (sign −1 when that is b), in the columns between the two
   joints (below both the pair moves rigidly). */
static void pair_columns(const Model *m, int i, int *lo, int *hi, int *src, double *sign)
{
    int a = m->pair_a[i], b = m->pair_b[i];
    *lo = 0, *hi = m->sphere_joint[a], *src = a, *sign = 1.0;
    if (m->pair_self[i]) {
        int jb = m->sphere_joint[b];
        if (jb > *hi) {
            *lo = *hi;
            *hi = jb;
            *src = b;
            *sign = -1.0;
        } else {
            *lo = jb;
        }
    }
}

/* Row J[j·stride], j < n, of the Jacobian of proxy pair i with unit normal g: gᵀ J_c(s) (world),
   gᵀ (J_c(s) − J_c(t)) (self: only the sphere on the higher joint moves in the columns between
   the two joints; below both the pair moves rigidly). The point Jacobian of a sphere is computed
   once per q (w->jstamp), as kinematics computes it. */
static void jacobian_row(const Model *m, Work *w, int i, const double *g, double *J, long stride)
{
    int S = m->n_spheres, n = m->n;
    int lo, hi, src;
    double sign;
    pair_columns(m, i, &lo, &hi, &src, &sign);
    double *col = w->Jc + 3 * n * src; /* the columns of sphere src: col[3 j + axis] */
    if (w->jstamp[src] == 0.0) {
        double c[3] = {w->c[src], w->c[S + src], w->c[2 * S + src]};
        for (int j = 0; j < m->sphere_joint[src]; j++)
            point_column(m, w, j, c, col + 3 * j);
        w->jstamp[src] = 1.0;
    }
    for (int j = lo; j < hi; j++)
        J[j * stride] = sign * (g[0] * col[3 * j] + g[1] * col[3 * j + 1] + g[2] * col[3 * j + 2]);
}

/* One proxy pair i (the subsets of cd_distances): its signed distance, and (when J) its
   Jacobian row at J[j·stride], as the blocks compute them (the same rounding). */
static double pair_distance(const Model *m, Work *w, int i, double *J, long stride)
{
    double g[3];
    int a = m->pair_a[i], b = m->pair_b[i];
    double d = m->pair_self[i] ? self_row(m, w, a, b, g) : world_row(m, w, a, b, g);
    if (J)
        jacobian_row(m, w, i, g, J, stride);
    return d;
}

#define WARM_STEP 0.2 /* [rad] (or m) a q this near the last call's starts from its minimizers */

/* The arguments of cd_signed_distances (one pointer from Python: its fields are set once). */
typedef struct {
    const double *q; /* n: the configuration */
    double far;      /* the clip [m] (inf: none) */
    int count;       /* the rows: idx[0 … count − 1], or all E in order when idx is NULL */
    const int *idx;
    double *d;   /* count: the distances */
    double *J;   /* count × n, column-major (J[j·count + r]), every entry written; NULL: not wanted */
    int *arg;    /* count: the minimizers */
    double *buf; /* the workspace (cd_work_size) */
} Call;

/* The screw of each joint in the base frame (U_j, V_j), so that the velocity of a point c of a
   body moved by joint j is U_j × c + V_j: (u_j, o_j × u_j) for a revolute joint, (0, u_j) for a
   prismatic one. Then gᵀ ∂c/∂q_j = U_j·(c × g) + V_j·g (jacobian_rows). */
static void screws(const Model *m, Work *w)
{
    for (int j = 0; j < m->n; j++) {
        const double *u = w->w + 3 * j, *o = w->o + 3 * j;
        double *s = w->screw + 6 * j;
        if (m->revolute[j]) {
            s[0] = u[0];
            s[1] = u[1];
            s[2] = u[2];
            s[3] = o[1] * u[2] - o[2] * u[1];
            s[4] = o[2] * u[0] - o[0] * u[2];
            s[5] = o[0] * u[1] - o[1] * u[0];
        } else {
            s[0] = s[1] = s[2] = 0.0;
            s[3] = u[0];
            s[4] = u[1];
            s[5] = u[2];
        }
        for (int i = 0; i < 6; i++) /* and each component four times (jacobian_lanes' operands) */
            for (int l = 0; l < 4; l++)
                w->screw[6 * m->n + 24 * j + 4 * i + l] = s[i];
    }
}

/* Jacobian rows k ≥ k0 of points c_k with unit normals g_k (SoA), W rows per vector (GCC and
   Clang vector extensions: each lane the same IEEE operations in the same order as a row alone):
   J[j·stride + k] = sign (U_j·(c_k × g_k) + V_j·g_k) for lo ≤ j < hi, the screw components read
   from their four copies (screws). With whole, only whole vectors (k + W ≤ count); otherwise up to
   count, the last vector's lanes beyond count reading the operands' padding and not stored. Returns
   the first row not done. */
#define JACOBIAN_LANES(W)                                                                                          \
    static inline __attribute__((always_inline)) int jacobian_lanes_##W(                                           \
        const Work *w, int k, int count, int whole, const double *restrict cx, const double *restrict cy,          \
        const double *restrict cz, const double *restrict gx, const double *restrict gy, const double *restrict gz, \
        int lo, int hi, double sign, double *restrict J, long stride)                                              \
    {                                                                                                              \
        typedef double V __attribute__((vector_size(8 * (W))));                                                    \
        V sg = (V){0.0} + sign;                                                                                    \
        for (; whole ? k + (W) <= count : k < count; k += (W)) {                                                   \
            V CX, CY, CZ, GX, GY, GZ;                                                                              \
            memcpy(&CX, cx + k, sizeof CX);                                                                        \
            memcpy(&CY, cy + k, sizeof CY);                                                                        \
            memcpy(&CZ, cz + k, sizeof CZ);                                                                        \
            memcpy(&GX, gx + k, sizeof GX);                                                                        \
            memcpy(&GY, gy + k, sizeof GY);                                                                        \
            memcpy(&GZ, gz + k, sizeof GZ);                                                                        \
            V MX = CY * GZ - CZ * GY, MY = CZ * GX - CX * GZ, MZ = CX * GY - CY * GX;                              \
            for (int j = lo; j < hi; j++) {                                                                        \
                const double *s = w->screw + 6 * w->n + 24 * j; /* each component four times */                    \
                V S0, S1, S2, S3, S4, S5;                                                                          \
                memcpy(&S0, s, sizeof S0);                                                                         \
                memcpy(&S1, s + 4, sizeof S1);                                                                     \
                memcpy(&S2, s + 8, sizeof S2);                                                                     \
                memcpy(&S3, s + 12, sizeof S3);                                                                    \
                memcpy(&S4, s + 16, sizeof S4);                                                                    \
                memcpy(&S5, s + 20, sizeof S5);                                                                    \
                V row = S0 * MX + S1 * MY;                                                                         \
                row = row + S2 * MZ;                                                                               \
                row = row + S3 * GX;                                                                               \
                row = row + S4 * GY;                                                                               \
                row = (row + S5 * GZ) * sg;                                                                        \
                if (k + (W) <= count)                                                                              \
                    memcpy(J + j * stride + k, &row, sizeof row);                                                  \
                else                                                                                               \
                    for (int l = 0; k + l < count; l++)                                                            \
                        J[j * stride + k + l] = row[l];                                                            \
            }                                                                                                      \
        }                                                                                                          \
        return k;                                                                                                  \
    }

#ifdef __AVX2__
JACOBIAN_LANES(4)
#endif
#ifdef __SSE2__
JACOBIAN_LANES(2)
#else
JACOBIAN_LANES(1)
#endif

/* Jacobian rows k < count of points c_k with unit normals g_k (SoA, padded to an even count):
   J[j·stride + k] = sign (U_j·(c_k × g_k) + V_j·g_k) for lo ≤ j < hi. Four rows at a time in
   AVX2 registers (the AVX2 build), then two at a time in SSE2 registers where the compiler has
   them, one at a time otherwise (the same operations in the same order: one row alone comes out
   as it does beside others). */
static void jacobian_rows(const Work *w, int count, const double *restrict cx, const double *restrict cy,
                          const double *restrict cz, const double *restrict gx, const double *restrict gy,
                          const double *restrict gz, int lo, int hi, double sign, double *restrict J, long stride)
{
    int k = 0;
#ifdef __AVX2__
    k = jacobian_lanes_4(w, k, count, 1, cx, cy, cz, gx, gy, gz, lo, hi, sign, J, stride);
#endif
#ifdef __SSE2__
    jacobian_lanes_2(w, k, count, 0, cx, cy, cz, gx, gy, gz, lo, hi, sign, J, stride);
#else
    jacobian_lanes_1(w, k, count, 0, cx, cy, cz, gx, gy, gz, lo, hi, sign, J, stride);
#endif
}

/* The Jacobian row of proxy pair i with unit normal g at J[j·stride]: gᵀ J_c(s) (world),
   gᵀ (J_c(s) − J_c(t)) (self: only the sphere on the higher joint moves in the columns between
   the two joints; below both the pair moves rigidly), through jacobian_rows. */
static void pair_row(const Model *m, const Work *w, int i, const double *g, double *J, long stride)
{
    int S = m->n_spheres;
    int lo, hi, src;
    double sign;
    pair_columns(m, i, &lo, &hi, &src, &sign);
    double c[6] = {w->c[src], 0.0, w->c[S + src], 0.0, w->c[2 * S + src], 0.0};
    double n[6] = {g[0], 0.0, g[1], 0.0, g[2], 0.0};
    jacobian_rows(w, 1, c, c + 2, c + 4, n, n + 2, n + 4, lo, hi, sign, J, stride);
}

/* Row r of the call from exact pair e's minimizer: d, arg, the warm start, and (when jac) the
   Jacobian row. */
static inline void finish(const Model *m, Work *w, const Call *c, int r, int e, int rows, const Best *best, int jac)
{
    c->d[r] = best->least;
    c->arg[r] = best->arg;
    if (best->arg >= 0)
        w->warm[e] = best->arg + 1;
    if (jac && c->J) { /* every entry of row r once: the minimizer's columns, 0 elsewhere */
        int lo = 0, hi = 0, src;
        double sign;
        if (best->arg >= 0) {
            pair_columns(m, best->arg, &lo, &hi, &src, &sign);
            pair_row(m, w, best->arg, best->g, c->J + r, rows);
        }
        for (int j = 0; j < m->n; j++)
            if (j < lo || j >= hi)
                c->J[(long)j * rows + r] = 0.0;
    }
}

/* Supporting-plane bounds of one body's spheres (c_i, r_i), i < na, against K objects side by
   side, in single precision: b_ki = a_k + g_k·c_i − r_i, stored at bound[i K + k], with per
   object the least bound least[k] and the first sphere attaining it arg[k]. The spheres come as
   sp[20 i …] = (x ×4, y ×4, z ×4, r ×4, i ×4); the objects eight at a time in AVX2 registers
   (the AVX2 build), then four at a time in SSE2 registers where the compiler has them (x86-64
   always does; the plain loop is the same arithmetic: each lane rounds as it does). K is a
   multiple of 4. The bounds only choose which rows are evaluated in double precision (world_run
   allows for their rounding: plane_margin). */
static __attribute__((noinline)) void plane_bounds(int na, int K, const float *restrict sp, const float *restrict a,
                                                   const float *restrict gx, const float *restrict gy,
                                                   const float *restrict gz, float *restrict bound,
                                                   float *restrict least, float *restrict arg)
{
    int k = 0;
#ifdef __AVX2__
    for (; k + 7 < K; k += 8) { /* eight objects per register: each lane the same operations */
        __m256 A = _mm256_loadu_ps(a + k), X = _mm256_loadu_ps(gx + k), Y = _mm256_loadu_ps(gy + k);
        __m256 Z = _mm256_loadu_ps(gz + k), lo = _mm256_set1_ps(INFINITY), at = _mm256_setzero_ps();
        for (int i = 0; i < na; i++) {
            const float *t = sp + 20 * i;
            __m256 cx = _mm256_broadcast_ss(t), cy = _mm256_broadcast_ss(t + 4), cz = _mm256_broadcast_ss(t + 8);
            __m256 v = _mm256_add_ps(_mm256_add_ps(A, _mm256_mul_ps(X, cx)), _mm256_mul_ps(Y, cy));
            v = _mm256_sub_ps(_mm256_add_ps(v, _mm256_mul_ps(Z, cz)), _mm256_broadcast_ss(t + 12));
            __m256 less = _mm256_cmp_ps(v, lo, _CMP_LT_OQ);
            _mm256_storeu_ps(bound + (long)i * K + k, v);
            at = _mm256_blendv_ps(at, _mm256_broadcast_ss(t + 16), less);
            lo = _mm256_min_ps(v, lo);
        }
        _mm256_storeu_ps(least + k, lo);
        _mm256_storeu_ps(arg + k, at);
    }
#endif
#ifdef __SSE2__
    for (; k < K; k += 4) {
        __m128 A = _mm_loadu_ps(a + k), X = _mm_loadu_ps(gx + k), Y = _mm_loadu_ps(gy + k);
        __m128 Z = _mm_loadu_ps(gz + k), lo = _mm_set1_ps(INFINITY), at = _mm_setzero_ps();
        for (int i = 0; i < na; i++) {
            const float *t = sp + 20 * i;
            __m128 v = _mm_add_ps(_mm_add_ps(A, _mm_mul_ps(X, _mm_loadu_ps(t))), _mm_mul_ps(Y, _mm_loadu_ps(t + 4)));
            v = _mm_sub_ps(_mm_add_ps(v, _mm_mul_ps(Z, _mm_loadu_ps(t + 8))), _mm_loadu_ps(t + 12));
            __m128 less = _mm_cmplt_ps(v, lo);
            _mm_storeu_ps(bound + (long)i * K + k, v);
            at = _mm_or_ps(_mm_and_ps(less, _mm_loadu_ps(t + 16)), _mm_andnot_ps(less, at));
            lo = _mm_min_ps(v, lo);
        }
        _mm_storeu_ps(least + k, lo);
        _mm_storeu_ps(arg + k, at);
    }
#else
    for (; k < K; k++) {
        float lo = INFINITY, at = 0.0f;
        for (int i = 0; i < na; i++) {
            const float *t = sp + 20 * i;
            float v = a[k] + gx[k] * t[0] + gy[k] * t[4] + gz[k] * t[8] - t[12];
            bound[(long)i * K + k] = v;
            at = v < lo ? t[16] : at;
            lo = v < lo ? v : lo;
        }
        least[k] = lo;
        arg[k] = at;
    }
#endif
}

/* hit[k] = how many of the bounds bound[i K + k], i < na, are ≤ thr[k] (K a multiple of 4). */
static __attribute__((noinline)) void bound_hits(int na, int K, const float *restrict bound, const float *restrict thr,
                                                 int *restrict hit)
{
    int k = 0;
#ifdef __AVX2__
    for (; k + 7 < K; k += 8) {
        __m256 t = _mm256_loadu_ps(thr + k);
        __m256i count = _mm256_setzero_si256();
        for (int i = 0; i < na; i++)
            count = _mm256_sub_epi32(count, _mm256_castps_si256(_mm256_cmp_ps(_mm256_loadu_ps(bound + (long)i * K + k), t, _CMP_LE_OQ)));
        _mm256_storeu_si256((__m256i *)(hit + k), count);
    }
#endif
#ifdef __SSE2__
    for (; k < K; k += 4) {
        __m128 t = _mm_loadu_ps(thr + k);
        __m128i count = _mm_setzero_si128(); /* a lane's mask is −1 where the bound is ≤ thr */
        for (int i = 0; i < na; i++)
            count = _mm_sub_epi32(count, _mm_castps_si128(_mm_cmple_ps(_mm_loadu_ps(bound + (long)i * K + k), t)));
        _mm_storeu_si128((__m128i *)(hit + k), count);
    }
#else
    for (; k < K; k++) {
        hit[k] = 0;
        for (int i = 0; i < na; i++)
            hit[k] += bound[(long)i * K + k] <= thr[k];
    }
#endif
}

/* How far a bound of plane_bounds can be below or above the one in real arithmetic from the same
   doubles: each single-precision bound a + g_x x + g_y y + g_z z − r rounds seven times (the four
   conversions of its operands a, g, c to float are exact for none of them, then three products
   and four sums: at most 7 rounding steps on any term), so with u = 2⁻²⁴ it is within
   γ₇ Σ|terms| ≤ 7u/(1 − 7u) (|a| + ‖g‖₁ max_i ‖c_i‖_∞ + max_i r_i) of the real value, and
   7u/(1 − 7u) < 4.2e-7 < 2⁻²⁰. Σ|terms| bounds each term's magnitude over the body's spheres
   (cmax = max_i ‖c_i‖_∞, rmax = max_i r_i). */
static inline double plane_margin(double a, const double *g, double cmax, double rmax)
{
    return 0x1p-20 * (fabs(a) + (fabs(g[0]) + fabs(g[1]) + fabs(g[2])) * cmax + rmax);
}

/* The world solids' table (Work.tab): pose and dims of solid k at tab[c K + k], c < 15, and
   tab[15 K + k] = 1 for a box (0 otherwise), for the lanes of world_run. */
static void solid_table(const Model *m, Work *w)
{
    int K = m->n_solids;
    for (int k = 0; k < K; k++) {
        const double *T = m->solid_pose + 12 * k, *h = m->solid_dims + 3 * k;
        for (int c = 0; c < 12; c++)
            w->tab[c * K + k] = T[c];
        for (int c = 0; c < 3; c++)
            w->tab[(12 + c) * K + k] = h[c];
        w->tab[15 * K + k] = m->solid_kind[k] == BOX ? 1.0 : 0.0;
    }
}

/* GCC vectorizes a loop of selects only when it may compute both sides of each (with
   -fno-trapping-math: the operations not taken may raise floating-point flags, which nothing
   here reads; the values computed are the same IEEE operations either way). */
#if defined(__GNUC__) && !defined(__clang__)
#define LANES_OPT __attribute__((optimize("no-trapping-math")))
#else
#define LANES_OPT
#endif

/* φ and its unit gradient in the base frame at the points (px, py, pz)[l], l < count, of boxes
   and cylinders side by side: lane l's solid has pose t[c ld + l] (c < 12: the rotation, then
   the translation), dims t[(12 + c) ld + l] and is a box where t[15 ld + l] ≠ 0, a cylinder
   elsewhere. The same operations in the same order as world_row (mat_t_vec, point_distance,
   mat_vec), so the same bits, but branch-free, so that the compiler vectorizes the loop (two
   lanes per SSE2 register, four per AVX2 register). A lane of another kind gets a meaningless
   value (the caller evaluates those alone). */
static inline __attribute__((always_inline)) LANES_OPT void lanes_of(int kinds, int count, const double *restrict t,
                                                                long ld, const double *restrict px,
                                                                const double *restrict py,
                                                                const double *restrict pz, double *restrict phi,
                                                                double *restrict gx, double *restrict gy,
                                                                double *restrict gz)
{
    for (int l = 0; l < count; l++) {
        const double *T = t + l;
        double r0 = px[l] - T[9 * ld], r1 = py[l] - T[10 * ld], r2 = pz[l] - T[11 * ld];
        double x0 = T[0] * r0 + T[3 * ld] * r1 + T[6 * ld] * r2;
        double x1 = T[ld] * r0 + T[4 * ld] * r1 + T[7 * ld] * r2;
        double x2 = T[2 * ld] * r0 + T[5 * ld] * r1 + T[8 * ld] * r2;
        double h0 = T[12 * ld], h1 = T[13 * ld], h2 = T[14 * ld];
        int box = kinds == 1 ? 1 : (kinds == 2 ? 0 : T[15 * ld] != 0.0);
        /* box (point_distance's BOX); every operation computed, then the pieces selected */
        double ex = fabs(x0) - h0, ey = fabs(x1) - h1, ez = fabs(x2) - h2;
        int f1 = ey > ex;
        double worst = f1 ? ey : ex;
        int f2 = ez > worst;
        worst = f2 ? ez : worst;
        int f0 = !(f1 | f2);
        f1 = f1 & !f2;
        double qx = ex > 0.0 ? ex : 0.0, qy = ey > 0.0 ? ey : 0.0, qz = ez > 0.0 ? ez : 0.0;
        double out = sqrt(qx * qx + qy * qy + qz * qz);
        int outside = worst > 0.0;
        double inv = 1.0 / (outside ? out : 1.0);
        double ox = (x0 < 0.0 ? -ex : ex) * inv, oy = (x1 < 0.0 ? -ey : ey) * inv, oz = (x2 < 0.0 ? -ez : ez) * inv;
        double sx = x0 < 0.0 ? -1.0 : 1.0, sy = x1 < 0.0 ? -1.0 : 1.0, sz = x2 < 0.0 ? -1.0 : 1.0;
        double bx = outside ? (ex > 0.0 ? ox : 0.0) : (f0 ? sx : 0.0);
        double by = outside ? (ey > 0.0 ? oy : 0.0) : (f1 ? sy : 0.0);
        double bz = outside ? (ez > 0.0 ? oz : 0.0) : (f2 ? sz : 0.0);
        double bphi = outside ? out : worst;
        /* cylinder (point_distance's CYLINDER) */
        double rho = sqrt(x0 * x0 + x1 * x1), irho = rho > 0.0 ? rho : 1.0;
        double dx = x0 / irho, dy = x1 / irho;
        double ux = rho > 0.0 ? dx : 1.0, uy = rho > 0.0 ? dy : 0.0;
        double er = rho - h0, ez2 = fabs(x2) - h1;
        double a = er > 0.0 ? er : 0.0, b = ez2 > 0.0 ? ez2 : 0.0, cout = sqrt(a * a + b * b);
        int coutside = (er > 0.0) | (ez2 > 0.0), side = er >= ez2;
        double cden = coutside ? cout : 1.0;
        double kx = a * ux / cden, ky = a * uy / cden, kz = sz * b / cden;
        double cx = coutside ? kx : (side ? ux : 0.0);
        double cy = coutside ? ky : (side ? uy : 0.0);
        double cz = coutside ? kz : (side ? 0.0 : sz);
        double cphi = coutside ? cout : (side ? er : ez2);
        double g0 = box ? bx : cx, g1 = box ? by : cy, g2 = box ? bz : cz;
        phi[l] = box ? bphi : cphi;
        gx[l] = T[0] * g0 + T[ld] * g1 + T[2 * ld] * g2;
        gy[l] = T[3 * ld] * g0 + T[4 * ld] * g1 + T[5 * ld] * g2;
        gz[l] = T[6 * ld] * g0 + T[7 * ld] * g1 + T[8 * ld] * g2;
    }
}

/* lanes_of for runs of boxes only (kinds 1), cylinders only (2) or both (3): the loop of each
   computes only its kinds' pieces. */
static __attribute__((noinline)) LANES_OPT void lanes(int kinds, int count, const double *restrict t, long ld,
                                                      const double *restrict px, const double *restrict py,
                                                      const double *restrict pz, double *restrict phi,
                                                      double *restrict gx, double *restrict gy, double *restrict gz)
{
    if (kinds == 1)
        lanes_of(1, count, t, ld, px, py, pz, phi, gx, gy, gz);
    else if (kinds == 2)
        lanes_of(2, count, t, ld, px, py, pz, phi, gx, gy, gz);
    else
        lanes_of(3, count, t, ld, px, py, pz, phi, gx, gy, gz);
}

/* 1 where world_run evaluates boxes and cylinders in lanes (the AVX2 build: blends make the
   branch-free loop pay), 0 where it evaluates every solid alone (the same results). */
#ifdef __AVX2__
#define LANES 1
#else
#define LANES 0
#endif

/* The world pairs e0 … e0 + K − 1 (rows r0 … of the call) of one body (spheres a0 … a1 − 1, the
   ball (C, radius) holding them) against objects of one solid each, side by side. φ_k is convex
   and g_k a (sub)gradient of it at C, so φ_k(c_i) − r_i ≥ φ_k(C) + g_k·(c_i − C) − r_i (the
   supporting plane of world_minimum). Per object: φ_k and g_k at C; an object whose ball bound
   φ_k(C) − radius is ≥ far is clipped; the others' planes bound every sphere (plane_bounds, in
   single precision: a bound counts as its value less plane_margin); the sphere of least bound is
   evaluated; then the other spheres whose bound is not above the least distance so far
   (bound_hits counts them: usually none). In the AVX2 build φ_k and g_k of the boxes and
   cylinders, at C and at each object's sphere of least bound, come from lanes (four objects
   per register, the same bits as world_row); any other solid is evaluated alone. */
static void world_run(const Model *m, Work *w, const Call *c, int r0, int e0, int K, int rows, const double *C,
                      double radius)
{
    const int *B = m->exact_block + 5 * e0;
    int S = m->n_spheres, E = m->n_exact + 2, a0 = B[1], na = B[2] - B[1], live = 0;
    const double *cx = w->c + a0, *cy = w->c + S + a0, *cz = w->c + 2 * S + a0, *rad = m->sphere_radius + a0;
    int F = E + 2; /* ≥ the objects padded to a multiple of 4 */
    double far = c->far, *margin = w->run, *which = margin + E;
    float *a = (float *)(which + E), *gx = a + F, *gy = gx + F, *gz = gy + F, *least = gz + F, *arg = least + F;
    float *thr = arg + F, *sp = thr + 2 * F; /* 20 floats per sphere, after the hits */
    int *hit = (int *)(thr + F);
    Best *best = (Best *)(sp + 20 * S); /* each live object's minimizer so far */
    float *bound = (float *)(best + E);           /* na × (live, padded) */
    double *jx = w->rows, *jy = jx + E, *jz = jy + E, *nx = jz + E, *ny = nx + E, *nz = ny + E;
    jx[K] = jy[K] = jz[K] = nx[K] = ny[K] = nz[K] = 0.0; /* the padding of jacobian_rows' pairs */
    for (int i = 0; i < na; i++) {
        float *t = sp + 20 * i;
#ifdef __SSE2__
        _mm_storeu_ps(t, _mm_set1_ps((float)cx[i]));
        _mm_storeu_ps(t + 4, _mm_set1_ps((float)cy[i]));
        _mm_storeu_ps(t + 8, _mm_set1_ps((float)cz[i]));
        _mm_storeu_ps(t + 12, _mm_set1_ps((float)rad[i]));
        _mm_storeu_ps(t + 16, _mm_set1_ps((float)i));
#else
        for (int l = 0; l < 4; l++) {
            t[l] = (float)cx[i];
            t[4 + l] = (float)cy[i];
            t[8 + l] = (float)cz[i];
            t[12 + l] = (float)rad[i];
            t[16 + l] = (float)i;
        }
#endif
    }
    /* the ball holds the spheres: ‖c_i‖∞ ≤ ‖C‖∞ + radius and r_i ≤ radius (plane_margin) */
    double cmax = fabs(C[0]) > fabs(C[1]) ? fabs(C[0]) : fabs(C[1]);
    cmax = (fabs(C[2]) > cmax ? fabs(C[2]) : cmax) + radius;
    /* φ_k and g_k at C: boxes and cylinders of frame 0 in lanes, any other solid alone */
    int NS = m->n_solids, s0 = m->exact_block[5 * e0 + 3], consecutive = 1, alone = 0, kinds = 0;
    double *lx = w->lane, *ly = lx + E + 8, *lz = ly + E + 8, *lphi = lz + E + 8, *lgx = lphi + E + 8;
    double *lgy = lgx + E + 8, *lgz = lgy + E + 8, *gathered = lgz + E + 8; /* then 16 × (E + 8) */
    for (int k = 0; k < K; k++) {
        int solid = m->exact_block[5 * (e0 + k) + 3], kind = m->solid_kind[solid];
        consecutive = consecutive && solid == s0 + k;
        int own = !LANES || (kind != BOX && kind != CYLINDER) || m->solid_joint[solid] != 0;
        alone += own;
        kinds |= own ? 0 : (kind == BOX ? 1 : 2);
    }
    int lanes4 = (K + 3) & ~3; /* whole registers: the lanes past K compute what nobody reads */
    for (int k = 0; k < lanes4; k++) {
        lx[k] = C[0];
        ly[k] = C[1];
        lz[k] = C[2];
    }
    const double *table = w->tab + s0;
    long ld = NS;
    if (!consecutive && alone < K) { /* the run's rows of the table, gathered */
        ld = E + 8;
        for (int k = 0; k < K; k++)
            for (int comp = 0; comp < 16; comp++)
                gathered[comp * ld + k] = w->tab[comp * NS + m->exact_block[5 * (e0 + k) + 3]];
        table = gathered;
    }
    if (alone < K)
        lanes(kinds, lanes4, table, ld, lx, ly, lz, lphi, lgx, lgy, lgz);
    for (int k = 0; k < K; k++) {
        int solid = m->exact_block[5 * (e0 + k) + 3], kind = m->solid_kind[solid];
        double g[3] = {lgx[k], lgy[k], lgz[k]}, phi = lphi[k];
        if (!LANES || (kind != BOX && kind != CYLINDER) || m->solid_joint[solid] != 0) {
            const double *T = solid_frame(m, w, solid);
            double rel[3] = {C[0] - T[9], C[1] - T[10], C[2] - T[11]}, x[3], gl[3];
            mat_t_vec(T, rel, x);
            phi = point_distance(m, solid, x, gl);
            mat_vec(T, gl, g);
        }
        if (phi - radius >= far + BOUND_SLACK) {
            Best none = {far, -1, {0.0, 0.0, 0.0}};
            finish(m, w, c, r0 + k, e0 + k, rows, &none, 0);
            jx[k] = jy[k] = jz[k] = nx[k] = ny[k] = nz[k] = 0.0; /* its row: 0 */
            continue;
        }
        double base = phi - g[0] * C[0] - g[1] * C[1] - g[2] * C[2];
        a[live] = (float)base;
        gx[live] = (float)g[0];
        gy[live] = (float)g[1];
        gz[live] = (float)g[2];
        margin[live] = plane_margin(base, g, cmax, radius);
        which[live++] = (double)k;
    }
    int padded = (live + 3) & ~3;
    for (int l = live; l < padded; l++) { /* the padding to a multiple of 4 */
        a[l] = INFINITY;
        gx[l] = gy[l] = gz[l] = 0.0f;
    }
    plane_bounds(na, padded, sp, a, gx, gy, gz, bound, least, arg);
    /* each live object's sphere of least bound: its row, in lanes as above (the points: the
       spheres' centres; C where there is none) */
    for (int l = 0; l < live; l++) {
        int k = (int)which[l], first = (int)arg[l];
        lx[k] = cx[first];
        ly[k] = cy[first];
        lz[k] = cz[first];
    }
    if (alone < K)
        lanes(kinds, lanes4, table, ld, lx, ly, lz, lphi, lgx, lgy, lgz);
    for (int l = 0; l < live; l++) {
        int k = (int)which[l], e = e0 + k, first = (int)arg[l], solid = m->exact_block[5 * e + 3];
        Best *b = best + l;
        b->least = far;
        b->arg = -1;
        b->g[0] = b->g[1] = b->g[2] = 0.0;
        if ((double)least[l] - margin[l] < far + BOUND_SLACK) {
            int kind = m->solid_kind[solid];
            double g[3] = {lgx[k], lgy[k], lgz[k]}, dist;
            if (!LANES || (kind != BOX && kind != CYLINDER) || m->solid_joint[solid] != 0)
                dist = world_row(m, w, a0 + first, solid, g);
            else
                dist = lphi[k] - rad[first]; /* world_row's d: φ − r_s */
            consider(b, dist, m->exact_proxy[e] + first, g);
        }
        thr[l] = up32(b->least + BOUND_SLACK + margin[l]); /* the threshold: the least so far, or far */
    }
    for (int l = live; l < padded; l++)
        thr[l] = -INFINITY;
    bound_hits(na, padded, bound, thr, hit);
    for (int l = 0; l < live; l++) {
        int k = (int)which[l], e = e0 + k, first = (int)arg[l], solid = m->exact_block[5 * e + 3];
        Best *b = best + l;
        if (hit[l] > 1) { /* besides the first, a sphere whose bound is ≤ d* */
            const float *column = bound + l;
            double low = margin[l];
            for (int i = 0; i < na; i++)
                if (i != first && (double)column[(long)i * padded] - low <= b->least + BOUND_SLACK) {
                    double h[3], d = world_row(m, w, a0 + i, solid, h);
                    consider(b, d, m->exact_proxy[e] + i, h);
                }
        }
        finish(m, w, c, r0 + k, e, rows, b, 0);
        int at = b->arg >= 0 ? m->pair_a[b->arg] : 0; /* the minimizer's centre and normal (none: 0) */
        jx[k] = b->arg >= 0 ? w->c[at] : 0.0;
        jy[k] = b->arg >= 0 ? w->c[S + at] : 0.0;
        jz[k] = b->arg >= 0 ? w->c[2 * S + at] : 0.0;
        nx[k] = b->g[0];
        ny[k] = b->g[1];
        nz[k] = b->g[2];
    }
    if (c->J) { /* the K rows: the columns the body's joints move, 0 beyond */
        jacobian_rows(w, K, jx, jy, jz, nx, ny, nz, 0, m->sphere_joint[a0], 1.0, c->J + r0, rows);
        for (int j = m->sphere_joint[a0]; j < m->n; j++)
            memset(c->J + (long)j * rows + r0, 0, (size_t)K * sizeof(double));
    }
}

/* The length of the run of rows from r (exact pair e) that world_run evaluates together: the
   following rows are the following exact pairs, world pairs of the same body against objects
   of one solid each (0 when row r itself is not such a pair). */
static int run_length(const Model *m, const Call *c, int r, int e, int rows)
{
    const int *B = m->exact_block + 5 * e;
    if (B[0] || B[4] - B[3] != 1)
        return 0;
    int K = 1;
    while (r + K < rows && e + K < m->n_exact && (c->idx ? c->idx[r + K] : r + K) == e + K) {
        const int *N = m->exact_block + 5 * (e + K);
        if (N[0] || N[1] != B[1] || N[2] != B[2] || N[4] - N[3] != 1)
            break;
        K++;
    }
    return K;
}

/* Per exact pair: the clipped proxy minimum and its minimizer's Jacobian row, for the exact
   pairs of the call's rows. d[r] = min(far, the least proxy distance of pair e = idx[r]) (every
   proxy pair that could attain it is evaluated: the bounds of world_minimum, world_run and
   self_minimum), arg[r] = the first proxy pair attaining it where that is below far (−1
   otherwise), and, when J, row r of J = that proxy pair's Jacobian row (0 where arg is −1).
   Away from the last call's q, the world pairs of one body come side by side (world_run); near
   it, each starts from its last minimizer (world_minimum). Returns 0, or −1 when q is not
   finite or beyond MAX_MAGNITUDE. */
int cd_signed_distances(const Model *m, const Call *c)
{
    if (bad_q(m->n, c->q))
        return -1;
    Work w = layout(m, c->buf);
    int rows = c->idx ? c->count : m->n_exact;
    kinematics(m, c->q, &w, 0, 0);
    double *last = w.warm + m->n_exact; /* the last call's q, then 1 once there was one */
    w.near = last[m->n] == 1.0;
    for (int j = 0; j < m->n; j++) {
        w.near = w.near && fabs(c->q[j] - last[j]) <= WARM_STEP;
        last[j] = c->q[j];
    }
    last[m->n] = 1.0;
    if (c->J) /* J is written entry by entry (finish, world_run): no zeroing first */
        screws(m, &w);
    if (LANES)
        solid_table(m, &w);
    int S = m->n_spheres;
    for (int i = 0; i < S; i++) { /* the spheres in single precision (self_minimum's filter) */
        w.cf[i] = (float)w.c[i];
        w.cf[S + i] = (float)w.c[S + i];
        w.cf[2 * S + i] = (float)w.c[2 * S + i];
        w.cf[3 * S + i] = (float)m->sphere_radius[i];
    }
    for (int r = 0; r < rows;) {
        int e = c->idx ? c->idx[r] : r;
        const int *B = m->exact_block + 5 * e;
        const double *ball = m->exact_ball + 8 * e;
        int ja = m->sphere_joint[B[1]], K = w.near ? 0 : run_length(m, c, r, e, rows);
        double Ca[3];
        place(w.R + 9 * ja, w.p + 3 * ja, ball, Ca);
        if (K) {
            world_run(m, &w, c, r, e, K, rows, Ca, ball[3]);
            r += K;
            continue;
        }
        Best best = {c->far, -1, {0.0, 0.0, 0.0}};
        if (B[0])
            self_minimum(m, &w, e, Ca, ball, &best);
        else
            world_minimum(m, &w, e, Ca, ball[3], &best);
        finish(m, &w, c, r, e, rows, &best, 1);
        r++;
    }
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

/* -- a separation certificate for the undecided pairs (GJK on the support functions) ---------- */

/* Place support shape u (its pose, and a hull's points) in the base frame, once per q. */
static const double *support_frame(const Model *m, Work *w, int u)
{
    double *T = w->supp + 12 * u;
    if (w->sstamp[u] == 0.0) {
        int j = m->supp_joint[u];
        const double *P = m->supp_pose + 12 * u;
        mat_mat(w->R + 9 * j, P, T);
        place(w->R + 9 * j, w->p + 3 * j, P + 9, T + 9);
        for (int i = m->supp_points[u]; i < m->supp_points[u + 1]; i++)
            place(T, T + 9, m->hull_points + 3 * i, w->spts + 3 * i);
        w->sstamp[u] = 1.0;
    }
    return T;
}

/* The point of support shape u farthest along v (base frame): h_u(v) = max_{x ∈ u} v·x, exact. */
static void support_point(const Model *m, Work *w, int u, const double *v, double *out)
{
    const double *T = support_frame(m, w, u), *h = m->supp_dims + 3 * u;
    int kind = m->supp_kind[u];
    if (kind == HULL) {
        double best = -INFINITY;
        for (int i = m->supp_points[u]; i < m->supp_points[u + 1]; i++) {
            const double *x = w->spts + 3 * i;
            double d = v[0] * x[0] + v[1] * x[1] + v[2] * x[2];
            if (d > best) {
                best = d;
                memcpy(out, x, 3 * sizeof(double));
            }
        }
        return;
    }
    double l[3], s[3] = {0.0, 0.0, 0.0};
    mat_t_vec(T, v, l); /* the direction in the shape's frame */
    double n = sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]), nxy = sqrt(l[0] * l[0] + l[1] * l[1]);
    double sz = l[2] < 0.0 ? -1.0 : 1.0;
    if (kind == BOX) {
        for (int a = 0; a < 3; a++)
            s[a] = l[a] < 0.0 ? -h[a] : h[a];
    } else if (kind == SPHERE) {
        for (int a = 0; a < 3 && n > 0.0; a++)
            s[a] = h[0] * l[a] / n;
    } else if (kind == CYLINDER) {
        if (nxy > 0.0) {
            s[0] = h[0] * l[0] / nxy;
            s[1] = h[0] * l[1] / nxy;
        }
        s[2] = sz * h[1];
    } else { /* CAPSULE */
        for (int a = 0; a < 3 && n > 0.0; a++)
            s[a] = h[0] * l[a] / n;
        s[2] += sz * h[1];
    }
    place(T, T + 9, s, out);
}

/* The support of a side (a union of shapes u0 … u1 − 1) along v. */
static void side_support(const Model *m, Work *w, int u0, int u1, const double *v, double *out)
{
    double best = -INFINITY, x[3];
    for (int u = u0; u < u1; u++) {
        support_point(m, w, u, v, x);
        double d = v[0] * x[0] + v[1] * x[1] + v[2] * x[2];
        if (d > best) {
            best = d;
            memcpy(out, x, 3 * sizeof(double));
        }
    }
}

/* The point of the simplex W (k ≤ 4 points) nearest the origin; W is reduced to the points that
   carry it. Returns 1 when the origin is inside a tetrahedron W (v = 0). */
static int nearest_simplex(double W[4][3], int *k, double *v)
{
    static const double origin[3] = {0.0, 0.0, 0.0};
    double best = INFINITY, cp[3], keep[4][3];
    int kept = 0;
    if (*k == 1) {
        memcpy(v, W[0], 3 * sizeof(double));
        return 0;
    }
    if (*k == 2) {
        double d[3] = {W[1][0] - W[0][0], W[1][1] - W[0][1], W[1][2] - W[0][2]};
        double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        double t = dd > 0.0 ? -(W[0][0] * d[0] + W[0][1] * d[1] + W[0][2] * d[2]) / dd : 0.0;
        if (t <= 0.0) {
            *k = 1;
        } else if (t >= 1.0) {
            memcpy(W[0], W[1], 3 * sizeof(double));
            *k = 1;
        }
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
        for (int a = 0; a < 3; a++)
            v[a] = W[0][a] + t * (*k == 2 ? d[a] : 0.0);
        return 0;
    }
    /* a triangle, or the faces of a tetrahedron: the nearest face; which points carry its
       nearest point is read back from the distances to the face's points and edges */
    static const int faces[4][3] = {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};
    int nf = *k == 3 ? 1 : 4;
    if (*k == 4) { /* inside the tetrahedron: every face separates the origin from the fourth point */
        int inside = 1;
        for (int f = 0; f < 4 && inside; f++) {
            const double *a = W[faces[f][0]], *b = W[faces[f][1]], *c = W[faces[f][2]], *o = W[6 - faces[f][0] - faces[f][1] - faces[f][2]];
            double n[3] = {(b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1]),
                           (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]),
                           (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])};
            double so = n[0] * (o[0] - a[0]) + n[1] * (o[1] - a[1]) + n[2] * (o[2] - a[2]);
            double sp = -(n[0] * a[0] + n[1] * a[1] + n[2] * a[2]);
            inside = so * sp > 0.0;
        }
        if (inside) {
            v[0] = v[1] = v[2] = 0.0;
            return 1;
        }
    }
    for (int f = 0; f < nf; f++) {
        double tri[9];
        for (int i = 0; i < 3; i++)
            memcpy(tri + 3 * i, W[faces[f][i]], 3 * sizeof(double));
        closest_on_triangle(origin, tri, cp);
        double d = cp[0] * cp[0] + cp[1] * cp[1] + cp[2] * cp[2];
        if (d < best) {
            best = d;
            memcpy(v, cp, 3 * sizeof(double));
            /* the triangle's points that carry cp: those whose removal moves it */
            kept = 0;
            for (int i = 0; i < 3; i++) {
                const double *p = W[faces[f][i]], *q1 = W[faces[f][(i + 1) % 3]], *q2 = W[faces[f][(i + 2) % 3]];
                double e[3] = {q2[0] - q1[0], q2[1] - q1[1], q2[2] - q1[2]}, ee = e[0] * e[0] + e[1] * e[1] + e[2] * e[2];
                double t = ee > 0.0 ? ((cp[0] - q1[0]) * e[0] + (cp[1] - q1[1]) * e[1] + (cp[2] - q1[2]) * e[2]) / ee : 0.0;
                t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
                double r[3] = {q1[0] + t * e[0] - cp[0], q1[1] + t * e[1] - cp[1], q1[2] + t * e[2] - cp[2]};
                double off = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                if (off > 1e-24 * (1.0 + d) || ee == 0.0)
                    memcpy(keep[kept++], p, 3 * sizeof(double));
            }
        }
    }
    if (kept == 0) { /* degenerate: keep the whole nearest face */
        kept = 3;
        for (int i = 0; i < 3; i++)
            memcpy(keep[i], W[faces[0][i]], 3 * sizeof(double));
    }
    for (int i = 0; i < kept; i++)
        memcpy(W[i], keep[i], 3 * sizeof(double));
    *k = kept;
    return 0;
}

#define GJK_ITERATIONS 40
#define SEPARATION_TOL 1e-9 /* [m] slack on the certificate (rounding of the dot products) */

/* GJK on the convex hulls of exact pair e's two sides (A, B). With bound NULL: 0 separated by
   ≥ margin (proven: some v has v·w ≥ (margin + tol)·‖v‖, w the point of A − B farthest along
   −v, the support functions evaluated exactly), 1 in contact (proven only when each side is one
   exact convex solid: a point of A − B nearer the origin than margin − PROOF_TOL), 2 neither.
   With bound: run to convergence and store the best lower bound max v·w/‖v‖ − tol on the
   distance between the hulls (valid whatever the iterations did), returning 2. */
static int gjk(const Model *m, Work *w, int e, double margin, double *bound)
{
    const int *E = m->exact_support + 5 * e;
    double a[3], b[3], v[3], W[4][3], minus[3], best = -INFINITY;
    int k = 0, verdict = 2;
    /* start from the difference of two support points along an axis */
    double axis[3] = {1.0, 0.0, 0.0};
    side_support(m, w, E[0], E[1], axis, a);
    minus[0] = -1.0;
    minus[1] = minus[2] = 0.0;
    side_support(m, w, E[2], E[3], minus, b);
    for (int i = 0; i < 3; i++)
        v[i] = a[i] - b[i];
    for (int it = 0; it < GJK_ITERATIONS; it++) {
        double vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        if (vv == 0.0) {
            verdict = E[4] ? 1 : 2;
            break;
        }
        double nv = sqrt(vv);
        if (!bound && E[4] && nv < margin - PROOF_TOL)
            return 1; /* v ∈ A − B (convex sides): dist(A, B) ≤ ‖v‖ */
        for (int i = 0; i < 3; i++)
            minus[i] = -v[i];
        side_support(m, w, E[0], E[1], minus, a); /* the point of A − B farthest along −v */
        side_support(m, w, E[2], E[3], v, b);
        double wpt[3] = {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
        double vw = v[0] * wpt[0] + v[1] * wpt[1] + v[2] * wpt[2];
        best = vw / nv > best ? vw / nv : best; /* every d of A − B has v·d ≥ v·w */
        if (!bound && vw / nv >= margin + SEPARATION_TOL)
            return 0;
        if (vv - vw <= 1e-12 * vv)
            break; /* converged */
        memcpy(W[k++], wpt, 3 * sizeof(double));
        if (nearest_simplex(W, &k, v)) {
            verdict = E[4] ? 1 : 2;
            break;
        }
    }
    if (bound)
        *bound = best - SEPARATION_TOL;
    return bound ? 2 : verdict;
}

static double proxy_minimum(const Model *m, const Work *w, int e)
{
    double least = INFINITY;
    for (int i = m->exact_proxy[e]; i < m->exact_proxy[e + 1]; i++)
        least = w->d[i] < least ? w->d[i] : least;
    return least;
}

/* The proven lower bound of exact pair e from the proxy (w->d filled): its proxy minimum, or
   less where a point of one side lies inside the other side's solid (the spheres may hold the
   surfaces only). */
static double pair_bound(const Model *m, Work *w, int e)
{
    double low = proxy_minimum(m, w, e), inner = witness_minimum(m, w, e, 1, 0.0, -INFINITY);
    return inner < 0.0 && inner < low ? inner : low;
}

static void block(const Model *m, Work *w, int e, double *d, double *J)
{
    if (m->exact_block[5 * e])
        self_block(m, w, e, d, J, m->n_pairs);
    else
        world_block(m, w, e, d, J, m->n_pairs);
}

/* Whether the ball holding side a's spheres is ≥ margin from every solid of the object (world)
   or from the ball of side b's spheres (self): then so is every proxy pair of the block. */
static int balls_clear(const Model *m, const Work *w, int e, double margin)
{
    const int *B = m->exact_block + 5 * e;
    const double *ball = m->exact_ball + 8 * e;
    int ja = m->sphere_joint[B[1]];
    double ca[3];
    place(w->R + 9 * ja, w->p + 3 * ja, ball, ca);
    if (B[0]) {
        int jb = m->sphere_joint[B[3]];
        double cb[3];
        place(w->R + 9 * jb, w->p + 3 * jb, ball + 4, cb);
        double v[3] = {ca[0] - cb[0], ca[1] - cb[1], ca[2] - cb[2]};
        return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) - ball[3] - ball[7] >= margin;
    }
    for (int k = B[3]; k < B[4]; k++) {
        const double *T = solid_frame(m, w, k);
        double rel[3] = {ca[0] - T[9], ca[1] - T[10], ca[2] - T[11]}, x[3];
        mat_t_vec(T, rel, x);
        if (point_distance(m, k, x, NULL) - ball[3] < margin)
            return 0;
    }
    return 1;
}

/* Exact pair by exact pair (a proof of contact ends it early): the balls of the block's two
   sides, else the block's distances and its proxy minimum; its witness tests. */
static int screen(const Model *m, Work *w, double margin, int *cand, double *low, int *n_cand)
{
    int found = 0;
    for (int e = 0; e < m->n_exact; e++) {
        double least = INFINITY;
        if (!balls_clear(m, w, e, margin)) {
            block(m, w, e, w->d, NULL);
            least = proxy_minimum(m, w, e);
        }
        int cleared = least >= margin;
        double wit = witness_minimum(m, w, e, cleared, margin, margin - PROOF_TOL);
        if (wit < margin - PROOF_TOL)
            return 1;
        if (cleared && wit >= margin)
            continue;
        int sep = gjk(m, w, e, margin, NULL);
        if (sep == 1)
            return 1;
        if (sep == 0)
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

/* The proven lower bound of each exact pair (E): the proxy's (pair_bound); where that is below
   threshold, the larger of it and the GJK bound on the distance between the sides' convex hulls
   (the distance itself, to GJK's tolerance, for two convex solids). 0, or −1 (bad q). */
int cd_pair_minima(const Model *m, const double *q, double threshold, double *out, double *buf)
{
    if (bad_q(m->n, q))
        return -1;
    Work w = layout(m, buf);
    kinematics(m, q, &w, 0, 1);
    all_pairs(m, &w, w.d, NULL);
    for (int e = 0; e < m->n_exact; e++) {
        double low = pair_bound(m, &w, e), hull;
        if (low < threshold) {
            gjk(m, &w, e, 0.0, &hull);
            low = hull > low ? hull : low;
        }
        out[e] = low;
    }
    return 0;
}

/* The collision screen at q: 0 every exact pair is cleared by the proxy (free), 1 a witness
   point proves a contact, 2 undecided: the exact pairs neither screen decides are
   cand[0 … *n_cand − 1] with the least of their proxy and witness minima low[] (E each).
   −1: bad q. */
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

/* -- which build runs: the loader's choice between this file's two builds --------------------- */

/* 1 when this CPU and its operating system run AVX2 code (x86-64 only; 0 elsewhere): the loader
   (distance.py, library) then takes the build with -mavx2 -ffp-contract=off, whose results are
   bit for bit this build's (the same IEEE operations in the same order: wider encodings, no
   fused multiply-add). */
int cd_cpu_avx2(void)
{
#if defined(__x86_64__) && defined(__GNUC__)
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") ? 1 : 0;
#else
    return 0;
#endif
}

/* 1 when this library was compiled for AVX2 (the build the loader takes on such CPUs), else 0. */
int cd_built_avx2(void)
{
#ifdef __AVX2__
    return 1;
#else
    return 0;
#endif
}
