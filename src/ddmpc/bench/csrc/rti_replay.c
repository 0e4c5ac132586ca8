/* The real-time NMPC's compiled step (ddmpc.control.compiled_step.rti_step and the condensing of
 * ddmpc.control.condensing) written out in C, to replay recorded steps: `ddmpc bench step`'s
 * "C replay", the limit a controller step can reach (no interpreter, no numba dispatch).
 *
 * Statement for statement the numba kernels' arithmetic, in their order, so that with
 * -ffp-contract=off both give the same plans; DAQP is called through the addresses of the
 * installed extension's functions, as the kernel calls it. Built by ddmpc.bench.replay with the
 * machine's C compiler when the benchmark runs; nothing else uses it.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

/* DAQP 0.11.0's DAQPProblem and DAQPResult (types.h, api.h), as compiled_step mirrors them */
typedef struct {
    int n, m, ms;
    double *H, *f, *A, *bupper, *blower;
    int *sense, *break_points;
    int nh, problem_type;
} DaqpProblem;

typedef struct {
    double *x, *lam;
    double fval, soft_slack;
    int exitflag, iter, nodes;
    double solve_time, setup_time;
} DaqpResult;

typedef void (*fn_v_p)(void *);
typedef int (*fn_i_pppi)(void *, void *, void *, int);
typedef int (*fn_i_ipp)(int, void *, void *);
typedef void (*fn_v_pp)(void *, void *);

enum { FN_FREE_WS, FN_FREE_LDP, FN_ALLOC_SETTINGS, FN_SETUP, FN_UPDATE, FN_SOLVE };
enum { OK, MAX_ITER, INFEASIBLE, FAILED };
enum { HAS_MODEL, HAS_GUESS };
#define UPDATE_RINV 1
#define UPDATE_M 2
#define UPDATE_V 4
#define UPDATE_D 8
#define UPDATE_SENSE 16
#define SENSE_SOFT 8
#define TWO_PI (2.0 * M_PI)

static double wrap(double a) { return a - TWO_PI * floor((a + M_PI) / TWO_PI); }
static double dmin(double a, double b) { return a < b ? a : b; }
static double dmax(double a, double b) { return a > b ? a : b; }

/* every buffer of one controller, as CompiledStep holds them */
typedef struct {
    int f, n, m, n_hard, n_twist, n_soft, c, per_circle;
    const int64_t *fns;
    /* condensing workspace */
    double *h, *g, *lbz, *ubz, *lba, *uba, *p_mat, *b2, *d_vec, *f_vec;
    double *g_col, *b_mat, *c_vec, *res, *sw, *swd, *sdwd;
    /* QP */
    double *a_all, *upper, *lower, *x, *lam, setup_time;
    int *sense;
    DaqpProblem prob;
    char *work;              /* DAQPWorkspace, sizeof from Python */
    size_t work_size, work_sense_offset;
    DaqpResult res_s;
    int64_t flags[2];
    double *taken_x, *taken_y;
    /* the RTI's plans */
    double *lin_u, *lin_x, *guess, *trial_u, *trial_x, *cost_x, *out_u, *out_x;
} Step;

#define P3(a, k, i, b) (a)[((k) * 3 + (i)) * 2 + (b)]   /* (f, 3, 2) */

