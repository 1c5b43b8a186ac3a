/* Global-best PSO generation loop (Eq. 13), appended to CasADi-generated C.
 *
 * The including code defines, before this file:
 *   RHC_MODE   0: J = COST(z)                      (pso)
 *              1: z = REPAIR(z); J = COST(z)       (rhpso, yaw-rate repair)
 *              2: (J, n) = COST(z); if n > 0: z = REPAIR(z), J = COST(z)  (smc-pso)
 *              use_repair (an argument): 0 no repair, 1 repair, 2 repair with the repaired
 *              particles unranked (mode 2: J = +inf instead of COST(z), swarm.Repair).
 *   RHC_COST, RHC_REPAIR  names of generated functions of (z, p); in modes 1 and 2
 *   COST has a second output, the number of colliding steps (the collision check).
 *   RHC_LANE_COST (optional) name of the lane form of COST (rhc_toolbox.control.simd.lane_source):
 *              the objective then evaluates RHC_W particles per call with it, and COST
 *              alone is never called for the ranking (one implementation ranks them all).
 *   RHC_SMC_LANES (optional) the lane form of RHC_SMC, used for Alg. 2's candidates.
 *   RHC_SMC    (optional) name of smc.penultimate_function: enables the SMC
 *              initialisation of Alg. 2 (rhc_smc_initialise, rhc_smc_pso_run);
 *              RHC_SMC_OUT is the length of its output (the weight last).
 *   RHC_D, RHC_NP  the particle length n_z and the parameter length n_p the functions
 *              were generated for; <F>_N_IN, <F>_N_OUT, <F>_IN<i>, <F>_OUT<i> the
 *              numbers of inputs and outputs and their nonzeros for F = RHC_COST_SIZES,
 *              RHC_REPAIR_SIZES, RHC_SMC_SIZES (checked below, at compile time);
 *   RHC_BAD_*  the size-mismatch statuses of rhc_toolbox.control.cbuffers.
 *   RHC_STATS, RHC_DEPTH_BINS, RHC_STEP_BINS, RHC_DEPTH_EDGES  the layout of the repair statistics that
 *              follow a solve's convergence history (rhc_toolbox.solvers.base.RepairStats):
 *              a solve's diagnostics buffer holds L + 1 best costs, then RHC_STATS values.
 * Every entry point compares the sizes it is given (n, d, n_p, the random buffers'
 * lengths, ...) with the compiled ones and returns a negative RHC_BAD_* status on a
 * mismatch before it touches a buffer; the Python side has checked every array's dtype,
 * contiguity and exact shape (rhc_toolbox.control.cbuffers) and turns the status into a
 * ValueError.
 * Semantics match rhc_toolbox.solvers.swarm.run_swarm and smc.SMCInitialiser operation
 * for operation, so with the same random numbers both give the same swarm (compile with
 * -ffp-contract=off).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifdef RHC_W
#define RHC_W_OR_1 RHC_W
#else
#define RHC_W_OR_1 1
#endif
#define RHC_CAT2(a, b) a##b
#define RHC_CAT(a, b) RHC_CAT2(a, b)

/* The compile-time sizes the loops below rely on. */
_Static_assert(sizeof(casadi_real) == sizeof(double), "casadi_real must be double (float64)");
_Static_assert(RHC_COST_SIZES_N_IN == 2 && RHC_COST_SIZES_IN0 == RHC_D &&
                   RHC_COST_SIZES_IN1 == RHC_NP,
               "COST is a function of (z (RHC_D), p (RHC_NP))");
_Static_assert(RHC_COST_SIZES_OUT0 == 1, "COST writes one cost per particle (J + i)");
#if RHC_MODE > 0
_Static_assert(RHC_COST_SIZES_N_OUT == 2 && RHC_COST_SIZES_OUT1 == 1,
               "in modes 1 and 2 COST's second output is one count per particle");
_Static_assert(RHC_REPAIR_SIZES_IN0 == RHC_D && RHC_REPAIR_SIZES_IN1 == RHC_NP &&
                   RHC_REPAIR_SIZES_OUT0 == RHC_D,
               "REPAIR maps a particle (RHC_D) to a particle: its output goes to tmp (d)");
#endif
#if RHC_MODE == 2
_Static_assert(RHC_REPAIR_SIZES_N_OUT == 4 && RHC_REPAIR_SIZES_OUT1 == 1 &&
                   RHC_REPAIR_SIZES_OUT2 == 1 && RHC_REPAIR_SIZES_OUT3 == 1,
               "in mode 2 REPAIR's outputs 1..3 are one flag, the intrusion depth and the "
               "first close step");
#endif
_Static_assert(RHC_STATS == 2 + 2 * RHC_DEPTH_BINS + 2 * RHC_STEP_BINS + 3,
               "the repair statistics' layout (see rhc_tally)");
#ifdef RHC_SMC
_Static_assert(RHC_D % 2 == 0 && RHC_D >= 2, "z = [u; omega]: d = 2M");
_Static_assert(RHC_SMC_SIZES_IN0 == RHC_D && RHC_SMC_SIZES_IN1 == RHC_NP &&
                   RHC_SMC_SIZES_OUT0 == RHC_SMC_OUT,
               "RHC_SMC is a function of (z, p) with RHC_SMC_OUT outputs per candidate");
_Static_assert(RHC_SMC_OUT >= 5,
               "Alg. 2 reads out[3], out[4] (the Eq. 19 last input) and the weight last");
