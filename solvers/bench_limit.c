/* The limit loop of rhc_toolbox.experiments.bench: LIMIT_COST called n_cost times and, if
 * defined, LIMIT_INIT n_init times per repetition, on particles cycled from Z (n_z x d).
 *
 * Appended to CasADi-generated C; the including code defines, before this file:
 *   LIMIT_COST, LIMIT_COST_WORK  a generated swarm cost function of (z, p) and its _work;
 *   LIMIT_INIT, LIMIT_INIT_WORK  (optional) smc.penultimate_function's, likewise;
 *   LIMIT_LANE_COST  (optional) name of the lane form of LIMIT_COST, whose code
 *                    (rhc_toolbox.control.simd.lane_source, with RHC_W) comes first;
 *                    LIMIT_LANE_OUTS is its number of outputs;
 *   LIMIT_LANE_INIT  (optional) the lane form of LIMIT_INIT.
 */
#include <stdlib.h>
#include <time.h>

static double rhc_limit_now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static void rhc_limit_work(casadi_int* a, casadi_int* r, casadi_int* i, casadi_int* w) {
  casadi_int a1, r1, i1, w1;
  LIMIT_COST_WORK(a, r, i, w);
#ifdef LIMIT_INIT
  LIMIT_INIT_WORK(&a1, &r1, &i1, &w1);
  if (a1 > *a) *a = a1; if (r1 > *r) *r = r1; if (i1 > *i) *i = i1; if (w1 > *w) *w = w1;
#endif
  (void)a1; (void)r1; (void)i1; (void)w1;
}

/* One repetition's evaluations: the scalar cost n_cost times or, with `lanes`, the lane
 * cost n_cost times (RHC_W particles a call); then the initialisation n_init times
 * (through its lane form with `lanes` when there is one). Returns 0 on success. */
static int rhc_limit_once(int lanes, int n_cost, int n_init, int n_z, int d, const double* Z,
                          const double* p, const casadi_real** arg, casadi_real** res,
                          casadi_int* iw, casadi_real* work, double* acc) {
  int c, blocks = 1;
  double out[64];
#ifdef LIMIT_LANE_COST
  double outJ[RHC_W], outN[RHC_W];
  blocks = n_z / RHC_W;
  if (lanes) {
    for (c = 0; c < n_cost; ++c) {
#if LIMIT_LANE_OUTS > 1
      LIMIT_LANE_COST(Z + (size_t)(c % blocks) * RHC_W * d, d, p, outJ, outN);
#else
      LIMIT_LANE_COST(Z + (size_t)(c % blocks) * RHC_W * d, d, p, outJ);
#endif
      *acc += outJ[0];
    }
  }
  (void)outN;
#endif
  if (!lanes) {
    for (c = 0; c < n_cost; ++c) {
      arg[0] = Z + (size_t)(c % n_z) * d; arg[1] = p; res[0] = out; res[1] = out + 1;
      if (LIMIT_COST(arg, res, iw, work, 0)) return 2;
      *acc += out[0];
    }
  }
#ifdef LIMIT_LANE_INIT
  if (lanes) { /* n_init counts lane calls here */
    double init_out[64 * RHC_W];
    for (c = 0; c < n_init; ++c) {
      LIMIT_LANE_INIT(Z + (size_t)(c % blocks) * RHC_W * d, d, p, init_out);
      *acc += init_out[0];
    }
    return 0;
  }
#endif
#ifdef LIMIT_INIT
  for (c = 0; c < n_init; ++c) {
    arg[0] = Z + (size_t)(c % n_z) * d; arg[1] = p; res[0] = out;
    if (LIMIT_INIT(arg, res, iw, work, 0)) return 2;
    *acc += out[0];
  }
#endif
  (void)blocks; (void)n_init;
  return 0;
}

/* `reps` repetitions of rhc_limit_once; seconds[k]: wall time of repetition k; *sink: sum
 * of the first outputs (kept so the calls cannot be dropped). `lanes` needs the lane
 * cost and at least RHC_W rows in Z. Returns 0 on success. */
CASADI_SYMBOL_EXPORT int rhc_limit_run(int lanes, int n_cost, int n_init, int n_z, int d,
                                       const double* Z, const double* p, int reps,
                                       double* seconds, double* sink) {
  casadi_int a, r, i, w;
  int k, status = 1;
  double acc = 0.0;
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* work;
#ifdef LIMIT_LANE_COST
  if (lanes && n_z < RHC_W) return 1;
#else
  if (lanes) return 1;
#endif
  rhc_limit_work(&a, &r, &i, &w);
  arg = malloc(sizeof(casadi_real*) * (size_t)(a + 1));
  res = malloc(sizeof(casadi_real*) * (size_t)(r + 1));
  iw = malloc(sizeof(casadi_int) * (size_t)(i + 1));
  work = malloc(sizeof(casadi_real) * (size_t)(w + 1));
  if (!arg || !res || !iw || !work) goto done;
  for (k = 0; k < reps; ++k) {
    double t0 = rhc_limit_now();
    if ((status = rhc_limit_once(lanes, n_cost, n_init, n_z, d, Z, p, arg, res, iw, work,
                                 &acc)))
      goto done;
    seconds[k] = rhc_limit_now() - t0;
  }
  *sink = acc;
  status = 0;
done:
  free(arg); free(res); free(iw); free(work);
  return status;
}