static void linearise(const double *xl, const double *ul, int f, double dt, double inv_l, int rk4,
                      double *g_col, double *b_mat, double *c_vec) {
    for (int k = 0; k < f; k++) {
        double v = 0.5 * (ul[2 * k] + ul[2 * k + 1]);
        double w = (ul[2 * k + 1] - ul[2 * k]) * inv_l;
        double th0 = xl[3 * k + 2], nx, ny;
        if (rk4) {
            double thm = th0 + 0.5 * dt * w, th1 = th0 + dt * w;
            double c0 = cos(th0), cm = cos(thm), c1 = cos(th1), s0 = sin(th0), sm = sin(thm), s1 = sin(th1);
            double kk = dt / 6.0, kv = kk * v;
            double sum_c = c0 + 4.0 * cm + c1, sum_s = s0 + 4.0 * sm + s1;
            nx = xl[3 * k] + kv * sum_c;
            ny = xl[3 * k + 1] + kv * sum_s;
            g_col[2 * k] = -kv * sum_s;
            g_col[2 * k + 1] = kv * sum_c;
            double dsc = -kv * (2.0 * dt * sm + dt * s1), dss = kv * (2.0 * dt * cm + dt * c1);
            P3(b_mat, k, 0, 0) = 0.5 * kk * sum_c - inv_l * dsc;
            P3(b_mat, k, 0, 1) = 0.5 * kk * sum_c + inv_l * dsc;
            P3(b_mat, k, 1, 0) = 0.5 * kk * sum_s - inv_l * dss;
            P3(b_mat, k, 1, 1) = 0.5 * kk * sum_s + inv_l * dss;
        } else {
            double c0 = cos(th0), s0 = sin(th0);
            nx = xl[3 * k] + dt * v * c0;
            ny = xl[3 * k + 1] + dt * v * s0;
            g_col[2 * k] = -dt * v * s0;
            g_col[2 * k + 1] = dt * v * c0;
            P3(b_mat, k, 0, 0) = P3(b_mat, k, 0, 1) = 0.5 * dt * c0;
            P3(b_mat, k, 1, 0) = P3(b_mat, k, 1, 1) = 0.5 * dt * s0;
        }
        P3(b_mat, k, 2, 0) = -dt * inv_l;
        P3(b_mat, k, 2, 1) = dt * inv_l;
        c_vec[3 * k] = nx - xl[3 * (k + 1)];
        c_vec[3 * k + 1] = ny - xl[3 * (k + 1) + 1];
        c_vec[3 * k + 2] = wrap(th0 + dt * w - xl[3 * (k + 1) + 2]);
    }
}

