/* Tricubic B-spline signed distance (objects/sdf_grid.py) as CasADi external functions.
 *
 * The grasp program (SX) calls g(p) once per contact and collision sphere; CasADi takes
 * its derivatives through jac_*, jac_jac_* and jac_jac_jac_* below (the gradient appears
 * in the program's constraints, so IPOPT's exact Hessian needs third derivatives).
 * A grid lives in one of SLOTS slots, filled from Python (graspdb_sdf_set, via ctypes);
 * function sdf<k> evaluates slot k. Values match GridSDF._eval in numpy: the spline on its
 * box [o + h, o + (n - 2) h], plus sqrt(|p - q|^2 + eps^2) - eps beyond it (q: p clamped).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef long long int casadi_int;

#define SLOTS 32
#define EPS_OUT 1e-4

typedef struct {
  int n;
  double o[3], h[3];
  double *c; /* n^3, x fastest */
} grid_t;

static grid_t grids[SLOTS];

/* The program's derivatives call these functions many times at the same point (once per
   derivative direction), so each slot remembers its last CACHE points, with every order up
   to the highest computed there. Orders are computed only as far as asked (at least the
   gradient, which every constraint on g uses): IPOPT's constraint evaluations at trial points
   need orders 0-1, its Jacobians 2, only an exact Hessian 3, and order 3 costs five times
   order 1. Each coefficient sum is accumulated in the same sequence whatever the order, so
   the values do not depend on it. */
#define CACHE 256
typedef struct {
  double p[3], v, d1[3], d2[9], d3[27];
  int valid, order;
} entry_t;
static entry_t cache[SLOTS][CACHE];


int graspdb_sdf_set(int slot, int n, const double *o, const double *h, const double *c) {
  if (slot < 0 || slot >= SLOTS || n < 4) return 1;
  size_t m = (size_t)n * n * n;
  double *copy = (double *)malloc(m * sizeof(double));
  if (!copy) return 2;
  memcpy(copy, c, m * sizeof(double));
  free(grids[slot].c);
  grids[slot].c = copy;
  grids[slot].n = n;
  memcpy(grids[slot].o, o, 3 * sizeof(double));
  memcpy(grids[slot].h, h, 3 * sizeof(double));
  memset(cache[slot], 0, sizeof(cache[slot]));
  return 0;
}

int graspdb_sdf_slots(void) { return SLOTS; }

