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
 *   LIMIT_D, LIMIT_NP  the particle length n_z and the parameter length n_p;
 *   LIMIT_COST_SIZES_*, LIMIT_INIT_SIZES_*  the functions' numbers of inputs and outputs
 *                    and their nonzeros (rhc_toolbox.solvers.swarm.function_sizes);
 *   RHC_BAD_*        the size-mismatch statuses of rhc_toolbox.control.cbuffers.
 */
#include <stdlib.h>
#include <time.h>

_Static_assert(sizeof(casadi_real) == sizeof(double), "casadi_real must be double (float64)");
_Static_assert(LIMIT_COST_SIZES_N_IN == 2 && LIMIT_COST_SIZES_IN0 == LIMIT_D &&
                   LIMIT_COST_SIZES_IN1 == LIMIT_NP,
               "LIMIT_COST is a function of (z (LIMIT_D), p (LIMIT_NP))");
_Static_assert(LIMIT_COST_SIZES_OUT0 == 1 && LIMIT_COST_SIZES_OUT1 <= 1,
               "LIMIT_COST writes one value to out[0] and at most one to out[1]");
#ifdef LIMIT_INIT
_Static_assert(LIMIT_INIT_SIZES_N_IN == 2 && LIMIT_INIT_SIZES_IN0 == LIMIT_D &&
                   LIMIT_INIT_SIZES_IN1 == LIMIT_NP && LIMIT_INIT_SIZES_N_OUT == 1,
               "LIMIT_INIT is a function of (z, p) with one output");
#define LIMIT_INIT_OUT LIMIT_INIT_SIZES_OUT0
#else
#define LIMIT_INIT_OUT 0
#endif
/* The scalar calls' outputs: the cost (and count) or one candidate's LIMIT_INIT_OUT. */
#define LIMIT_OUT (LIMIT_INIT_OUT > 2 ? LIMIT_INIT_OUT : 2)
#ifdef LIMIT_LANE_COST
_Static_assert(RHC_W >= 1 && sizeof(rhc_vd) == (size_t)RHC_W * sizeof(double),
               "the lane type holds RHC_W doubles");
_Static_assert(LIMIT_LANE_OUTS == LIMIT_COST_SIZES_N_OUT && LIMIT_LANE_OUTS <= 2,
               "the lane cost writes outJ and, with two outputs, outN (RHC_W each)");
#endif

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
  double out[LIMIT_OUT];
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
    double init_out[LIMIT_INIT_OUT * RHC_W];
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

/* `reps` repetitions of rhc_limit_once on Z (n_z x d) at p (np_); seconds[k] (reps): wall
 * time of repetition k; *sink: sum of the first outputs (kept so the calls cannot be
 * dropped). `lanes` needs the lane cost and at least RHC_W rows in Z. Returns 0 on
 * success, a RHC_BAD_* status when the sizes are not the compiled ones. */
CASADI_SYMBOL_EXPORT int rhc_limit_run(int lanes, int n_cost, int n_init, int n_z, int d,
                                       const double* Z, const double* p, int np_, int reps,
                                       double* seconds, double* sink) {
  casadi_int a, r, i, w;
  int k, status = 1;
  double acc = 0.0;
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* work;
  if (d != LIMIT_D) return RHC_BAD_D;
  if (np_ != LIMIT_NP) return RHC_BAD_NP;
  if (n_z < 1) return RHC_BAD_N;
  if (n_cost < 0 || n_init < 0 || reps < 0) return RHC_BAD_COUNT;
#ifdef LIMIT_LANE_COST
  if (lanes && n_z < RHC_W) return RHC_BAD_LANES;
#else
  if (lanes) return RHC_BAD_LANES;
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