static void condense_into(Step *s, const double *xl, const double *ul, const double *xr, const double *ur,
                          const double *x0, const double *u_prev, const double *q, const double *r,
                          const double *rd, double dt, double inv_l, int rk4, double umax, double rate) {
    int f = s->f, n = s->n;
    double *g_col = s->g_col, *b_mat = s->b_mat, *c_vec = s->c_vec, *res = s->res, *sw = s->sw, *swd = s->swd,
           *sdwd = s->sdwd, *d_vec = s->d_vec, *b2 = s->b2, *p_mat = s->p_mat, *f_vec = s->f_vec, *h = s->h,
           *g = s->g;
    linearise(xl, ul, f, dt, inv_l, rk4, g_col, b_mat, c_vec);
    double dx0 = x0[0] - xl[0], dy0 = x0[1] - xl[1], dth0 = wrap(x0[2] - xl[2]);
    double dx = 0.0, dy = 0.0, cx = 0.0, cy = 0.0, sc = 0.0, dscx = 0.0, dscy = 0.0;
    for (int k = 0; k < f; k++) {
        dx += g_col[2 * k];
        dy += g_col[2 * k + 1];
        d_vec[3 * k] = dx;
        d_vec[3 * k + 1] = dy;
        d_vec[3 * k + 2] = 0.0;
        double b20 = P3(b_mat, k, 2, 0), b21 = P3(b_mat, k, 2, 1);
        b2[2 * k] = b20;
        b2[2 * k + 1] = b21;
        P3(p_mat, k, 0, 0) = P3(b_mat, k, 0, 0) - dx * b20;
        P3(p_mat, k, 0, 1) = P3(b_mat, k, 0, 1) - dx * b21;
        P3(p_mat, k, 1, 0) = P3(b_mat, k, 1, 0) - dy * b20;
        P3(p_mat, k, 1, 1) = P3(b_mat, k, 1, 1) - dy * b21;
        P3(p_mat, k, 2, 0) = b20;
        P3(p_mat, k, 2, 1) = b21;
        double cth = c_vec[3 * k + 2];
        cx += c_vec[3 * k];
        cy += c_vec[3 * k + 1];
        sc += cth;
        dscx += dx * cth;
        dscy += dy * cth;
        double fx = dx0 + dx * dth0 + cx + dx * sc - dscx;
        double fy = dy0 + dy * dth0 + cy + dy * sc - dscy;
        double fth = dth0 + sc;
        f_vec[3 * k] = fx;
        f_vec[3 * k + 1] = fy;
        f_vec[3 * k + 2] = fth;
        res[3 * k] = xl[3 * (k + 1)] - xr[3 * (k + 1)] + fx;
        res[3 * k + 1] = xl[3 * (k + 1) + 1] - xr[3 * (k + 1) + 1] + fy;
        res[3 * k + 2] = wrap(xl[3 * (k + 1) + 2] - xr[3 * (k + 1) + 2]) + fth;
    }
    double acc_w[3] = {0, 0, 0}, acc_wd[3] = {0, 0, 0}, acc_wr[3] = {0, 0, 0}, acc_dwd = 0.0, acc_dwr = 0.0;
    for (int k = f - 1; k >= 0; k--) {
        for (int i = 0; i < 3; i++) {
            double qk = q[3 * k + i];
            acc_w[i] += qk;
            acc_wd[i] += qk * d_vec[3 * k + i];
            acc_dwd += qk * d_vec[3 * k + i] * d_vec[3 * k + i];
            acc_wr[i] += qk * res[3 * k + i];
            acc_dwr += d_vec[3 * k + i] * qk * res[3 * k + i];
            sw[3 * k + i] = acc_w[i];
            swd[3 * k + i] = acc_wd[i];
        }
        sdwd[k] = acc_dwd;
        for (int a = 0; a < 2; a++) {
            double val = b2[2 * k + a] * acc_dwr;
            for (int i = 0; i < 3; i++) val += P3(p_mat, k, i, a) * acc_wr[i];
            g[2 * k + a] = 2.0 * val;
        }
    }
    for (int j = 0; j < f; j++)
        for (int c = j; c < f; c++)
            for (int a = 0; a < 2; a++) {
                double pws = 0.0;
                for (int i = 0; i < 3; i++) pws += P3(p_mat, j, i, a) * swd[3 * c + i];
                for (int b = 0; b < 2; b++) {
                    double val = 0.0, wsp = 0.0;
                    for (int i = 0; i < 3; i++) {
                        val += P3(p_mat, j, i, a) * sw[3 * c + i] * P3(p_mat, c, i, b);
                        wsp += swd[3 * c + i] * P3(p_mat, c, i, b);
                    }
                    val += pws * b2[2 * c + b] + b2[2 * j + a] * wsp + b2[2 * j + a] * b2[2 * c + b] * sdwd[c];
                    h[(2 * j + a) * n + 2 * c + b] = 2.0 * val;
                    h[(2 * c + b) * n + 2 * j + a] = 2.0 * val;
                }
            }
    for (int k = 0; k < f; k++)
        for (int a = 0; a < 2; a++) {
            int ia = 2 * k + a;
            double delta = ul[ia] - (k == 0 ? u_prev[a] : ul[ia - 2]);
            h[ia * n + ia] += 2.0 * (r[ia] + rd[ia]);
            g[ia] += 2.0 * (r[ia] * (ul[ia] - ur[ia]) + rd[ia] * delta);
            if (k + 1 < f) {
                h[ia * n + ia] += 2.0 * rd[ia + 2];
                h[ia * n + ia + 2] -= 2.0 * rd[ia + 2];
                h[(ia + 2) * n + ia] -= 2.0 * rd[ia + 2];
                g[ia] -= 2.0 * rd[ia + 2] * (ul[ia + 2] - ul[ia]);
            }
            s->lbz[ia] = -umax - ul[ia];
            s->ubz[ia] = umax - ul[ia];
            s->lba[ia] = -rate - delta;
            s->uba[ia] = rate - delta;
        }
}

