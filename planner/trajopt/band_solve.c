/* Solves with a banded Cholesky factor for planner.trajopt.band_solve (see its docstring).
 *
 * x (n, r), row-major, is overwritten by (L Lᵀ)⁻¹ x, L lower banded with kd subdiagonals in
 * LAPACK's band storage as pbtrf returns it (column-major (kd + 1, n): L[i + d, i] =
 * ab[d + i (kd + 1)]). Both passes column by column (axpy form): L y = x, then Lᵀ z = y from
 * the last row up; every element of x sees the same IEEE operations, in the same order, as
 * band_solve.band_solve_numpy's (compiled without fused multiply-add). */

#include <math.h>
#include <stdint.h>

/* The first row of x (n, r), row-major, with a nonzero (or NaN) entry; n where there is none.
 * Above it the forward pass's quotients and updates are zeros (0 / L_ii, x − L·0): left out,
 * the same values (up to the signs of zero entries) with fewer operations. */
static int first_nonzero_row(int n, int r, const double *x)
{
    long i, end = (long)n * r;
    for (i = 0; i < end; i++)
        if (x[i] != 0.0 || x[i] != x[i])
            return (int)(i / r);
    return n;
}

/* One column (r = 1): the same operations in the same order, the forward updates one vector
 * over d (the factor's column and x are contiguous there). */
static void band_solve_1(int n, int kd, const double *ab, double *restrict x)
{
    int i, d;
    for (i = first_nonzero_row(n, 1, x); i < n; i++) {
        const double *restrict col = ab + (long)i * (kd + 1);
        int len = n - 1 - i < kd ? n - 1 - i : kd;
        double xi = x[i] / col[0];
        x[i] = xi;
        for (d = 1; d <= len; d++)
            x[i + d] -= col[d] * xi;
    }
    for (i = n - 1; i >= 0; i--) {
        int len = i < kd ? i : kd;
        double xi = x[i] / ab[(long)i * (kd + 1)];
        x[i] = xi;
        for (d = 1; d <= len; d++)
            x[i - d] -= ab[d + (long)(i - d) * (kd + 1)] * xi;
    }
}

void band_solve(int n, int kd, const double *ab, int r, double *x)
{
    int i, d, c;
    if (r == 1) {
        band_solve_1(n, kd, ab, x);
        return;
    }
    /* L y = x: y_i = x_i / L_ii, then x_{i+d} -= L_{i+d,i} y_i, from the first nonzero row */
    for (i = first_nonzero_row(n, r, x); i < n; i++) {
        const double *col = ab + (long)i * (kd + 1);
        double *restrict xi = x + (long)i * r; /* rows i and i + d, d ≥ 1: apart */
        int len = n - 1 - i < kd ? n - 1 - i : kd;
        double pivot = col[0];
        for (c = 0; c < r; c++)
            xi[c] /= pivot;
        for (d = 1; d <= len; d++) {
            double l = col[d];
            double *restrict xd = xi + (long)d * r;
            for (c = 0; c < r; c++)
                xd[c] -= l * xi[c];
        }
    }
    for (i = n - 1; i >= 0; i--) { /* Lᵀ z = y: z_i = y_i / L_ii, then y_{i-d} -= L_{i,i-d} z_i */
        double *restrict xi = x + (long)i * r;
        int len = i < kd ? i : kd;
        double pivot = ab[(long)i * (kd + 1)];
        for (c = 0; c < r; c++)
            xi[c] /= pivot;
        for (d = 1; d <= len; d++) {
            double l = ab[d + (long)(i - d) * (kd + 1)];
            double *restrict xd = xi - (long)d * r;
            for (c = 0; c < r; c++)
                xd[c] -= l * xi[c];
        }
    }
}

/* The Hessian's lower band from interval blocks (planner.trajopt.hand_newton.Spline.band): out
 * (size,) zeroed, then out[destination[i]] += values[source[i] - offset] for i = first … last − 1
 * in order (numpy.bincount's sums of values[source] over destination, from +0, the same order). */
void band_scatter(int64_t size, int64_t first, int64_t last, const int64_t *source, const int64_t *destination,
                  int64_t offset, const double *values, double *out, int zero)
{
    int64_t i;
    if (zero)
        for (i = 0; i < size; i++)
            out[i] = 0.0;
    for (i = first; i < last; i++)
        out[destination[i]] += values[source[i] - offset];
}

/* The rows' Jacobian (planner.trajopt.hand_newton._Problem.stacked_jacobian): A (size,) zeroed,
 * then for each entry e = 0 … count − 1 in order A[index[e]] += J[jacobian[e]] · b[basis[e]], or
 * b[basis[e]] alone where jacobian[e] < 0 (a joint row: D = I), one product each, repeats summed
 * in order from +0 as numpy.add.at sums them. */
void rows_scatter(int64_t size, int64_t count, const int64_t *index, const int64_t *jacobian,
                  const int64_t *basis, const double *J, const double *b, double *A)
{
    int64_t e;
    for (e = 0; e < size; e++)
        A[e] = 0.0;
    for (e = 0; e < count; e++)
        A[index[e]] += jacobian[e] < 0 ? b[basis[e]] : J[jacobian[e]] * b[basis[e]];
}

/* The equilibration of planner.trajopt.hand_newton._Kkt: K (m, m) row-major; scale_i =
 * 1 / √max(max_j |K_ij|, 1e-300) (a NaN propagated, as numpy's max and maximum do), and out
 * (m, m) column-major (LAPACK's getrf reads it so) = (scale_i K_ij) scale_j: numpy's
 * scale[:, None] * K * scale, the same operations. */
void equilibrate(int64_t m, const double *K, double *scale, double *out)
{
    int64_t i, j;
    for (i = 0; i < m; i++) {
        double big = 0.0;
        for (j = 0; j < m; j++) {
            double a = fabs(K[i * m + j]);
            if (a > big || isnan(a))
                big = isnan(big) ? big : a;
        }
        if (!(big >= 1e-300) && !isnan(big))
            big = 1e-300;
        scale[i] = 1.0 / sqrt(big);
    }
    for (i = 0; i < m; i++)
        for (j = 0; j < m; j++)
            out[j * m + i] = (scale[i] * K[i * m + j]) * scale[j];
}

/* Whether getrf's factor lu (m, m) is fit to solve with, as _Kkt tests it: every entry finite
 * and min(1, min_i |u_ii|) > 1e-14 max(1, max_i |u_ii|). */
int pivots_fit(int64_t m, const double *lu)
{
    int64_t i;
    double lo = 1.0, hi = 1.0;
    for (i = 0; i < m * m; i++)
        if (!isfinite(lu[i]))
            return 0;
    for (i = 0; i < m; i++) {
        double p = fabs(lu[i * (m + 1)]);
        lo = p < lo ? p : lo;
        hi = p > hi ? p : hi;
    }
    return !(lo <= 1e-14 * hi);
}
