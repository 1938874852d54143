/* Ipopt's C callbacks served by avoidopt's generated NLP library (avoidopt/nlp/native.py).
 *
 * Each callback hands Ipopt's own arrays to the generated CasADi function: x is read
 * where Ipopt keeps it and the values are written where Ipopt wants them, so nothing is
 * copied and no Python runs inside an iteration. The functions, their argument and work
 * arrays and the sparsity come from Python once per solve, in a struct avoidopt_native.
 */
#include <stdbool.h>
#include <stddef.h>
#include <time.h>

typedef long long int casadi_int; /* CasADi's generated code: casadi_int is long long */
typedef int (*casadi_fn)(const double **arg, double **res, casadi_int *iw, double *w,
                         int mem);

enum { F, GRAD_F, G, JAC_G, HESS_L, N_FN };

typedef struct {
  casadi_fn fn[N_FN];         /* f, grad_f, g, jac_g, hess_l */
  const double **arg[N_FN];   /* each function's argument array (sz_arg entries) */
  double **res[N_FN];         /* each function's result array (sz_res entries) */
  casadi_int *iw[N_FN];       /* integer work */
  double *w[N_FN];            /* real work */
  const int *jac_rows, *jac_cols, *hess_rows, *hess_cols;
  int nnz_jac, nnz_hess;
  double sigma;               /* the objective factor, hess_l's third argument */
  long long calls[N_FN];
  double eval_s;              /* wall time inside the generated functions (s) */
  int iterations;             /* the last iteration count Ipopt reported */
  const volatile int *stop;   /* nonzero: stop at the next iteration (NULL: never) */
} avoidopt_native;

static double now_s(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static bool call(avoidopt_native *d, int k, const double *x, double *out) {
  double t = now_s();
  d->arg[k][0] = x;
  d->res[k][0] = out;
  int ret = d->fn[k](d->arg[k], d->res[k], d->iw[k], d->w[k], 0);
  d->eval_s += now_s() - t;
  d->calls[k]++;
  return ret == 0; /* a failed evaluation: Ipopt cuts the step or stops, as with cyipopt */
}

/* Ipopt's first call asks for the sparsity: copy ours, if it has the size Ipopt expects. */
static bool structure(int nele, int nnz, const int *from_rows, const int *from_cols,
                      int *rows, int *cols) {
  if (nele != nnz) return false;
  for (int i = 0; i < nele; i++) {
    rows[i] = from_rows[i];
    cols[i] = from_cols[i];
  }
  return true;
}

bool avoidopt_eval_f(int n, double *x, bool new_x, double *obj, void *user) {
  (void)n; (void)new_x;
  return call((avoidopt_native *)user, F, x, obj);
}

bool avoidopt_eval_grad_f(int n, double *x, bool new_x, double *grad, void *user) {
  (void)n; (void)new_x;
  return call((avoidopt_native *)user, GRAD_F, x, grad);
}

bool avoidopt_eval_g(int n, double *x, bool new_x, int m, double *g, void *user) {
  (void)n; (void)new_x; (void)m;
  return call((avoidopt_native *)user, G, x, g);
}

bool avoidopt_eval_jac_g(int n, double *x, bool new_x, int m, int nele, int *rows, int *cols,
                         double *values, void *user) {
  avoidopt_native *d = (avoidopt_native *)user;
  (void)n; (void)new_x; (void)m;
  if (values == NULL) return structure(nele, d->nnz_jac, d->jac_rows, d->jac_cols, rows, cols);
  return call(d, JAC_G, x, values);
}

bool avoidopt_eval_h(int n, double *x, bool new_x, double obj_factor, int m, double *lambda,
                     bool new_lambda, int nele, int *rows, int *cols, double *values,
                     void *user) {
  avoidopt_native *d = (avoidopt_native *)user;
  (void)n; (void)new_x; (void)m; (void)new_lambda;
  if (values == NULL)
    return structure(nele, d->nnz_hess, d->hess_rows, d->hess_cols, rows, cols);
  d->sigma = obj_factor;
  d->arg[HESS_L][2] = &d->sigma;
  d->arg[HESS_L][3] = lambda;
  return call(d, HESS_L, x, values);
}

bool avoidopt_intermediate(int alg_mod, int iter_count, double obj_value, double inf_pr,
                           double inf_du, double mu, double d_norm, double regularization,
                           double alpha_du, double alpha_pr, int ls_trials, void *user) {
  avoidopt_native *d = (avoidopt_native *)user;
  (void)alg_mod; (void)obj_value; (void)inf_pr; (void)inf_du; (void)mu; (void)d_norm;
  (void)regularization; (void)alpha_du; (void)alpha_pr; (void)ls_trials;
  d->iterations = iter_count;
  return d->stop == NULL || *d->stop == 0; /* false: Ipopt ends with User_Requested_Stop */
}

size_t avoidopt_native_size(void) { return sizeof(avoidopt_native); }
