/*
 * The per-step loops of the collision rows of planner.control (the compiled kernel): the travel
 * broadphase and the segment bound of Damper.admit, the damper rows of Damper.rows, and the unit
 * scaling and KKT check of RowsQP. The same equations, in the same order of operations, as the
 * NumPy code of planner/control/damper.py and planner/control/qp_rows.py, which document the
 * mathematics and are the reference and the fallback; called through ctypes with buffers
 * allocated there. Matrices are row-major unless said otherwise; indices are int32.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The proxy pairs grouped by key: the pairs of key k are order[start[k]] … order[start[k+1] − 1]
   (pos[p]: the place of pair p in order), dueg their thresholds in that order (due[order[j]],
   so that a group's are contiguous), and mindue[k] ≤ due_p for each of them (the least; +inf for
   none). A pair is a candidate when its accumulated bound a_p = acc1[key_p] ≥ due_p, so a key with
   acc1[k] < mindue[k] has none. */
typedef struct {
    const int *start;         /* SN + 1 */
    const int *order;         /* P */
    const int *pos;           /* P */
    double *dueg;             /* P */
    double *mindue;           /* SN */
    unsigned long long *bits; /* (P + 63) / 64: the candidates' flags, scratch */
    unsigned char *dirty;     /* SN: scratch, zero between calls */
    int *keys;                /* SN: scratch */
} Groups;

/* mindue[k] = min over the pairs of key k of their thresholds: for the nk keys given, or, when
   keys is NULL, for all of them after dueg is gathered again from due (P pairs). */
void dk_mindue(int SN, int P, const double *due, const Groups *g, int nk, const int *keys) {
    if (!keys)
        for (int j = 0; j < P; ++j) g->dueg[j] = due[g->order[j]];
    const int count = keys ? nk : SN;
    for (int i = 0; i < count; ++i) {
        const int k = keys ? keys[i] : i;
        double least = INFINITY;
        for (int j = g->start[k]; j < g->start[k + 1]; ++j)
            if (g->dueg[j] < least) least = g->dueg[j];
        g->mindue[k] = least;
    }
}

/* D[t, k] = Σ_{j > k} R[t, j − 1] |Δθ_j| (S × (n + 1), D[t, n] = 0, summed from j = n down, as
   NumPy's cumsum of the reversed row), acc1 = acc + D, q1 = θ + Δθ; then the pairs p whose
   accumulated bound a_p = acc1[key_p] may reach d_i (a_p ≥ due_p), in increasing p: cand, their
   a_p (a1) and their displacement bounds over the step U_p = D[key_p]. Returns their count. */
int dk_scan(int S, int n, const double *R, const double *theta, const double *step, const double *acc,
            double *acc1, double *D, double *q1, int P, const int *key, const double *due, const Groups *g,
            int *cand, double *a1, double *U) {
    const int n1 = n + 1, SN = S * (n + 1), words = (P + 63) / 64;
    for (int j = 0; j < n; ++j) q1[j] = theta[j] + step[j];
    for (int t = 0; t < S; ++t) {
        const double *r = R + (size_t)t * n;
        double *row = D + (size_t)t * n1;
        double sum = 0.0;
        row[n] = 0.0;
        for (int j = n - 1; j >= 0; --j) {
            sum += r[j] * fabs(step[j]);
            row[j] = sum;
        }
    }
    for (int i = 0; i < SN; ++i) acc1[i] = acc[i] + D[i];
    memset(g->bits, 0, (size_t)words * sizeof(unsigned long long));
    for (int k = 0; k < SN; ++k) {
        const double a = acc1[k];
        if (!(a >= g->mindue[k])) continue;
        for (int j = g->start[k]; j < g->start[k + 1]; ++j) {
            if (a >= g->dueg[j]) {
                const int p = g->order[j];
                g->bits[p >> 6] |= 1ULL << (p & 63);
            }
        }
    }
    int count = 0;
    for (int w = 0; w < words; ++w) {
        unsigned long long b = g->bits[w];
        while (b) {
            const int p = w * 64 + __builtin_ctzll(b);
            cand[count] = p;
            a1[count] = acc1[key[p]];
            U[count] = D[key[p]];
            ++count;
            b &= b - 1;
        }
    }
    return count;
}

/* Take the step: due_p = a1 + d¹ − d_i for the candidates, acc ← acc1 (SN entries), and the
   groups' mindue of their keys. */