static void predict(const Step *s, const double *z, const double *x0, const double *xl, double *out) {
    int f = s->f;
    out[0] = x0[0];
    out[1] = x0[1];
    out[2] = x0[2];
    double acc0 = 0.0, acc1 = 0.0, acc2 = 0.0, acc_b = 0.0;
    for (int i = 0; i < f; i++) {
        double z0 = z[2 * i], z1 = z[2 * i + 1];
        acc0 += P3(s->p_mat, i, 0, 0) * z0 + P3(s->p_mat, i, 0, 1) * z1;
        acc1 += P3(s->p_mat, i, 1, 0) * z0 + P3(s->p_mat, i, 1, 1) * z1;
        acc2 += P3(s->p_mat, i, 2, 0) * z0 + P3(s->p_mat, i, 2, 1) * z1;
        acc_b += s->b2[2 * i] * z0 + s->b2[2 * i + 1] * z1;
        out[3 * (i + 1)] = xl[3 * (i + 1)] + s->f_vec[3 * i] + acc0 + s->d_vec[3 * i] * acc_b;
        out[3 * (i + 1) + 1] = xl[3 * (i + 1) + 1] + s->f_vec[3 * i + 1] + acc1 + s->d_vec[3 * i + 1] * acc_b;
        out[3 * (i + 1) + 2] = xl[3 * (i + 1) + 2] + s->f_vec[3 * i + 2] + acc2;
    }
}

static void obstacle_rows_into(Step *s, const double *xl, const double *offsets, const double *obstacles, int n_obs,
                               double reach_m, double *rows, double *lb, double separation_cos, double dt) {
    int f = s->f, c = s->c, per_circle = s->per_circle, n = s->n;
    for (int row = 0; row < f * c * per_circle; row++) {
        lb[row] = -1e20;
        for (int col = 0; col < n; col++) rows[row * n + col] = 0.0;
    }
    if (n_obs == 0) return;
    for (int i = 0; i < f; i++) {
        double cs = cos(xl[3 * (i + 1) + 2]), sn = sin(xl[3 * (i + 1) + 2]);
        double t_ahead = (i + 1) * dt;
        for (int m = 0; m < c; m++) {
            double ox = offsets[2 * m], oy = offsets[2 * m + 1];
            double px = xl[3 * (i + 1)] + cs * ox - sn * oy;
            double py = xl[3 * (i + 1) + 1] + sn * ox + cs * oy;
            double jx = -sn * ox - cs * oy, jy = cs * ox - sn * oy;
            int n_taken = 0;
            for (int j = 0; j < per_circle; j++) {
                double best = INFINITY, bx = 0.0, by = 0.0, bd = 0.0, br = 0.0;
                for (int k = 0; k < n_obs; k++) {
                    const double *o = obstacles + 6 * k;
                    double ddx = px - (o[0] + o[3] * t_ahead), ddy = py - (o[1] + o[4] * t_ahead);
                    double radius = o[2] + o[5] * t_ahead;
                    double dist = sqrt(ddx * ddx + ddy * ddy);
                    if (dist - radius >= best) continue;
                    double inv = 1.0 / dmax(dist, 1e-6);
                    int distinct = 1;
                    for (int t = 0; t < n_taken; t++)
                        if (ddx * inv * s->taken_x[t] + ddy * inv * s->taken_y[t] >= separation_cos) {
                            distinct = 0;
                            break;
                        }
                    if (distinct) { best = dist - radius; bx = ddx; by = ddy; bd = dist; br = radius; }
                }
                if (best == INFINITY) break;
                double d = dmax(bd, 1e-6), nx = bx / d, ny = by / d;
                s->taken_x[n_taken] = nx;
                s->taken_y[n_taken] = ny;
                n_taken++;
                double head = nx * (s->d_vec[3 * i] + jx) + ny * (s->d_vec[3 * i + 1] + jy);
                int row = (i * c + m) * per_circle + j;
                for (int jj = 0; jj <= i; jj++)
                    for (int b = 0; b < 2; b++)
                        rows[row * n + 2 * jj + b] = nx * P3(s->p_mat, jj, 0, b) + ny * P3(s->p_mat, jj, 1, b)
                                                     + head * s->b2[2 * jj + b];
                double free_ = nx * s->f_vec[3 * i] + ny * s->f_vec[3 * i + 1] + (nx * jx + ny * jy) * s->f_vec[3 * i + 2];
                if (d - br < reach_m) lb[row] = br - d - free_;
            }
        }
    }
}

