/*
 * The compiled cd_signed_distances alone, for paired timings and instruction counts
 * (benchmarks/collision_driver.py writes the model and the configurations, compiles this file
 * against a copy of planner/collision/distance.c and runs it).
 *
 *     collision_driver MODEL.bin time|run [rand|motion] [far] [rounds]
 *
 * time: the median over the configurations of each call's CPU time (CLOCK_THREAD_CPUTIME_ID)
 * [µs], the least over the rounds, printed; run: one call per configuration, nothing printed
 * (for valgrind --tool=callgrind --toggle-collect=cd_signed_distances).
 */
#include DISTANCE_C
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static FILE *in;

static long number(void)
{
    long v;
    if (fread(&v, 8, 1, in) != 1)
        exit(3);
    return v;
}

static void *array(void)
{
    long bytes = number();
    void *p = malloc(bytes > 0 ? (size_t)bytes : 8);
    if (!p || (bytes && fread(p, 1, (size_t)bytes, in) != (size_t)bytes))
        exit(4);
    return p;
}

static int ascending(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

#define I(f) m.f = (int)number();
#define P(f) m.f = array();

int main(int argc, char **argv)
{
    Model m;
    if (argc < 3 || !(in = fopen(argv[1], "rb")))
        return 2;
    I(n) P(placement) P(axis) P(revolute) I(n_spheres) P(sphere_joint) P(sphere_center) P(sphere_radius)
    I(n_solids) P(solid_kind) P(solid_joint) P(solid_pose) P(solid_dims) P(solid_hull) P(planes) P(triangles)
    I(n_pairs) P(pair_a) P(pair_b) P(pair_self) I(n_exact) P(exact_block) P(exact_proxy) P(exact_ball)
    P(exact_test) P(test_cloud) P(test_solid) P(test_inner) I(n_clouds) P(cloud_joint) P(cloud_points)
    P(cloud_probes) P(cloud_ball) P(solid_ball) P(points) I(n_supports) P(supp_kind) P(supp_joint)
    P(supp_pose) P(supp_dims) P(supp_points) P(hull_points) P(exact_support)
    double *random = array(), *motion = array();
    long count = number(), steps = number();
    int along = argc > 3 && !strcmp(argv[3], "motion"), rounds = argc > 5 ? atoi(argv[5]) : 3;
    double *Q = along ? motion : random;
    long N = along ? steps : count;
    int E = m.n_exact;
    double *buf = calloc((size_t)cd_work_size(&m) + 16, 8), *d = malloc(8 * (size_t)E), *J = malloc(8 * (size_t)E * m.n);
    int *arg = malloc(4 * (size_t)E);
    Call c = {0, argc > 4 ? atof(argv[4]) : INFINITY, E, NULL, d, J, arg, buf};
    if (!strcmp(argv[2], "time")) {
        double *t = malloc(8 * (size_t)N), best = INFINITY;
        for (int r = 0; r < rounds; r++) {
            for (long k = 0; k < N; k++) {
                struct timespec a, b;
                c.q = Q + m.n * k;
                clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
                cd_signed_distances(&m, &c);
                clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
                t[k] = (b.tv_sec - a.tv_sec) * 1e6 + (b.tv_nsec - a.tv_nsec) * 1e-3;
            }
            qsort(t, (size_t)N, 8, ascending);
            best = t[N / 2] < best ? t[N / 2] : best;
        }
        printf("%.2f\n", best);
    } else {
        for (long k = 0; k < N; k++) {
            c.q = Q + m.n * k;
            cd_signed_distances(&m, &c);
        }
    }
    return 0;
}