void dk_commit(int m, const int *cand, const double *d1, const double *a1, double d_i, double *due, int SN,
               double *acc, const double *acc1, const int *key, const Groups *g) {
    int nk = 0;
    for (int i = 0; i < m; ++i) {
        double v = a1[i] + d1[i];
        v -= d_i;
        due[cand[i]] = v;
        g->dueg[g->pos[cand[i]]] = v;
        const int k = key[cand[i]];
        if (!g->dirty[k]) {
            g->dirty[k] = 1;
            g->keys[nk++] = k;
        }
    }
    dk_mindue(SN, 0, due, g, nk, g->keys);
    for (int i = 0; i < nk; ++i) g->dirty[g->keys[i]] = 0;
    memcpy(acc, acc1, (size_t)SN * sizeof(double));
}

/* The bound of each candidate over the segment: ℓ⁰ = due + d_i + U − a1 (its bound at θ_t), then
   max((ℓ⁰ + d¹ − U)/2, max(ℓ⁰, d¹) − U) into seg; out[0] the least (+inf for none), out[1] the
   least d¹. When the least is above the margin the step is proven on the proxy alone and taken
   at once (dk_commit): returns 1; else 0 (the caller decides, and commits if it proves it). */
int dk_segment(int m, const int *cand, const double *d1, const double *a1, const double *U, double *due,
               double d_i, double margin, double *seg, int SN, double *acc, const double *acc1, const int *key,
               const Groups *g, double *out) {
    double least = INFINITY, nearest = INFINITY;
    for (int i = 0; i < m; ++i) {
        double lo = due[cand[i]] + d_i;
        lo += U[i];
        lo -= a1[i];
        const double mid = 0.5 * (lo + d1[i] - U[i]);
        const double end = (lo > d1[i] ? lo : d1[i]) - U[i];
        seg[i] = mid > end ? mid : end;
        if (seg[i] < least) least = seg[i];
        if (d1[i] < nearest) nearest = d1[i];
    }
    out[0] = least;
    out[1] = nearest;
    if (!(least > margin)) return 0;
    dk_commit(m, cand, d1, a1, d_i, due, SN, acc, acc1, key, g);
    return 1;
}

typedef struct {
    double d;
    int i;
} Near;

static int by_distance(const void *x, const void *y) {
    const Near *a = x, *b = y;
    if (a->d != b->d) return a->d < b->d ? -1 : 1;
    return (a->i > b->i) - (a->i < b->i);
}

/* The damper rows A Δθ ≥ b of the m pairs idx (increasing) evaluated at θ_t (d (m,), J
   column-major (m, n): J[j m + i]) whose d < d_i: b = min(0, keep · J θ̇ + gain · v*(d)/ξ),
   v*(d)/ξ = −u/(1 − u|u|³), u = (d − d_s) · inv_span; a row the box [lb, ub] implies (b ≤ J c − |J| r,
   c and r the box's centre and half-widths) is left out; of the rest, at most `per_pair` per exact
   pair (exact_of, non-decreasing in the pair), its smallest d (ties: the first). Rows written in
   the order of the pairs into A (R, n) and b (R,); pick (m,) gets the position of each row. near
   (m,) is scratch. Returns R. */