static int daqp_setup(Step *s) {
    const int64_t *fns = s->fns;
    ((fn_v_p)(intptr_t)fns[FN_FREE_WS])(s->work);
    ((fn_v_p)(intptr_t)fns[FN_FREE_LDP])(s->work);
    memset(s->work, 0, s->work_size);
    ((fn_v_p)(intptr_t)fns[FN_ALLOC_SETTINGS])(s->work);
    memset(s->sense, 0, sizeof(int) * s->m);
    for (int i = s->m - s->n_soft; i < s->m; i++) s->sense[i] = SENSE_SOFT;
    s->prob.n = s->n;
    s->prob.m = s->m;
    s->prob.ms = s->n;
    s->prob.H = s->h;
    s->prob.f = s->g;
    s->prob.A = s->a_all;
    s->prob.bupper = s->upper;
    s->prob.blower = s->lower;
    s->prob.sense = s->sense;
    int flag = ((fn_i_pppi)(intptr_t)fns[FN_SETUP])(&s->prob, s->work, &s->setup_time, 0);
    if (flag < 0) ((fn_v_p)(intptr_t)fns[FN_ALLOC_SETTINGS])(s->work);
    return flag;
}

static int daqp_solve(Step *s, int *iterations) {
    const int64_t *fns = s->fns;
    *iterations = 0;
    if (s->flags[HAS_MODEL] == 0) {
        if (daqp_setup(s) < 0) {
            memset(s->x, 0, sizeof(double) * s->n);
            return FAILED;
        }
        s->flags[HAS_MODEL] = 1;
    } else {
        int mask = UPDATE_RINV | UPDATE_V | UPDATE_D | UPDATE_SENSE;
        if (s->n_soft) mask |= UPDATE_M;
        s->prob.sense = *(int **)(s->work + s->work_sense_offset);
        ((fn_i_ipp)(intptr_t)fns[FN_UPDATE])(mask, s->work, &s->prob);
    }
    memset(&s->res_s, 0, sizeof(s->res_s));
    s->res_s.x = s->x;
    s->res_s.lam = s->lam;
    ((fn_v_pp)(intptr_t)fns[FN_SOLVE])(&s->res_s, s->work);
    int exitflag = s->res_s.exitflag;
    *iterations = s->res_s.iter;
    if (exitflag == 1 || exitflag == 2)
        for (int i = 0; i < s->n; i++)
            if (!isfinite(s->x[i])) { exitflag = -100; break; }
    if (exitflag == 1 || exitflag == 2) return OK;
    if (exitflag == -4) return MAX_ITER;
    s->flags[HAS_MODEL] = 0;
    return exitflag == -1 ? INFEASIBLE : FAILED;
}

static void rollout(const double *x0, const double *u, int f, double dt, double wheel_base, int rk4, double *out) {
    out[0] = x0[0];
    out[1] = x0[1];
    out[2] = x0[2];
    double s_th = 0.0, s_x = 0.0, s_y = 0.0;
    for (int k = 0; k < f; k++) {
        double v = 0.5 * (u[2 * k] + u[2 * k + 1]);
        double omega = (u[2 * k + 1] - u[2 * k]) / wheel_base;
        double th0 = out[3 * k + 2];
        s_th += dt * omega;
        double th1 = x0[2] + s_th;
        if (rk4) {
            double thm = th0 + 0.5 * dt * omega, kv = dt / 6.0 * v;
            s_x += kv * (cos(th0) + 4.0 * cos(thm) + cos(th1));
            s_y += kv * (sin(th0) + 4.0 * sin(thm) + sin(th1));
        } else {
            s_x += dt * v * cos(th0);
            s_y += dt * v * sin(th0);
        }
        out[3 * (k + 1)] = x0[0] + s_x;
        out[3 * (k + 1) + 1] = x0[1] + s_y;
        out[3 * (k + 1) + 2] = th1;
    }
}

static double nonlinear_cost(Step *s, const double *x0, const double *u, const double *xr, const double *ur,
                             const double *last_u, const double *q, const double *r, const double *rd, double dt,
                             double wheel_base, int rk4) {
    int f = s->f;
    double *sx = s->cost_x;
    rollout(x0, u, f, dt, wheel_base, rk4, sx);
    double state = 0.0, track = 0.0, change = 0.0;
    for (int k = 0; k < f; k++)
        for (int i = 0; i < 3; i++) {
            double e = sx[3 * (k + 1) + i] - xr[3 * (k + 1) + i];
            state += q[3 * k + i] * e * e;
        }
    for (int k = 0; k < f; k++)
        for (int a = 0; a < 2; a++) {
            double d = u[2 * k + a] - ur[2 * k + a];
            track += r[2 * k + a] * d * d;
            double du = u[2 * k + a] - (k == 0 ? last_u[a] : u[2 * (k - 1) + a]);
            change += rd[2 * k + a] * du * du;
        }
    return state + track + change;
}