/* weights of coefficients i-1..i+2 at offset t, derivative orders 0..3 */
static void weights(double t, double w[4][4]) {
  double s = 1.0 - t, t2 = t * t, t3 = t2 * t;
  w[0][0] = s * s * s / 6.0;
  w[0][1] = (3 * t3 - 6 * t2 + 4) / 6.0;
  w[0][2] = (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0;
  w[0][3] = t3 / 6.0;
  w[1][0] = -0.5 * s * s;
  w[1][1] = 1.5 * t2 - 2 * t;
  w[1][2] = -1.5 * t2 + t + 0.5;
  w[1][3] = 0.5 * t2;
  w[2][0] = s;
  w[2][1] = 3 * t - 2;
  w[2][2] = -3 * t + 1;
  w[2][3] = t;
  w[3][0] = -1;
  w[3][1] = 3;
  w[3][2] = -3;
  w[3][3] = 1;
}

static int eval_all(int slot, const double *p, int order, double *v, double *d1, double *d2,
                    double *d3);

static unsigned hash3(const double *p) {
  unsigned long long h = 1469598103934665603ULL, x;
  for (int a = 0; a < 3; ++a) {
    memcpy(&x, &p[a], sizeof(x));
    h = (h ^ x) * 1099511628211ULL;
  }
  return (unsigned)(h ^ (h >> 29)) % CACHE;
}

/* the cached value and derivatives up to ``order`` of slot's grid at p (computed on a miss
   or when the entry stops below that order), or null */
static const entry_t *lookup(int slot, const double *p, int order) {
  if (slot < 0 || slot >= SLOTS || !grids[slot].c) return 0;
  entry_t *e = &cache[slot][hash3(p)];
  int need = order < 1 ? 1 : order;
  if (!(e->valid && e->order >= need && e->p[0] == p[0] && e->p[1] == p[1] &&
        e->p[2] == p[2])) {
    e->valid = 0; /* stays invalid if the evaluation fails */
    if (eval_all(slot, p, need, &e->v, e->d1, e->d2, e->d3)) return 0;
    memcpy(e->p, p, sizeof(e->p));
    e->order = need;
    e->valid = 1;
  }
  return e;
}

/* derivative order 0..3 of slot's grid at p into out (1, 3, 9, 27 values: the value,
   gradient, Hessian col-major, d3[a + 3b + 9c] = d^3 g / dp_a dp_b dp_c) */
static int put(int slot, const double *p, int order, double *out) {
  static const int size[4] = {1, 3, 9, 27};
  const entry_t *e = lookup(slot, p, order);
  if (!e) return 1;
  const double *src[4] = {&e->v, e->d1, e->d2, e->d3};
  if (out) memcpy(out, src[order], size[order] * sizeof(double));
  return 0;
}

/* value and derivatives of orders 1..order (1 to 3) at p; d2 only from order 2, d3 only
   from order 3 */
static int eval_all(int slot, const double *p, int order, double *v, double *d1, double *d2,
                    double *d3) {
  if (slot < 0 || slot >= SLOTS || !grids[slot].c) return 1;
  const grid_t *g = &grids[slot];
  int n = g->n, i[3], clamped[3], a, b, c;
  double q[3], e[3], t, w[3][4][4], r[3];
  for (a = 0; a < 3; ++a) {
    if (!isfinite(p[a])) return 2;
    double lo = g->o[a] + g->h[a], hi = g->o[a] + g->h[a] * (n - 2);
    q[a] = p[a] < lo ? lo : (p[a] > hi ? hi : p[a]);
    e[a] = p[a] - q[a];
    clamped[a] = e[a] != 0.0;
    double u = (q[a] - g->o[a]) / g->h[a];
    int k = (int)floor(u);
    i[a] = k < 1 ? 1 : (k > n - 3 ? n - 3 : k);
    t = u - i[a];
    weights(t, w[a]);
    r[a] = 1.0 / g->h[a];
  }
  /* every derivative combination (dx, dy, dz), dx + dy + dz <= order */
  double acc[4][4][4];
  memset(acc, 0, sizeof(acc));
  for (c = 0; c < 4; ++c)
    for (b = 0; b < 4; ++b) {
      const double *row = g->c + (size_t)(i[0] - 1) + (size_t)n * ((i[1] - 1 + b) +
                                                                    (size_t)n * (i[2] - 1 + c));
      for (a = 0; a < 4; ++a) {
        double cv = row[a];
        for (int dz = 0; dz <= order; ++dz)
          for (int dy = 0; dy + dz <= order; ++dy) {
            double wyz = w[1][dy][b] * w[2][dz][c] * cv;
            for (int dx = 0; dx + dy + dz <= order; ++dx) acc[dx][dy][dz] += w[0][dx][a] * wyz;
          }
      }
    }
  double s2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + EPS_OUT * EPS_OUT, s = sqrt(s2);
  *v = acc[0][0][0] + s - EPS_OUT;
  for (a = 0; a < 3; ++a) {
    int d[3] = {0, 0, 0};
    d[a] = 1;
    d1[a] = clamped[a] ? e[a] / s : acc[d[0]][d[1]][d[2]] * r[a];
  }
  if (order < 2) return 0;
  for (a = 0; a < 3; ++a)
    for (b = 0; b < 3; ++b) {
      double x = 0.0;
      if (clamped[a] && clamped[b]) {
        x = (a == b ? 1.0 / s : 0.0) - e[a] * e[b] / (s2 * s);
      } else if (!clamped[a] && !clamped[b]) {
        int d[3] = {0, 0, 0};
        d[a] += 1;
        d[b] += 1;
        x = acc[d[0]][d[1]][d[2]] * r[a] * r[b];
      }
      d2[a + 3 * b] = x;
    }
  if (order < 3) return 0;
  for (a = 0; a < 3; ++a)
    for (b = 0; b < 3; ++b)
      for (c = 0; c < 3; ++c) {
        double x = 0.0;
        if (clamped[a] && clamped[b] && clamped[c]) {
          double s3 = s2 * s, s5 = s3 * s2;
          x = -((a == b) * e[c] + (a == c) * e[b] + (b == c) * e[a]) / s3 +
              3 * e[a] * e[b] * e[c] / s5;
        } else if (!clamped[a] && !clamped[b] && !clamped[c]) {
          int d[3] = {0, 0, 0};
          d[a] += 1;
          d[b] += 1;
          d[c] += 1;
          x = acc[d[0]][d[1]][d[2]] * r[a] * r[b] * r[c];
        }
        d3[a + 3 * b + 9 * c] = x;
      }
  return 0;
}

/* sparsity patterns: {nrow, ncol, colind[ncol + 1], row[nnz]} */
static const casadi_int sp_p[] = {3, 1, 0, 3, 0, 1, 2};
static const casadi_int sp_1[] = {1, 1, 0, 1, 0};
static const casadi_int sp_13[] = {1, 3, 0, 1, 2, 3, 0, 0, 0};
static const casadi_int sp_33[] = {3, 3, 0, 3, 6, 9, 0, 1, 2, 0, 1, 2, 0, 1, 2};
static const casadi_int sp_93[] = {9, 3, 0, 9, 18, 27, 0, 1, 2, 3, 4, 5, 6, 7, 8,
                                   0, 1, 2, 3, 4, 5, 6, 7, 8, 0, 1, 2, 3, 4, 5, 6, 7, 8};
static const casadi_int sp_31_0[] = {3, 1, 0, 0};
static const casadi_int sp_91_0[] = {9, 1, 0, 0};
static const casadi_int sp_93_0[] = {9, 3, 0, 0, 0, 0};
static const casadi_int sp_33_0[] = {3, 3, 0, 0, 0, 0};

/* per derivative order: the inputs (nominal inputs and outputs of the order below) and
   outputs (their Jacobian blocks) CasADi expects of sdf, jac_sdf, jac_jac_sdf, jac_jac_jac_sdf */
static const casadi_int n_in[4] = {1, 2, 3, 5}, n_out[4] = {1, 1, 2, 6};
static const casadi_int *sp_in[4][5] = {
    {sp_p}, {sp_p, sp_1}, {sp_p, sp_1, sp_13}, {sp_p, sp_1, sp_13, sp_33, sp_31_0}};
static const casadi_int *sp_out[4][6] = {
    {sp_1}, {sp_13}, {sp_33, sp_31_0}, {sp_93, sp_91_0, sp_93_0, sp_33_0, sp_31_0, sp_33_0}};

#define SDF_FUNCTION(NAME, K, ORDER)                                                      \
  casadi_int NAME##_n_in(void) { return n_in[ORDER]; }                                    \
  casadi_int NAME##_n_out(void) { return n_out[ORDER]; }                                  \
  const casadi_int *NAME##_sparsity_in(casadi_int i) { return sp_in[ORDER][i]; }          \
  const casadi_int *NAME##_sparsity_out(casadi_int i) { return sp_out[ORDER][i]; }        \
  int NAME(const double **arg, double **res, casadi_int *iw, double *w, int mem) {        \
    return put(K, arg[0], ORDER, res[0]);                                                 \
  }

/* one set of four functions per slot */
#define SDF_SLOT(K)                                                                       \
  SDF_FUNCTION(sdf##K, K, 0)                                                              \
  SDF_FUNCTION(jac_sdf##K, K, 1)                                                          \
  SDF_FUNCTION(jac_jac_sdf##K, K, 2)                                                      \
  SDF_FUNCTION(jac_jac_jac_sdf##K, K, 3)

SDF_SLOT(0) SDF_SLOT(1) SDF_SLOT(2) SDF_SLOT(3) SDF_SLOT(4) SDF_SLOT(5) SDF_SLOT(6) SDF_SLOT(7)
SDF_SLOT(8) SDF_SLOT(9) SDF_SLOT(10) SDF_SLOT(11) SDF_SLOT(12) SDF_SLOT(13) SDF_SLOT(14)
SDF_SLOT(15) SDF_SLOT(16) SDF_SLOT(17) SDF_SLOT(18) SDF_SLOT(19) SDF_SLOT(20) SDF_SLOT(21)
SDF_SLOT(22) SDF_SLOT(23) SDF_SLOT(24) SDF_SLOT(25) SDF_SLOT(26) SDF_SLOT(27) SDF_SLOT(28)
SDF_SLOT(29) SDF_SLOT(30) SDF_SLOT(31)