#endif
#ifdef RHC_W
_Static_assert(RHC_W >= 1 && sizeof(rhc_vd) == (size_t)RHC_W * sizeof(double),
               "the lane type holds RHC_W doubles");
#endif

typedef struct {
  uint64_t s[4];
  double spare; /* second normal of the last polar pair */
  int has_spare;
} rhc_rng;

static uint64_t rhc_splitmix(uint64_t* x) {
  uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

static uint64_t rhc_rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t rhc_next(rhc_rng* r) { /* xoshiro256**: the next 64 random bits */
  uint64_t* s = r->s;
  uint64_t out = rhc_rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
  s[2] ^= s[0]; s[3] ^= s[1]; s[1] ^= s[2]; s[0] ^= s[3]; s[2] ^= t; s[3] = rhc_rotl(s[3], 45);
  return out;
}

static double rhc_uniform(rhc_rng* r) { /* 53-bit uniform in [0, 1) */
  return (double)(rhc_next(r) >> 11) * 0x1.0p-53;
}

static void rhc_seed(rhc_rng* r, unsigned long long seed) {
  uint64_t sm = (uint64_t)seed;
  int i;
  for (i = 0; i < 4; ++i) r->s[i] = rhc_splitmix(&sm);
  r->spare = 0.0;
  r->has_spare = 0;
}

static double rhc_normal(rhc_rng* r) { /* standard normal, Marsaglia's polar method */
  double a, b, q, f;
  if (r->has_spare) {
    r->has_spare = 0;
    return r->spare;
  }
  do {
    a = 2.0 * rhc_uniform(r) - 1.0;
    b = 2.0 * rhc_uniform(r) - 1.0;
    q = a * a + b * b;
  } while (q >= 1.0 || q == 0.0);
  f = sqrt(-2.0 * log(q) / q);
  r->spare = b * f;
  r->has_spare = 1;
  return a * f;
}

static double rhc_now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

typedef struct {
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  double* lane; /* RHC_LANE_COST: RHC_W rows of RHC_D, then 2 RHC_W outputs */
  int* rows;    /* RHC_LANE_COST: indices of the rows gathered into `lane` */
} rhc_work;

static int rhc_work_alloc(rhc_work* wk) {
  casadi_int a = 0, r = 0, i = 0, w = 0, a1, r1, i1, w1;
  RHC_CAT(RHC_COST, _work)(&a1, &r1, &i1, &w1);
  a = a1; r = r1; i = i1; w = w1;
#if RHC_MODE > 0
  RHC_CAT(RHC_REPAIR, _work)(&a1, &r1, &i1, &w1);
  if (a1 > a) a = a1; if (r1 > r) r = r1; if (i1 > i) i = i1; if (w1 > w) w = w1;
#endif
#ifdef RHC_SMC
  RHC_CAT(RHC_SMC, _work)(&a1, &r1, &i1, &w1);
  if (a1 > a) a = a1; if (r1 > r) r = r1; if (i1 > i) i = i1; if (w1 > w) w = w1;
#endif
  wk->arg = malloc(sizeof(casadi_real*) * (size_t)(a + 1));
  wk->res = malloc(sizeof(casadi_real*) * (size_t)(r + 1));
  wk->iw = malloc(sizeof(casadi_int) * (size_t)(i + 1));
  wk->w = malloc(sizeof(casadi_real) * (size_t)(w + 1));
#ifdef RHC_LANE_COST
  wk->lane = malloc(sizeof(double) * (size_t)RHC_W * (size_t)(RHC_D + 2));
  wk->rows = malloc(sizeof(int) * (size_t)RHC_W);
#else
  wk->lane = NULL;
  wk->rows = NULL;
#endif
  return wk->arg && wk->res && wk->iw && wk->w
#ifdef RHC_LANE_COST
         && wk->lane && wk->rows
#endif
         ? 0 : 1;
}

static void rhc_work_free(rhc_work* wk) {
  free(wk->arg); free(wk->res); free(wk->iw); free(wk->w); free(wk->lane); free(wk->rows);
}

/* Repair statistics of one solve (written only with a diagnostics buffer; nothing else
 * reads them). `out` (RHC_STATS values, zeroed here and accumulated over the solve's
 * evaluations): [0] repairs attempted (a particle with a close step sent to Alg. 3),
 * [1] applied (no close step left after it), then attempted and applied by the intrusion
 * depth before the repair (RHC_DEPTH_BINS each, edges rhc_depth_edges), then attempted and
 * applied by the first close step m (RHC_STEP_BINS each: m = 1, 2, ..., the last bin
 * m >= RHC_STEP_BINS), then [RHC_STATS - 3] 1 if the returned best came out of a repair,
 * and the change of its first inputs u^0, omega^0 by that repair (NaN if not repaired).
 * Per particle: whether its latest evaluation repaired it and the change of its first
 * inputs (mark, du, dw), and the same for the position held as its personal best. */
static const double rhc_depth_edges[RHC_DEPTH_BINS - 1] = {RHC_DEPTH_EDGES};
typedef struct {
  double* out;
  int *mark, *ymark, *dbin, *sbin;
  double *du, *dw, *ydu, *ydw;
} rhc_tally;

static int rhc_tally_alloc(rhc_tally* t, double* out, int n) {
  memset(t, 0, sizeof(*t));
  if (!out) return 0;
  t->out = out;
  memset(out, 0, sizeof(double) * RHC_STATS);
  t->mark = calloc((size_t)n, sizeof(int)); t->ymark = calloc((size_t)n, sizeof(int));
  t->dbin = calloc((size_t)n, sizeof(int)); t->sbin = calloc((size_t)n, sizeof(int));
  t->du = calloc((size_t)n, sizeof(double)); t->dw = calloc((size_t)n, sizeof(double));
  t->ydu = calloc((size_t)n, sizeof(double)); t->ydw = calloc((size_t)n, sizeof(double));
  return t->mark && t->ymark && t->dbin && t->sbin && t->du && t->dw && t->ydu && t->ydw
             ? 0 : 1;
}

static void rhc_tally_free(rhc_tally* t) {
  free(t->mark); free(t->ymark); free(t->dbin); free(t->sbin);
  free(t->du); free(t->dw); free(t->ydu); free(t->ydw);
}

static int rhc_depth_bin(double depth) {
  int b = 0;
  while (b < RHC_DEPTH_BINS - 1 && depth >= rhc_depth_edges[b]) ++b;
  return b;
}

/* Particle i's personal best moved to its latest evaluation. */
static void rhc_tally_keep(rhc_tally* t, int i) {
  if (!t->out) return;
  t->ymark[i] = t->mark[i]; t->ydu[i] = t->du[i]; t->ydw[i] = t->dw[i];
}

/* The returned best is particle g's personal best. */
static void rhc_tally_best(rhc_tally* t, int g) {
  if (!t->out) return;
  t->out[RHC_STATS - 3] = t->ymark[g];
  t->out[RHC_STATS - 2] = t->ymark[g] ? t->ydu[g] : NAN;
  t->out[RHC_STATS - 1] = t->ymark[g] ? t->ydw[g] : NAN;
}

#ifdef RHC_LANE_COST
/* COST of the `m` (1..RHC_W) rows of X (row length d == RHC_D) listed in wk->rows,
 * through the lane code: the rows are gathered into wk->lane (RHC_W rows of the compiled
 * RHC_D; unused lanes repeat the first row) and the outputs scattered back to J and
 * count. */
static void rhc_lane_gather(rhc_work* wk, int m, int d, const double* X, const double* p,
                            double* J, double* count) {
  double *Z = wk->lane, *outJ = Z + (size_t)RHC_W * RHC_D, *outN = outJ + RHC_W;
  int l;
  for (l = 0; l < RHC_W; ++l)
    memcpy(Z + (size_t)l * RHC_D, X + (size_t)wk->rows[l < m ? l : 0] * d,
           sizeof(double) * (size_t)RHC_D);
#if RHC_MODE > 0
  RHC_LANE_COST(Z, RHC_D, p, outJ, outN);
#else
  RHC_LANE_COST(Z, RHC_D, p, outJ);
  (void)outN;
#endif
  for (l = 0; l < m; ++l) {
    J[wk->rows[l]] = outJ[l];
#if RHC_MODE > 0
    count[wk->rows[l]] = outN[l];
#endif
  }
  (void)count;
}

/* COST of particles `first`..n-1 whose count is positive (all of them when `only_colliding`
 * is 0), RHC_W at a time: full blocks straight from X, the rest gathered. */
static void rhc_lane_eval(rhc_work* wk, int first, int n, int d, const double* X,
                          const double* p, double* J, double* count, int only_colliding) {
  int i = first, m = 0;
  if (!only_colliding) {
    for (; i + RHC_W <= n; i += RHC_W) {
#if RHC_MODE > 0
      RHC_LANE_COST(X + (size_t)i * d, d, p, J + i, count + i);
#else
      RHC_LANE_COST(X + (size_t)i * d, d, p, J + i);
#endif
    }
  }
  for (; i < n; ++i) {
    if (only_colliding && !(count[i] > 0)) continue;
    wk->rows[m++] = i;
    if (m == RHC_W) {
      rhc_lane_gather(wk, m, d, X, p, J, count);
      m = 0;
    }
  }
  if (m > 0) rhc_lane_gather(wk, m, d, X, p, J, count);
}
#endif

/* Objective of all n particles; z rows may be repaired in place.
 * seconds[0]: evaluation with the fused collision check (mode 2), seconds[1]: repair;
 * tally: the repair statistics (rhc_tally; its out NULL: none kept). */
static int rhc_objective(rhc_work* wk, int n, int d, double* X, const double* p, double* J,
                         double* count, double* tmp, int use_repair, double* seconds,
                         rhc_tally* tally) {
  int i;
  double flag, depth, step, t0 = rhc_now(), t1;
  (void)tmp; (void)use_repair; (void)flag; (void)t1; (void)depth; (void)step; (void)tally;
#if RHC_MODE == 1
  if (use_repair) {
    for (i = 0; i < n; ++i) {
      wk->arg[0] = X + (size_t)i * d; wk->arg[1] = p; wk->res[0] = tmp;
      if (RHC_REPAIR(wk->arg, wk->res, wk->iw, wk->w, 0)) return 2;
      memcpy(X + (size_t)i * d, tmp, sizeof(double) * (size_t)d);
    }
    t1 = rhc_now();
    seconds[1] += t1 - t0;
  }
#endif
#ifdef RHC_LANE_COST
  rhc_lane_eval(wk, 0, n, d, X, p, J, count, 0);
#else
  for (i = 0; i < n; ++i) {
    wk->arg[0] = X + (size_t)i * d; wk->arg[1] = p; wk->res[0] = J + i;
#if RHC_MODE > 0
    wk->res[1] = count + i;
#endif
    if (RHC_COST(wk->arg, wk->res, wk->iw, wk->w, 0)) return 2;
  }
#endif
#if RHC_MODE == 2
  t1 = rhc_now();
  seconds[0] += t1 - t0;
  if (use_repair) {
    for (i = 0; i < n; ++i) {
      if (tally->out) tally->mark[i] = 0;
      if (count[i] > 0) {
        wk->arg[0] = X + (size_t)i * d; wk->arg[1] = p; wk->res[0] = tmp; wk->res[1] = &flag;
        wk->res[2] = &depth; wk->res[3] = &step;
        if (RHC_REPAIR(wk->arg, wk->res, wk->iw, wk->w, 0)) return 2;
        if (tally->out) {
          int m = (int)step;
          tally->mark[i] = 1;
          tally->du[i] = tmp[0] - X[(size_t)i * d];
          tally->dw[i] = tmp[d / 2] - X[(size_t)i * d + (size_t)(d / 2)];
          tally->dbin[i] = rhc_depth_bin(depth);
          tally->sbin[i] = m < 1 ? 0 : (m > RHC_STEP_BINS ? RHC_STEP_BINS - 1 : m - 1);
        }
        memcpy(X + (size_t)i * d, tmp, sizeof(double) * (size_t)d);
        if (use_repair == 2) { /* unranked: +inf, not re-evaluated; -1 repaired, -2 not */
          J[i] = INFINITY;
          count[i] = flag > 0 ? -2.0 : -1.0;
          continue;
        }
#ifndef RHC_LANE_COST
        wk->arg[0] = X + (size_t)i * d; wk->res[0] = J + i; wk->res[1] = count + i;
        if (RHC_COST(wk->arg, wk->res, wk->iw, wk->w, 0)) return 2;
#endif
      }
    }
#ifdef RHC_LANE_COST
    rhc_lane_eval(wk, 0, n, d, X, p, J, count, 1); /* the repaired particles */
#endif
    if (tally->out) {
      double* out = tally->out;
      for (i = 0; i < n; ++i) {
        if (!tally->mark[i]) continue;
        int applied = !(count[i] > 0) && count[i] != -2.0;
        out[0] += 1; out[1] += applied;
        out[2 + tally->dbin[i]] += 1;
        out[2 + RHC_DEPTH_BINS + tally->dbin[i]] += applied;
        out[2 + 2 * RHC_DEPTH_BINS + tally->sbin[i]] += 1;
        out[2 + 2 * RHC_DEPTH_BINS + RHC_STEP_BINS + tally->sbin[i]] += applied;
      }
    }
    seconds[1] += rhc_now() - t1;
  }
#endif
  for (i = 0; i < n; ++i) if (isnan(J[i])) J[i] = INFINITY;
  return 0;
}

/* The sizes an entry point is given against the compiled ones: 0, or a RHC_BAD_* status. */
static int rhc_check_sizes(int n, int d, int np_) {
  if (d != RHC_D) return RHC_BAD_D;
  if (np_ != RHC_NP) return RHC_BAD_NP;
  if (n < 1) return RHC_BAD_N;
  return 0;
}

/* L generations of Eq. 13 from particles X (n x d, row-major, modified in place), with
 * R1, R2 from `randoms` (L*2*n*d uniforms laid out as numpy's rng.random((2, n, d))
 * drawn once per generation) or, when NULL, from `rng`.
 * seconds[0..1]: accumulated evaluation-with-check (mode 2) and repair time.
 * history: NULL, or L + 1 + RHC_STATS values: the best cost after the initial evaluation
 * and after each generation, then the repair statistics (rhc_tally) (written only;
 * nothing else depends on it).
 * Returns 0 on success. */
static int rhc_swarm_loop(int n, int d, int L, const double* lower, const double* upper,
                          double c1, double c2, double w_start, double w_end, double vclamp,
                          int use_repair, double* X, const double* p, rhc_rng* rng,
                          const double* randoms, double* best, double* best_cost,
                          double* seconds, double* history) {
  size_t nd = (size_t)n * (size_t)d, k;
  int i, j, gen, g, status = 1;
  rhc_work wk;
  rhc_tally tally;
  double *V = calloc(nd, sizeof(double)), *Y = malloc(nd * sizeof(double));
  double *J = malloc((size_t)n * sizeof(double)), *yJ = malloc((size_t)n * sizeof(double));
  double *count = malloc((size_t)n * sizeof(double));
  double *tmp = malloc((size_t)d * sizeof(double)), *vmax = malloc((size_t)d * sizeof(double));
  double *r = randoms ? NULL : malloc(2 * nd * sizeof(double));
  int no_tally = rhc_tally_alloc(&tally, history ? history + L + 1 : NULL, n);
  if (rhc_work_alloc(&wk) || no_tally || !V || !Y || !J || !yJ || !count || !tmp || !vmax ||
      (!randoms && !r))
    goto done;
  for (j = 0; j < d; ++j) vmax[j] = vclamp * (upper[j] - lower[j]);
  if ((status = rhc_objective(&wk, n, d, X, p, J, count, tmp, use_repair, seconds, &tally)))
    goto done;
  memcpy(Y, X, nd * sizeof(double));
  memcpy(yJ, J, (size_t)n * sizeof(double));
  for (i = 0; i < n; ++i) rhc_tally_keep(&tally, i);
  for (g = 0, i = 1; i < n; ++i) if (yJ[i] < yJ[g]) g = i;
  if (history) history[0] = yJ[g];
  for (gen = 0; gen < L; ++gen) {
    double w = w_start - (w_start - w_end) * (double)gen / (double)L;
    const double *r0, *r1, *yg;
    if (randoms) {
      r0 = randoms + (size_t)gen * 2 * nd;
    } else {
      for (k = 0; k < 2 * nd; ++k) r[k] = rhc_uniform(rng);
      r0 = r;
    }
    r1 = r0 + nd;
    yg = Y + (size_t)g * d;
    for (i = 0; i < n; ++i) {
      /* branch-free (selects), so the compiler vectorises it; same operations as before */
      double* restrict Xi = X + (size_t)i * d;
      double* restrict Vi = V + (size_t)i * d;
      const double* restrict Yi = Y + (size_t)i * d;
      const double* restrict q0 = r0 + (size_t)i * d;
      const double* restrict q1 = r1 + (size_t)i * d;
      for (j = 0; j < d; ++j) {
        double v = Vi[j] * w;
        v = v + (c1 * q0[j]) * (Yi[j] - Xi[j]);
        v = v + (c2 * q1[j]) * (yg[j] - Xi[j]);
        v = v < -vmax[j] ? -vmax[j] : v;
        v = v > vmax[j] ? vmax[j] : v;
        double x = Xi[j] + v;
        int below = x < lower[j], above = x > upper[j];
        Vi[j] = (below | above) ? v * -0.5 : v;
        Xi[j] = below ? lower[j] : (above ? upper[j] : x);
      }
    }
    if ((status = rhc_objective(&wk, n, d, X, p, J, count, tmp, use_repair, seconds, &tally)))
      goto done;
    for (i = 0; i < n; ++i) {
      if (J[i] < yJ[i]) {
        yJ[i] = J[i];
        memcpy(Y + (size_t)i * d, X + (size_t)i * d, (size_t)d * sizeof(double));
        rhc_tally_keep(&tally, i);
      }
    }
    for (g = 0, i = 1; i < n; ++i) if (yJ[i] < yJ[g]) g = i;
    if (history) history[gen + 1] = yJ[g];
  }
  memcpy(best, Y + (size_t)g * d, (size_t)d * sizeof(double));
  *best_cost = yJ[g];
  rhc_tally_best(&tally, g);
  status = 0;
done:
  rhc_work_free(&wk);
  rhc_tally_free(&tally);
  free(V); free(Y); free(J); free(yJ); free(count); free(tmp); free(vmax); free(r);
  return status;
}

/* Run L generations from particles X (n x d, row-major, modified in place) at p (np_).
 * randoms: NULL (xoshiro256** seeded with `seed`; n_randoms 0) or n_randoms = L*2*n*d
 * uniforms laid out as numpy's rng.random((2, n, d)) drawn once per generation.
 * lower, upper, best: d; seconds[0..1]: accumulated evaluation-with-check (mode 2) and
 * repair time; history: NULL (n_history 0) or the best cost per generation and the repair
 * statistics (n_history = L + 1 + RHC_STATS, see rhc_swarm_loop). Returns 0 on success, a RHC_BAD_* status when the sizes are
 * not the compiled ones. */
CASADI_SYMBOL_EXPORT int rhc_swarm_run(int n, int d, int np_, int L, const double* lower,
                                       const double* upper, double c1, double c2,
                                       double w_start, double w_end, double vclamp,
                                       int use_repair, double* X, const double* p,
                                       unsigned long long seed, const double* randoms,
                                       long long n_randoms, double* best, double* best_cost,
                                       double* seconds, double* history, long long n_history) {
  rhc_rng rng;
  int status = rhc_check_sizes(n, d, np_);
  if (status) return status;
  if (L < 0) return RHC_BAD_L;
  if ((unsigned long long)n_randoms != (randoms ? 2ULL * L * n * d : 0ULL)) return RHC_BAD_RANDOMS;
  if ((unsigned long long)n_history != (history ? (unsigned long long)L + 1ULL + RHC_STATS : 0ULL))
    return RHC_BAD_HISTORY;
  rhc_seed(&rng, seed);
  return rhc_swarm_loop(n, d, L, lower, upper, c1, c2, w_start, w_end, vclamp, use_repair, X,
                        p, &rng, randoms, best, best_cost, seconds, history);
}

/* One evaluation of the swarm objective on particles X (n x d, repaired in place as the
 * mode says) at p (np_) into J (n): exactly what the generation loop ranks particles by.
 * Returns 0 on success, a RHC_BAD_* status when the sizes are not the compiled ones. */
CASADI_SYMBOL_EXPORT int rhc_swarm_objective(int n, int d, int np_, double* X, const double* p,
                                             double* J, int use_repair) {
  int status = rhc_check_sizes(n, d, np_);
  double seconds[2] = {0.0, 0.0};
  rhc_work wk;
  rhc_tally none;
  double *count, *tmp;
  if (status) return status;
  status = 1;
  count = malloc((size_t)n * sizeof(double));
  tmp = malloc((size_t)d * sizeof(double));
  rhc_tally_alloc(&none, NULL, n);
  if (!rhc_work_alloc(&wk) && count && tmp)
    status = rhc_objective(&wk, n, d, X, p, J, count, tmp, use_repair, seconds, &none);
  rhc_work_free(&wk);
  free(count); free(tmp);
  return status;
}

/* filterpy.monte_carlo.systematic_resample with its offset u0 given: positions
 * (u0 + i)/n against the left-to-right cumulative sum of the weights (as np.cumsum),
 * out[i] = the first j with position i < cumsum[j]. Where rounding leaves a position at
 * or above the total (filterpy would index past the end), the last index is used. */
static void rhc_resample(int n, const double* weights, double u0, int* out) {
  int i = 0, j = 0;
  double c = n > 0 ? weights[0] : 0.0;
  while (i < n) {
    double position = (u0 + (double)i) / (double)n;
    if (position < c || j == n - 1) {
      out[i++] = j;
    } else {
      c = c + weights[++j];
    }
  }
}

CASADI_SYMBOL_EXPORT void rhc_systematic_resample(int n, const double* weights, double u0,
                                                  int* out_indices) {
  rhc_resample(n, weights, u0, out_indices);
}

#if defined(RHC_SMC) && defined(RHC_SMC_LANES)
/* RHC_SMC of `count` rows (stride d) into out (count x RHC_SMC_OUT) through its lane form,
 * RHC_W rows a call; a short last block is padded with copies of its first row. */
static void rhc_smc_lanes(int count, int d, const double* rows, const double* p, double* out,
                          double* pad, double* lane_out) {
  int i = 0, l, m;
  for (; i + RHC_W <= count; i += RHC_W)
    RHC_SMC_LANES(rows + (size_t)i * d, d, p, out + (size_t)i * RHC_SMC_OUT);
  if (i < count) {
    m = count - i;
    for (l = 0; l < RHC_W; ++l)
      memcpy(pad + (size_t)l * d, rows + (size_t)(i + (l < m ? l : 0)) * d,
             sizeof(double) * (size_t)d);
    RHC_SMC_LANES(pad, d, p, lane_out);
    memcpy(out + (size_t)i * RHC_SMC_OUT, lane_out, sizeof(double) * (size_t)m * RHC_SMC_OUT);
  }
}
#endif

#ifdef RHC_SMC
/* Alg. 2 (smc.SMCInitialiser, operation for operation) into X (n x 2M).
 * C candidates, R rounds. Random numbers: pre-drawn arrays as smc.SMCRandoms lays them
 * out (box C x 2M, offsets R, select C, normals R x C x 2(M-1)); each NULL array is
 * drawn from `rng` instead. Returns 0 on success. */
static int rhc_smc_init(rhc_work* wk, int n, int C, int M, int R, const double* lower,
                        const double* upper, double jitter, const double* p, rhc_rng* rng,
                        const double* box, const double* offsets, const double* select,
                        const double* normals, double* X) {
  int d = 2 * M, nf = 2 * (M - 1), i, j, f, q, rows = C, round, status = 1;
  size_t k;
  double out[RHC_SMC_OUT];
  /* one block: A, B (C x d), w (C), scale (d); with the lane form also its outputs
   * (max(C, n) x RHC_SMC_OUT), a pad (RHC_W x d) and one call's outputs; then index,
   * chosen (C), column (nf) */
  size_t doubles = (size_t)C * d * 2 + (size_t)C + (size_t)d;
#ifdef RHC_SMC_LANES
  size_t lanes = (size_t)(C > n ? C : n) * RHC_SMC_OUT + (size_t)RHC_W * (d + RHC_SMC_OUT);
#else
  size_t lanes = 0;
#endif
  double *block = malloc((doubles + lanes) * sizeof(double) + (size_t)(2 * C + nf + 1) * sizeof(int));
  double *A, *B, *w, *scale, *outs, *pad, *lane_out;
  int *index, *chosen, *column;
  if (!block) return 1;
  A = block; B = A + (size_t)C * d; w = B + (size_t)C * d; scale = w + C;
  outs = scale + d;
  pad = outs + (size_t)(C > n ? C : n) * RHC_SMC_OUT;
  lane_out = pad + (size_t)RHC_W_OR_1 * d;
  index = (int*)(block + doubles + lanes); chosen = index + C; column = chosen + C;
  (void)outs; (void)pad; (void)lane_out;
  for (f = 0, j = 0; j < d; ++j) {
    if (j != M - 1 && j != d - 1) column[f++] = j;
    scale[j] = jitter * (upper[j] - lower[j]);
  }
  for (k = 0; k < (size_t)C * d; ++k) {
    j = (int)(k % (size_t)d);
    A[k] = lower[j] + (upper[j] - lower[j]) * (box ? box[k] : rhc_uniform(rng));
  }
  for (round = 0; round < R; ++round) {
    double total = 0.0, u0;
    int last = round == R - 1, needed = n;
#ifdef RHC_SMC_LANES
    rhc_smc_lanes(C, d, A, p, outs, pad, lane_out); /* Eq. 26 weights, Eq. 27 factor */
    for (i = 0; i < C; ++i) w[i] = outs[(size_t)i * RHC_SMC_OUT + RHC_SMC_OUT - 1];
#else
    for (i = 0; i < C; ++i) { /* Eq. 26 kernel weights with the Eq. 27 factor */
      wk->arg[0] = A + (size_t)i * d; wk->arg[1] = p; wk->res[0] = out;
      if (RHC_SMC(wk->arg, wk->res, wk->iw, wk->w, 0)) { status = 2; goto done; }
      w[i] = out[RHC_SMC_OUT - 1]; /* the last output: the weight */
    }
#endif
    for (i = 0; i < C; ++i) total = total + w[i];
    if (!isfinite(total) || total <= 0) {
      for (i = 0; i < C; ++i) w[i] = 1.0 / (double)C;
    } else {
      for (i = 0; i < C; ++i) w[i] = w[i] / total;
    }
    u0 = offsets ? offsets[round] : rhc_uniform(rng);
    rhc_resample(C, w, u0, index);
    rows = C;
    if (last) { /* keep n of the C resampled candidates: selection sampling */
      for (rows = 0, i = 0; i < C; ++i) {
        int remaining = C - i;
        double u = select ? select[i] : rhc_uniform(rng);
        if (needed > 0 && (remaining <= needed || u * (double)remaining < (double)needed)) {
          chosen[rows++] = index[i];
          --needed;
        }
      }
    } else {
      memcpy(chosen, index, (size_t)C * sizeof(int));
    }
    for (q = 0; q < rows; ++q) {
      double* row = B + (size_t)q * d;
      memcpy(row, A + (size_t)chosen[q] * d, (size_t)d * sizeof(double));
      for (f = 0; f < nf; ++f) { /* jitter of the free inputs */
        double z = normals ? normals[((size_t)round * C + q) * nf + f] : rhc_normal(rng);
        j = column[f];
        row[j] = row[j] + scale[j] * z;
      }
      for (j = 0; j < d; ++j) {
        if (row[j] < lower[j]) row[j] = lower[j];
        if (row[j] > upper[j]) row[j] = upper[j];
      }
    }
    { double* t = A; A = B; B = t; }
  }
#ifdef RHC_SMC_LANES
  memcpy(X, A, (size_t)n * d * sizeof(double)); /* the last input from Eq. 19 */
  rhc_smc_lanes(n, d, X, p, outs, pad, lane_out);
  for (i = 0; i < n; ++i) {
    X[(size_t)i * d + M - 1] = outs[(size_t)i * RHC_SMC_OUT + 3];
    X[(size_t)i * d + d - 1] = outs[(size_t)i * RHC_SMC_OUT + 4];
  }
  (void)out;
#else
  for (i = 0; i < n; ++i) { /* the last input from Eq. 19 */
    double* row = X + (size_t)i * d;
    memcpy(row, A + (size_t)i * d, (size_t)d * sizeof(double));
    wk->arg[0] = row; wk->arg[1] = p; wk->res[0] = out;
    if (RHC_SMC(wk->arg, wk->res, wk->iw, wk->w, 0)) { status = 2; goto done; }
    row[M - 1] = out[3];
    row[d - 1] = out[4];
  }
#endif
  status = 0;
done:
  free(block);
  return status;
}

/* Alg. 2's sizes against the compiled ones: 0, or a RHC_BAD_* status. */
static int rhc_check_smc_sizes(int n, int C, int M, int R, int np_) {
  if (M != RHC_D / 2) return RHC_BAD_D;
  if (np_ != RHC_NP) return RHC_BAD_NP;
  if (n < 1) return RHC_BAD_N;
  if (C < n || R < 0) return RHC_BAD_SMC;
  return 0;
}

/* Whether a pre-drawn random buffer (NULL, or `length` numbers) has `expected` numbers. */
static int rhc_random_length_ok(const double* buffer, long long length,
                                unsigned long long expected) {
  return (unsigned long long)length == (buffer ? expected : 0ULL);
}

/* Alg. 2 alone: n initial particles into X (n x 2M) at p (np_); see rhc_smc_init. Each
 * pre-drawn array comes with its length (0 for NULL): box C*2M, offsets R, select C,
 * normals R*C*2(M-1). Returns 0 on success, a RHC_BAD_* status when the sizes are not
 * the compiled or the expected ones. */
CASADI_SYMBOL_EXPORT int rhc_smc_initialise(int n, int C, int M, int R, const double* lower,
                                            const double* upper, double jitter,
                                            const double* p, int np_, unsigned long long seed,
                                            const double* box, long long n_box,
                                            const double* offsets, long long n_offsets,
                                            const double* select, long long n_select,
                                            const double* normals, long long n_normals,
                                            double* X) {
  int status = rhc_check_smc_sizes(n, C, M, R, np_);
  rhc_rng rng;
  rhc_work wk;
  if (status) return status;
  if (!rhc_random_length_ok(box, n_box, (unsigned long long)C * (2ULL * M)) ||
      !rhc_random_length_ok(offsets, n_offsets, (unsigned long long)R) ||
      !rhc_random_length_ok(select, n_select, (unsigned long long)C) ||
      !rhc_random_length_ok(normals, n_normals,
                            (unsigned long long)R * (unsigned long long)C * (2ULL * M - 2ULL)))
    return RHC_BAD_SMC_RANDOMS;
  status = 1;
  rhc_seed(&rng, seed);
  if (!rhc_work_alloc(&wk))
    status = rhc_smc_init(&wk, n, C, M, R, lower, upper, jitter, p, &rng, box, offsets, select,
                          normals, X);
  rhc_work_free(&wk);
  return status;
}

/* One smc-pso solve at p (np_): Alg. 2 into X (n x 2M, the caller's workspace), then
 * `warm` (2M, if not NULL) as particle 0, then L generations (rhc_swarm_loop), all from
 * one xoshiro256** stream seeded with `seed`. seconds[0..2]: collision check, repair,
 * initialisation; history: NULL (n_history 0) or L + 1 best costs and the repair
 * statistics (L + 1 + RHC_STATS values, rhc_swarm_loop).
 * Returns 0 on success, a RHC_BAD_* status when the sizes are not the compiled ones. */
CASADI_SYMBOL_EXPORT int rhc_smc_pso_run(int n, int C, int M, int R, int L, const double* lower,
                                         const double* upper, double jitter, const double* p,
                                         int np_, double c1, double c2, double w_start,
                                         double w_end, double vclamp, int use_repair,
                                         unsigned long long seed, const double* warm, double* X,
                                         double* best, double* best_cost, double* seconds,
                                         double* history, long long n_history) {
  int d, status = rhc_check_smc_sizes(n, C, M, R, np_);
  rhc_rng rng;
  rhc_work wk;
  double t0 = rhc_now();
  if (status) return status;
  if (L < 0) return RHC_BAD_L;
  if ((unsigned long long)n_history != (history ? (unsigned long long)L + 1ULL + RHC_STATS : 0ULL))
    return RHC_BAD_HISTORY;
  d = 2 * M;
  status = 1;
  rhc_seed(&rng, seed);
  if (!rhc_work_alloc(&wk))
    status = rhc_smc_init(&wk, n, C, M, R, lower, upper, jitter, p, &rng, NULL, NULL, NULL,
                          NULL, X);
  rhc_work_free(&wk);
  if (!status && warm) memcpy(X, warm, (size_t)d * sizeof(double));
  seconds[2] = rhc_now() - t0;
  if (!status)
    status = rhc_swarm_loop(n, d, L, lower, upper, c1, c2, w_start, w_end, vclamp, use_repair,
                            X, p, &rng, NULL, best, best_cost, seconds, history);
  return status;
}
#endif

/* Fleet-batched solves (Alg. 1: the vehicles of one step are independent, all solving from
 * the previous step's broadcasts): k solves in one call, vehicle v exactly as its own
 * rhc_swarm_run / rhc_smc_pso_run would do it. Vehicle v reads its parameters at
 * P + v*np, its seed seeds[v] and, without RHC_SMC, its initial particles at X + v*n*d
 * (with RHC_SMC, X + v*n*d is its swarm buffer and warms + v*d replaces particle 0 when
 * has_warm[v]); it writes best + v*d, best_cost[v], seconds + 3v ([check, repair,
 * initialisation], zeroed by the caller), its own wall time wall[v] and, when `history`
 * is not NULL (n_history = k*(L+1+RHC_STATS); else 0), its best cost per generation and
 * its repair statistics at history + v*(L+1+RHC_STATS).
 * Returns 0, a RHC_BAD_* status when the sizes are not the compiled ones (no vehicle is
 * solved), or the first failing vehicle's status (later vehicles are not solved). */
CASADI_SYMBOL_EXPORT int rhc_fleet_run(int k, int np_, int n, int d, int L, const double* lower,
                                       const double* upper, double c1, double c2,
                                       double w_start, double w_end, double vclamp,
                                       int use_repair, double* X, const double* P,
                                       const unsigned long long* seeds, int C, int R,
                                       double jitter, const double* warms, const int* has_warm,
                                       double* best, double* best_cost, double* seconds,
                                       double* wall, double* history, long long n_history) {
  int v, status = rhc_check_sizes(n, d, np_);
  (void)C; (void)R; (void)jitter; (void)warms; (void)has_warm;
  if (status) return status;
  if (k < 0) return RHC_BAD_K;
  if (L < 0) return RHC_BAD_L;
  if ((unsigned long long)n_history !=
      (history ? (unsigned long long)k * ((unsigned long long)L + 1ULL + RHC_STATS) : 0ULL))
    return RHC_BAD_HISTORY;
#ifdef RHC_SMC
  if (C < n || R < 0) return RHC_BAD_SMC;
#endif
  for (v = 0; v < k && !status; ++v) {
    double t0 = rhc_now();
    double* Xv = X + (size_t)v * (size_t)n * (size_t)d;
    const double* p = P + (size_t)v * (size_t)np_;
#ifdef RHC_SMC
    status = rhc_smc_pso_run(n, C, d / 2, R, L, lower, upper, jitter, p, np_, c1, c2, w_start,
                             w_end, vclamp, use_repair, seeds[v],
                             has_warm[v] ? warms + (size_t)v * (size_t)d : NULL, Xv,
                             best + (size_t)v * (size_t)d, best_cost + v, seconds + 3 * v,
                             history ? history + (size_t)v * ((size_t)L + 1 + RHC_STATS) : NULL,
                             history ? (long long)L + 1 + RHC_STATS : 0);
#else
    status = rhc_swarm_run(n, d, np_, L, lower, upper, c1, c2, w_start, w_end, vclamp,
                           use_repair, Xv, p, seeds[v], NULL, 0, best + (size_t)v * (size_t)d,
                           best_cost + v, seconds + 3 * v,
                           history ? history + (size_t)v * ((size_t)L + 1 + RHC_STATS) : NULL,
                           history ? (long long)L + 1 + RHC_STATS : 0);
#endif
    wall[v] = rhc_now() - t0;
  }
  return status;
}