static void shift_and_rollout(const double *plan, const double *x0, int f, double dt, double inv_l, int rk4,
                              double *out_u, double *out_x) {
    for (int k = 0; k < f - 1; k++) {
        out_u[2 * k] = plan[2 * (k + 1)];
        out_u[2 * k + 1] = plan[2 * (k + 1) + 1];
    }
    out_u[2 * (f - 1)] = plan[2 * (f - 1)];
    out_u[2 * (f - 1) + 1] = plan[2 * (f - 1) + 1];
    double x = x0[0], y = x0[1], th = x0[2];
    out_x[0] = x;
    out_x[1] = y;
    out_x[2] = th;
    for (int k = 0; k < f; k++) {
        double v = 0.5 * (out_u[2 * k] + out_u[2 * k + 1]);
        double w = (out_u[2 * k + 1] - out_u[2 * k]) * inv_l;
        if (rk4) {
            double thm = th + 0.5 * dt * w, th1 = th + dt * w, kv = dt / 6.0 * v;
            x += kv * (cos(th) + 4.0 * cos(thm) + cos(th1));
            y += kv * (sin(th) + 4.0 * sin(thm) + sin(th1));
        } else {
            x += dt * v * cos(th);
            y += dt * v * sin(th);
        }
        th += dt * w;
        out_x[3 * (k + 1)] = x;
        out_x[3 * (k + 1) + 1] = y;
        out_x[3 * (k + 1) + 2] = th;
    }
}

static double max_abs_difference(const double *a, const double *b, int len) {
    double best = 0.0;
    for (int i = 0; i < len; i++) {
        double d = fabs(a[i] - b[i]);
        if (d > best) best = d;
    }
    return best;
}

static int solve_about(Step *s, const double *x0, const double *xl, const double *ul, const double *xr,
                       const double *ur, const double *last_u, const double *q, const double *r, const double *rd,
                       const double *obstacles, int n_obs, const double *offsets, const double *twist_rows,
                       const double *twist_limits, const double *params, const int64_t *iparams, double *out_u,
                       double *out_x, int *iterations) {
    double dt = params[0], inv_l = params[1], umax = params[3], rate = params[4], reach = params[5],
           sep_cos = params[6];
    int rk4 = iparams[0] == 1, n = s->n, n_twist = s->n_twist, n_soft = s->n_soft;
    condense_into(s, xl, ul, xr, ur, x0, last_u, q, r, rd, dt, inv_l, rk4, umax, rate);
    for (int i = 0; i < n; i++) {
        s->upper[i] = s->ubz[i];
        s->lower[i] = s->lbz[i];
        s->upper[n + i] = s->uba[i];
        s->lower[n + i] = s->lba[i];
    }
    for (int j = 0; j < n_twist; j++) {
        double lin = 0.0;
        for (int c = 0; c < n; c++) lin += twist_rows[j * n + c] * ul[c];
        s->upper[2 * n + j] = twist_limits[2 * j + 1] - lin;   /* (n_twist, 2): [lowest, highest] */
        s->lower[2 * n + j] = twist_limits[2 * j] - lin;
    }
    if (n_soft) {
        int m_hard = n + n_twist;
        obstacle_rows_into(s, xl, offsets, obstacles, n_obs, reach, s->a_all + (size_t)m_hard * n,
                           s->lower + n + m_hard, sep_cos, dt);
    }
    int status = daqp_solve(s, iterations);
    predict(s, s->x, x0, xl, out_x);
    for (int k = 0; k < s->f; k++) {
        out_u[2 * k] = ul[2 * k] + s->x[2 * k];
        out_u[2 * k + 1] = ul[2 * k + 1] + s->x[2 * k + 1];
    }
    return status;
}