int dk_rows(int m, int n, const double *d, const double *J, const int *idx, const int *exact_of,
            const double *velocity,
            const double *lb, const double *ub, double d_i, double d_s, double inv_span, double gain,
            double keep, int per_pair, double *A, double *b, int *pick, Near *near) {
    double centre[64], half[64];
    if (n > 64) return -1;
    for (int j = 0; j < n; ++j) {
        centre[j] = 0.5 * (lb[j] + ub[j]);
        half[j] = 0.5 * (ub[j] - lb[j]);
    }
    int live = 0;
    for (int i = 0; i < m; ++i) {
        if (!(d[i] < d_i)) continue;
        const double u = (d[i] - d_s) * inv_span;
        double v = u * u;
        v *= v;
        v = copysign(v, u);
        v -= 1.0;
        v = u / v;
        v *= gain;
        double floor = 0.0, spread = 0.0, approach = 0.0;
        for (int j = 0; j < n; ++j) {
            const double a = J[(size_t)j * m + i];
            floor += a * centre[j];
            spread += fabs(a) * half[j];
            approach += a * velocity[j];
        }
        if (keep != 0.0) v += keep * approach;
        if (v > 0.0) v = 0.0;
        if (v > floor - spread) {
            pick[live] = i;
            b[live] = v; /* b of the live rows, compacted below */
            ++live;
        }
    }
    /* per exact pair (a run of equal exact[] among the live rows), keep the per_pair nearest */
    int rows = 0;
    for (int s = 0; s < live;) {
        int e = s;
        while (e < live && exact_of[idx[pick[e]]] == exact_of[idx[pick[s]]]) ++e;
        if (e - s <= per_pair) {
            for (int k = s; k < e; ++k) {
                pick[rows] = pick[k];
                b[rows] = b[k];
                ++rows;
            }
        } else {
            for (int k = s; k < e; ++k) {
                near[k - s].d = d[pick[k]];
                near[k - s].i = k;
            }
            qsort(near, (size_t)(e - s), sizeof(Near), by_distance);
            const double cut_d = near[per_pair - 1].d;
            const int cut_i = near[per_pair - 1].i;
            for (int k = s; k < e; ++k) { /* in order: those ranked below per_pair */
                const double dk = d[pick[k]];
                if (dk < cut_d || (dk == cut_d && k <= cut_i)) {
                    pick[rows] = pick[k];
                    b[rows] = b[k];
                    ++rows;
                }
            }
        }
        s = e;
    }
    for (int r = 0; r < rows; ++r)
        for (int j = 0; j < n; ++j) A[(size_t)r * n + j] = J[(size_t)j * m + pick[r]];
    return rows;
}

/* Unit rows: each row a_r of A (R, n) and b_r divided by ‖a_r‖, a row of norm ≤ 1e-12 left out,
   into U (R', n), c (R'). Returns R'. */
int dk_unit(int R, int n, const double *A, const double *b, double *U, double *c) {
    int out = 0;
    for (int r = 0; r < R; ++r) {
        const double *a = A + (size_t)r * n;
        double s = 0.0;
        for (int j = 0; j < n; ++j) s += a[j] * a[j];
        const double norm = sqrt(s);
        if (!(norm > 1e-12)) continue;
        for (int j = 0; j < n; ++j) U[(size_t)out * n + j] = a[j] / norm;
        c[out] = b[r] / norm;
        ++out;
    }
    return out;
}

/* The KKT check of qp_rows.kkt_rows for (x, λ) with λ = [λ_box (n), λ_row (R)] in DAQP's signs,
   A (R, n) with unit rows. Returns 0 when it holds, else 1 bound exceeded, 2 row violated,
   3 a multiplier of the wrong sign or on an inactive bound, 4 a row multiplier on an inactive row,
   5 stationarity; out[0] the bound excess, out[1] the row violation, out[2] the stationarity
   residual, out[3] its scale (written as far as the check got). */
int dk_kkt(int n, int R, const double *P, const double *c, const double *x, const double *lb,
           const double *ub, const double *A, const double *b, const double *lam, double btol, double rtol,
           double stol, double *out) {
    double excess = -INFINITY;
    for (int j = 0; j < n; ++j) {
        const double below = x[j] - lb[j], above = ub[j] - x[j];
        const double worst = -(below < above ? below : above);
        if (worst > excess || worst != worst) excess = worst;
    }
    out[0] = excess;
    if (!(excess <= btol)) return 1;
    double low = INFINITY, wrong_row = -INFINITY;
    for (int r = 0; r < R; ++r) {
        double s = 0.0;
        for (int j = 0; j < n; ++j) s += A[(size_t)r * n + j] * x[j];
        s -= b[r];
        if (s < low || s != s) low = s;
        if (lam[n + r] < 0.0 && s > wrong_row) wrong_row = s;
    }
    out[1] = -low;
    if (R > 0 && !(low >= -rtol)) return 2;
    double off = -INFINITY, lam_max = -INFINITY;
    for (int j = 0; j < n; ++j) {
        const double l = lam[j];
        const double o = l < 0.0 ? x[j] - lb[j] : (l > 0.0 ? ub[j] - x[j] : 0.0);
        if (o > off) off = o;
    }
    for (int r = 0; r < R; ++r)
        if (lam[n + r] > lam_max) lam_max = lam[n + r];
    if (off > btol || lam_max > 0.0) return 3;
    if (wrong_row > rtol) return 4;
    double scale = 0.0, residual = 0.0;
    for (int i = 0; i < n; ++i) {
        double g = 0.0;
        for (int j = 0; j < n; ++j) g += P[(size_t)i * n + j] * x[j];
        const double ag = fabs(g), ac = fabs(c[i]);
        if (ag > scale) scale = ag;
        if (ac > scale) scale = ac;
        g += c[i];
        g += lam[i];
        for (int r = 0; r < R; ++r) g += lam[n + r] * A[(size_t)r * n + i];
        if (fabs(g) > residual || g != g) residual = fabs(g);
    }
    out[2] = residual;
    out[3] = scale;
    if (!(residual <= stol * scale)) return 5;
    return 0;
}

