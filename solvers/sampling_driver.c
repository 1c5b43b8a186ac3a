/* The sampling backends' iteration loop (MPPI, CEM / iCEM; issue 23), appended after
 * swarm_driver.c (whose objective, lane evaluation and random stream it uses) in the
 * libraries of rhc_toolbox.solvers.mppi and rhc_toolbox.solvers.cem.
 *
 * Semantics match rhc_toolbox.solvers.sampling.SamplingBackend.solve with
 * MPPISolver.iterate and CEMSolver.iterate operation for operation: with the same unit
 * normals (`noise`) both give the same plan up to the order of floating-point sums
 * (numpy's pairwise sums and BLAS products against the loops below).
 */

/* The Ziggurat of Marsaglia & Tsang (2000) for standard normals, 128 layers: x[0..128]
 * the layers' right edges (x[1] = r, the tail's start; x[0] = v / f(r) the base's
 * virtual edge, v its area; x[128] = 0), f[i] = exp(−x[i]²/2), and in the integer form
 * of the fast test k[i] = 2⁵²·x[i+1]/x[i], w[i] = x[i]/2⁵². */
#define RHC_ZIG_LAYERS 128
typedef struct {
  double x[RHC_ZIG_LAYERS + 1];
  double f[RHC_ZIG_LAYERS + 1];
  double w[RHC_ZIG_LAYERS];
  int64_t k[RHC_ZIG_LAYERS];
} rhc_ziggurat;

static void rhc_ziggurat_init(rhc_ziggurat* z) {
  const double r = 3.442619855899, v = 9.91256303526217e-3, scale = 0x1.0p52;
  int i;
  z->x[0] = v / exp(-0.5 * r * r);
  z->x[1] = r;
  for (i = 1; i < RHC_ZIG_LAYERS - 1; ++i)
    z->x[i + 1] = sqrt(-2.0 * log(v / z->x[i] + exp(-0.5 * z->x[i] * z->x[i])));
  z->x[RHC_ZIG_LAYERS] = 0.0;
  for (i = 0; i <= RHC_ZIG_LAYERS; ++i) z->f[i] = exp(-0.5 * z->x[i] * z->x[i]);
  for (i = 0; i < RHC_ZIG_LAYERS; ++i) {
    z->k[i] = (int64_t)(scale * (z->x[i + 1] / z->x[i]));
    z->w[i] = z->x[i] / scale;
  }
}

/* The Ziggurat's slow path for the draw `bits` that missed its layer's rectangle: the
 * tail beyond r (Marsaglia's exponential method) for the base layer, the wedge test
 * otherwise; on a rejection, new draws, each tested in full. */
static double rhc_ziggurat_slow(const rhc_ziggurat* z, rhc_rng* rng, uint64_t bits) {
  const double r = z->x[1];
  for (;;) {
    int i = (int)(bits & (RHC_ZIG_LAYERS - 1));
    int64_t h = (int64_t)bits >> 11;
    double x = (double)h * z->w[i];
    if ((h < 0 ? -h : h) < z->k[i]) return x;
    if (i == 0) { /* the tail */
      double a, b;
      do {
        a = -log(1.0 - rhc_uniform(rng)) / r;
        b = -log(1.0 - rhc_uniform(rng));
      } while (b + b < a * a);
      return h > 0 ? r + a : -(r + a);
    }
    if (z->f[i + 1] + rhc_uniform(rng) * (z->f[i] - z->f[i + 1]) < exp(-0.5 * x * x)) return x;
    bits = rhc_next(rng);
  }
}

/* One standard normal from one 64-bit draw: a layer i (its low 7 bits) and a signed
 * 53-bit integer h (its high bits), z = h·w[i], accepted at once when |h| < k[i]
 * (inside the layer's rectangle, about 99 % of draws), else rhc_ziggurat_slow. */
static inline double rhc_ziggurat_normal(const rhc_ziggurat* z, rhc_rng* rng) {
  uint64_t bits = rhc_next(rng);
  int i = (int)(bits & (RHC_ZIG_LAYERS - 1));
  int64_t h = (int64_t)bits >> 11;
  if ((h < 0 ? -h : h) < z->k[i]) return (double)h * z->w[i];
  return rhc_ziggurat_slow(z, rng, bits);
}

/* Whether J is a finite cost. */
static int rhc_finite(double J) { return J < INFINITY && J > -INFINITY; }