static int rti_step(Step *s, const double *x0, const double *xr, const double *ur, const double *last_u,
                    const double *q, const double *r, const double *rd, const double *obstacles, int n_obs,
                    const double *offsets, const double *twist_rows, const double *twist_limits,
                    const double *params, const int64_t *iparams, int *iterations) {
    double dt = params[0], wheel_base = params[2], umax = params[3], step_tol = params[7];
    int rk4 = iparams[0] == 1, rti = iparams[3] == 1, max_extra = (int)iparams[4], f = s->f;
    if (!rti) {
        memcpy(s->lin_x, xr, sizeof(double) * 3 * (f + 1));
        memcpy(s->lin_u, ur, sizeof(double) * 2 * f);
    } else {
        if (s->flags[HAS_GUESS] == 0)
            for (int k = 0; k < f; k++) {
                int src = k == 0 ? 0 : k - 1;
                for (int a = 0; a < 2; a++) s->guess[2 * k + a] = dmin(dmax(ur[2 * src + a], -umax), umax);
            }
        shift_and_rollout(s->guess, x0, f, dt, params[1], rk4, s->lin_u, s->lin_x);
    }
    int status = solve_about(s, x0, s->lin_x, s->lin_u, xr, ur, last_u, q, r, rd, obstacles, n_obs, offsets,
                             twist_rows, twist_limits, params, iparams, s->out_u, s->out_x, iterations);
    if (rti) {
        double cost = 0.0;
        int have_cost = 0;
        for (int e = 0; e < max_extra; e++) {
            if (status == INFEASIBLE || status == FAILED || max_abs_difference(s->out_u, s->lin_u, 2 * f) < step_tol)
                break;
            if (!have_cost) {
                cost = nonlinear_cost(s, x0, s->out_u, xr, ur, last_u, q, r, rd, dt, wheel_base, rk4);
                have_cost = 1;
            }
            memcpy(s->lin_u, s->out_u, sizeof(double) * 2 * f);
            rollout(x0, s->lin_u, f, dt, wheel_base, rk4, s->lin_x);
            int t_iter;
            int t_status = solve_about(s, x0, s->lin_x, s->lin_u, xr, ur, last_u, q, r, rd, obstacles, n_obs,
                                       offsets, twist_rows, twist_limits, params, iparams, s->trial_u, s->trial_x,
                                       &t_iter);
            *iterations += t_iter;
            if (t_status == INFEASIBLE || t_status == FAILED) break;
            double t_cost = nonlinear_cost(s, x0, s->trial_u, xr, ur, last_u, q, r, rd, dt, wheel_base, rk4);
            if (t_cost >= cost) break;
            memcpy(s->out_u, s->trial_u, sizeof(double) * 2 * f);
            memcpy(s->out_x, s->trial_x, sizeof(double) * 3 * (f + 1));
            status = t_status;
            cost = t_cost;
        }
        if (status == INFEASIBLE || status == FAILED)
            s->flags[HAS_GUESS] = 0;
        else {
            memcpy(s->guess, s->out_u, sizeof(double) * 2 * f);
            s->flags[HAS_GUESS] = 1;
        }
    }
    return status;
}

/* Replay `steps` recorded steps of one controller (horizon f) and time each.
 *
 * Per step k: x0 (3), xr ((f+1) x 3), ur (f x 2), last_u (2), q (f x 3), r and rd (f x 2), the
 * obstacles (n_obs[k] rows of 6, at most max_obs), and what the recorded step found in the
 * controller before it ran: flags_in (2: a DAQP model set up, an RTI plan held) and guess_in
 * (f x 2); the DAQP model itself (its warm start) is this replay's own, carried from step to step
 * as the kernel carries its own. Fixed: hard_rows (n_hard x 2f: rate rows, then twist rows),
 * offsets (c x 2), twist_rows (n_twist x 2f), twist_limits, params (8), iparams (5), DAQP's
 * function addresses (6), its workspace's size and the offset of its `sense` pointer. `buf`
 * (doubles), `ibuf` (ints, m of them) and `work` (work_size bytes, 8-byte aligned) are zeroed
 * scratch that ddmpc.bench.replay sizes. Writes each step's plan (f x 2), status,
 * QP iterations and time (s). Returns 0.
 */