/* One rollout's loops: the constants, the buffers and the current set, so that each call passes
   a pointer and the few arrays that change (a call's arguments cost ~0.25 µs each in ctypes). */
typedef struct {
    int S, n, P, SN, per_pair;
    double d_i, d_s, inv_span, gain, keep, margin;
    const double *R;
    const int *key, *exact_of;
    double *acc, *acc1, *D, *q1, *due;
    int *cand, *spare; /* the last scan's candidates; the current set's buffer (swapped at a commit) */
    double *a1, *U, *seg, *A, *b;
    int *pick;
    Near *near;
    double *out;
    const double *theta, *step, *velocity; /* copied in by the caller */
    const Groups *g;
    int count;                         /* candidates of the last scan */
    int m_cur;                         /* the current set: m_cur pairs cur_idx evaluated at θ_t */
    const int *cur_idx;
    const double *cur_d, *cur_JT;      /* JT: J transposed (n, m_cur) row-major, i.e. J column-major */
} Loops;

void dk_set_current(Loops *c, int m, const int *idx, const double *d, const double *JT) {
    c->m_cur = m;
    c->cur_idx = idx;
    c->cur_d = d;
    c->cur_JT = JT;
}

int dk_scan_loops(Loops *c) {
    c->count = dk_scan(c->S, c->n, c->R, c->theta, c->step, c->acc, c->acc1, c->D, c->q1, c->P, c->key, c->due,
                       c->g, c->cand, c->a1, c->U);
    return c->count;
}

static void taken(Loops *c, const double *d1, const double *J1T) {
    int *t = c->cand;
    c->cand = c->spare;
    c->spare = t;
    dk_set_current(c, c->count, c->spare, d1, J1T);
}

/* dk_segment on the last scan (d1, J1T of its candidates); a proven step becomes the current set. */
int dk_segment_loops(Loops *c, const double *d1, const double *J1T) {
    const int proven = dk_segment(c->count, c->cand, d1, c->a1, c->U, c->due, c->d_i, c->margin, c->seg, c->SN,
                                  c->acc, c->acc1, c->key, c->g, c->out);
    if (proven) taken(c, d1, J1T);
    return proven;
}

void dk_commit_loops(Loops *c, const double *d1, const double *J1T) {
    dk_commit(c->count, c->cand, d1, c->a1, c->d_i, c->due, c->SN, c->acc, c->acc1, c->key, c->g);
    taken(c, d1, J1T);
}

int dk_rows_loops(Loops *c, const double *lb, const double *ub) {
    return dk_rows(c->m_cur, c->n, c->cur_d, c->cur_JT, c->cur_idx, c->exact_of, c->velocity, lb, ub, c->d_i,
                   c->d_s, c->inv_span, c->gain, c->keep, c->per_pair, c->A, c->b, c->pick, c->near);
}

/* One QP's data for dk_qp_unit and dk_qp_check: P (n, n), c, lb, ub (n,) as the caller set them,
   the unit rows A (≤ capacity, n) and DAQP's bounds upper, lower (n + capacity): the box, then
   +1e30 and the rows' right-hand sides. */
typedef struct {
    int n;
    double btol, rtol, stol;
    const double *P, *c, *lb, *ub;
    double *A, *upper, *lower, *out;
} QP;

/* dk_unit of the R rows (A, b) into q->A and q->lower + n, and the box into upper, lower. */
int dk_qp_unit(QP *q, int R, const double *A, const double *b) {
    const int n = q->n;
    for (int j = 0; j < n; ++j) {
        q->lower[j] = q->lb[j];
        q->upper[j] = q->ub[j];
    }
    return dk_unit(R, n, A, b, q->A, q->lower + n);
}

/* dk_kkt of (x, λ) for the QP with the R unit rows of the last dk_qp_unit. */
int dk_qp_check(QP *q, int R, const double *x, const double *lam) {
    return dk_kkt(q->n, R, q->P, q->c, x, q->lb, q->ub, q->A, q->lower + q->n, lam, q->btol, q->rtol, q->stol,
                  q->out);
}