/* L iterations of method 0 (MPPI) or 1 (CEM) from `nominal` (d) at p (np_).
 * sigma0 (d): the noise's standard deviation per input (MPPI: fixed; CEM: its start).
 * noise: NULL (unit normals drawn by the Ziggurat from xoshiro256** seeded with `seed`;
 * n_noise 0) or
 * n_noise = L*n*d unit normals, iteration by iteration, sample-major.
 * MPPI: temperature λ relative to the iteration's cost spread. CEM: n_elites elites,
 * smoothing α, up to n_keep of the previous elites in place of the first samples.
 * best (d), best_cost: the best sequence seen (the nominal, the samples, the final mean).
 * history: NULL (n_history 0) or L + 1 values: the best cost after the nominal and after
 * each iteration (the final mean counted in the last).
 * Returns 0, a RHC_BAD_* status when the sizes are not the compiled ones, 1 when memory
 * ran out, 2 when a generated function failed. */
CASADI_SYMBOL_EXPORT int rhc_sample_run(int method, int n, int d, int np_, int L,
                                        const double* lower, const double* upper,
                                        const double* sigma0, const double* p,
                                        unsigned long long seed, const double* noise,
                                        long long n_noise, const double* nominal,
                                        double temperature, int n_elites, double smoothing,
                                        int n_keep, double* best, double* best_cost,
                                        double* history, long long n_history) {
  size_t nd = (size_t)n * (size_t)d;
  int i, j, gen, status = rhc_check_sizes(n, d, np_), kept = 0;
  double seconds[2] = {0.0, 0.0}, bestc;
  rhc_rng rng;
  rhc_ziggurat zig;
  rhc_work wk;
  rhc_tally none;
  double *mu, *sigma, *S, *J, *count, *tmp, *elite, *w, *normals;
  int* order;
  if (status) return status;
  if (L < 0) return RHC_BAD_L;
  if (method != 0 && method != 1) return RHC_BAD_N;
  if (method == 1 && (n_elites < 1 || n_elites > n || n_keep < 0 || n_keep > n_elites))
    return RHC_BAD_N;
  if ((unsigned long long)n_noise != (noise ? (unsigned long long)L * nd : 0ULL))
    return RHC_BAD_RANDOMS;
  if ((unsigned long long)n_history != (history ? (unsigned long long)L + 1ULL : 0ULL))
    return RHC_BAD_HISTORY;
  rhc_seed(&rng, seed);
  rhc_ziggurat_init(&zig);
  mu = malloc((size_t)d * sizeof(double));
  sigma = malloc((size_t)d * sizeof(double));
  S = malloc(nd * sizeof(double));
  J = malloc((size_t)n * sizeof(double));
  count = malloc((size_t)n * sizeof(double));
  tmp = malloc((size_t)d * sizeof(double));
  elite = malloc((size_t)(n_elites > 0 ? n_elites : 1) * (size_t)d * sizeof(double));
  w = malloc((size_t)n * sizeof(double));
  order = malloc((size_t)n * sizeof(int));
  normals = malloc(nd * sizeof(double));
  status = 1;
  rhc_tally_alloc(&none, NULL, n);
  if (rhc_work_alloc(&wk) || !mu || !sigma || !S || !J || !count || !tmp || !elite || !w ||
      !order || !normals)
    goto done;
  memcpy(mu, nominal, (size_t)d * sizeof(double));
  memcpy(sigma, sigma0, (size_t)d * sizeof(double));
  memcpy(S, mu, (size_t)d * sizeof(double));
  if ((status = rhc_objective(&wk, 1, d, S, p, J, count, tmp, 0, seconds, &none))) goto done;
  bestc = rhc_finite(J[0]) ? J[0] : INFINITY;
  memcpy(best, mu, (size_t)d * sizeof(double));
  if (history) history[0] = bestc;
  for (gen = 0; gen < L; ++gen) {
    const double* z = noise ? noise + (size_t)gen * nd : normals;
    int g = 0, finite = 0, m;
    size_t q;
    if (!noise)
      for (q = 0; q < nd; ++q) normals[q] = rhc_ziggurat_normal(&zig, &rng);
    for (i = 0; i < n; ++i) {
      double* restrict Si = S + (size_t)i * d;
      const double* restrict zi = z + (size_t)i * d;
      for (j = 0; j < d; ++j) {
        double x = mu[j] + sigma[j] * zi[j];
        Si[j] = x < lower[j] ? lower[j] : (x > upper[j] ? upper[j] : x);
      }
    }
    if (method == 1) {
      m = kept < n_keep ? kept : n_keep;
      memcpy(S, elite, (size_t)m * (size_t)d * sizeof(double));
    }
    if ((status = rhc_objective(&wk, n, d, S, p, J, count, tmp, 0, seconds, &none))) goto done;
    for (i = 0; i < n; ++i) {
      if (!rhc_finite(J[i])) J[i] = INFINITY;
      if (J[i] < J[g]) g = i;
    }
    if (J[g] < bestc) {
      bestc = J[g];
      memcpy(best, S + (size_t)g * d, (size_t)d * sizeof(double));
    }
    if (method == 0) { /* MPPI: w ∝ exp(−(J − J_min)/λ), λ = temperature · std(J) */
      double low = INFINITY, mean = 0.0, var = 0.0, lam, total = 0.0;
      for (i = 0; i < n; ++i)
        if (J[i] < INFINITY) {
          finite += 1;
          mean += J[i];
          if (J[i] < low) low = J[i];
        }
      if (finite) {
        mean /= finite;
        for (i = 0; i < n; ++i)
          if (J[i] < INFINITY) var += (J[i] - mean) * (J[i] - mean);
        var /= finite;
        lam = var > 0 ? temperature * sqrt(var) : 1.0;
        for (i = 0; i < n; ++i) {
          w[i] = J[i] < INFINITY ? exp(-(J[i] - low) / lam) : 0.0;
          total += w[i];
        }
        for (j = 0; j < d; ++j) tmp[j] = 0.0;
        for (i = 0; i < n; ++i) {
          const double* restrict Si = S + (size_t)i * d;
          for (j = 0; j < d; ++j) tmp[j] += w[i] * Si[j];
        }
        for (j = 0; j < d; ++j) {
          double x = tmp[j] / total;
          mu[j] = x < lower[j] ? lower[j] : (x > upper[j] ? upper[j] : x);
        }
      }
    } else { /* CEM: the n_elites best (a stable order), refit with smoothing α */
      int e, k;
      for (i = 0; i < n; ++i) order[i] = i;
      for (e = 0; e < n_elites; ++e) { /* selection: ties keep the lower index first */
        int pick = e;
        for (k = e + 1; k < n; ++k)
          if (J[order[k]] < J[order[pick]]) pick = k;
        if (pick != e) { /* move order[pick] to e, shifting the rest: stable */
          int chosen = order[pick];
          memmove(order + e + 1, order + e, (size_t)(pick - e) * sizeof(int));
          order[e] = chosen;
        }
        memcpy(elite + (size_t)e * d, S + (size_t)order[e] * d, (size_t)d * sizeof(double));
      }
      kept = n_elites;
      for (j = 0; j < d; ++j) {
        double mean = 0.0, var = 0.0, x;
        for (e = 0; e < n_elites; ++e) mean += elite[(size_t)e * d + (size_t)j];
        mean /= n_elites;
        for (e = 0; e < n_elites; ++e) {
          double r = elite[(size_t)e * d + (size_t)j] - mean;
          var += r * r;
        }
        var /= n_elites;
        x = smoothing * mu[j] + (1 - smoothing) * mean;
        mu[j] = x < lower[j] ? lower[j] : (x > upper[j] ? upper[j] : x);
        sigma[j] = smoothing * sigma[j] + (1 - smoothing) * sqrt(var);
      }
    }
    if (history) history[gen + 1] = bestc;
  }
  memcpy(S, mu, (size_t)d * sizeof(double)); /* the final mean, evaluated once more */
  if ((status = rhc_objective(&wk, 1, d, S, p, J, count, tmp, 0, seconds, &none))) goto done;
  if (rhc_finite(J[0]) && J[0] < bestc) {
    bestc = J[0];
    memcpy(best, mu, (size_t)d * sizeof(double));
    if (history) history[L] = bestc;
  }
  *best_cost = bestc;
  status = 0;
done:
  rhc_work_free(&wk);
  rhc_tally_free(&none);
  free(mu); free(sigma); free(S); free(J); free(count); free(tmp); free(elite); free(w);
  free(order); free(normals);
  return status;
}

/* `count` standard normals into out, as rhc_sample_run draws them from `seed` (its
 * Ziggurat on xoshiro256**): what the tests check the distribution of.
 * Returns 0, or RHC_BAD_N for a negative count. */
CASADI_SYMBOL_EXPORT int rhc_sample_normals(unsigned long long seed, long long count,
                                            double* out) {
  rhc_rng rng;
  rhc_ziggurat zig;
  long long q;
  if (count < 0) return RHC_BAD_N;
  rhc_seed(&rng, seed);
  rhc_ziggurat_init(&zig);
  for (q = 0; q < count; ++q) out[q] = rhc_ziggurat_normal(&zig, &rng);
  return 0;
}