int replay(int steps, int f, int n_hard, int n_twist, int n_soft, int c, int per_circle, const double *hard_rows,
           const double *x0, const double *xr, const double *ur, const double *last_u, const double *q,
           const double *r, const double *rd, const int *n_obs, const double *obstacles, int max_obs,
           const int64_t *flags_in, const double *guess_in, const double *offsets, const double *twist_rows,
           const double *twist_limits, const double *params, const int64_t *iparams, const int64_t *fns,
           long work_size, long work_sense_offset, double *buf, int *ibuf, char *work, double *plans,
           int *statuses, int *iterations, double *times_s) {
    Step s;
    memset(&s, 0, sizeof(s));
    int n = 2 * f, m = n + n_hard + n_soft;
    s.f = f; s.n = n; s.m = m; s.n_hard = n_hard; s.n_twist = n_twist; s.n_soft = n_soft; s.c = c;
    s.per_circle = per_circle; s.fns = fns; s.work = work; s.work_size = (size_t)work_size;
    s.work_sense_offset = (size_t)work_sense_offset;
    double *p = buf;
#define TAKE(ptr, count) do { (ptr) = p; p += (count); } while (0)
    TAKE(s.h, n * n); TAKE(s.g, n); TAKE(s.lbz, n); TAKE(s.ubz, n); TAKE(s.lba, n); TAKE(s.uba, n);
    TAKE(s.p_mat, 6 * f); TAKE(s.b2, 2 * f); TAKE(s.d_vec, 3 * f); TAKE(s.f_vec, 3 * f);
    TAKE(s.g_col, 2 * f); TAKE(s.b_mat, 6 * f); TAKE(s.c_vec, 3 * f); TAKE(s.res, 3 * f); TAKE(s.sw, 3 * f);
    TAKE(s.swd, 3 * f); TAKE(s.sdwd, f);
    TAKE(s.a_all, (n_hard + n_soft) * n); TAKE(s.upper, m); TAKE(s.lower, m); TAKE(s.x, n); TAKE(s.lam, m);
    TAKE(s.taken_x, per_circle); TAKE(s.taken_y, per_circle);
    TAKE(s.lin_u, 2 * f); TAKE(s.lin_x, 3 * (f + 1)); TAKE(s.guess, 2 * f); TAKE(s.trial_u, 2 * f);
    TAKE(s.trial_x, 3 * (f + 1)); TAKE(s.cost_x, 3 * (f + 1)); TAKE(s.out_u, 2 * f); TAKE(s.out_x, 3 * (f + 1));
#undef TAKE
    s.sense = ibuf;
    memcpy(s.a_all, hard_rows, sizeof(double) * n_hard * n);
    for (int i = 0; i < m; i++) s.upper[i] = 1e20;
    for (int k = 0; k < steps; k++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        /* what the recorded step found: the controller may reset its warm starts between steps
           (a new goal, a failed QP) or hold its plan back (the preparation phase) */
        if (flags_in[2 * k + HAS_MODEL] == 0) s.flags[HAS_MODEL] = 0;
        s.flags[HAS_GUESS] = flags_in[2 * k + HAS_GUESS];
        if (s.flags[HAS_GUESS]) memcpy(s.guess, guess_in + (size_t)k * 2 * f, sizeof(double) * 2 * f);
        int it = 0;
        statuses[k] = rti_step(&s, x0 + 3 * k, xr + (size_t)k * 3 * (f + 1), ur + (size_t)k * 2 * f, last_u + 2 * k,
                               q + (size_t)k * 3 * f, r + (size_t)k * 2 * f, rd + (size_t)k * 2 * f,
                               obstacles + (size_t)k * 6 * max_obs, n_obs[k], offsets, twist_rows, twist_limits,
                               params, iparams, &it);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        iterations[k] = it;
        times_s[k] = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        memcpy(plans + (size_t)k * 2 * f, s.out_u, sizeof(double) * 2 * f);
    }
    ((fn_v_p)(intptr_t)fns[FN_FREE_WS])(s.work);
    ((fn_v_p)(intptr_t)fns[FN_FREE_LDP])(s.work);
    return 0;
}
