/*
 * hmmapf_native: the weighting function of the annealed particle filter in C.
 *
 * A port of the numpy implementation in hmmapf_ros/likelihood/ (Eqs. 8 and 9 of Darby, Li &
 * Costen 2008), with the forward kinematics of hmmapf_ros/body/kinematics.py and the
 * self-intersection test of hmmapf_ros/body/limits.py. See those modules' docstrings for the
 * model; this file reads the same samples and agrees with them to rounding (the tests hold the
 * two to 1e-9), and it adds nothing of its own. Where it departs from their operation order it
 * is for speed and says so: samples are stepped along lines of the quad (quad_line), lookups of
 * cones that lie wholly in the padded map skip the clipping, and the sums run in two halves.
 *
 * Why C: at the paper's 40 particles the numpy version spends its time in per-call overhead of
 * some two hundred small array operations per camera; one pass over each particle here does the
 * same work in a few microseconds. It is called through ctypes, which releases the GIL for the
 * call, so the tracker node's evidence threads run meanwhile.
 *
 * No allocation, no global state, no I/O: every function is re-entrant.
 */

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

#define N_DOF 31
#define N_CONES 10
#define N_LENGTHS 18
#define MIN_DEPTH_M 1e-6
#define END_ON_TOL 1e-12
#define FAR_PX (-1.0e7)
#define MAX_TRANSLATION_M 1.0e4
#define TWO_PI 6.283185307179586
#define N_AXIS_SAMPLES 11
#define FISHEYE_MIN_R 1e-12         /* camera/model.py _FISHEYE_MIN_R */

/* Keep in step with hmmapf_ros/native.py. */
#define HMMAPF_NATIVE_ABI 7

typedef struct {
    double lengths_m[N_LENGTHS];
    double cone_axis_lengths_m[N_CONES];
    double radii_m[N_CONES][2];   /* proximal, distal */
    double scales[N_CONES][2];    /* x, y of the cross-section */
} hm_body;

typedef struct {
    double R_world_cam[9];        /* row-major; columns are the camera axes in the world */
    double t_world_cam[3];
    double K[9];
    double D[8];
    int32_t n_distortion;         /* 5 plumb_bob, 8 rational_polynomial, 4 equidistant */
    int32_t width;
    int32_t height;
    int32_t reserved;
    double g_z;                   /* foreground fraction of the silhouette map */
    const uint8_t *silhouette;    /* (H + 2) x (W + 2): levels of FG, padded with 0 */
    const uint8_t *edges;         /* (H + 2) x (W + 2): levels of E, padded with 0 */
} hm_camera;

typedef struct {
    int32_t n_axial;              /* silhouette samples per cone along the axis */
    int32_t n_across;             /* ... and across it (an n_axial x n_across grid) */
    int32_t n_edge;               /* edge samples on each of the two long sides */
    int32_t use_edges;
    int32_t bilinear;             /* 0: nearest pixel */
    int32_t union_g_x;            /* g_x_method == 'union' */
    int32_t divide;               /* ratio_mode == 'divide' */
    int32_t use_limits;
    int32_t reject_self_intersection;
    int32_t reserved;
    double gamma;
    const double *axial;          /* (n_axial,) fractions a along the axis */
    const double *across;         /* (n_across,) fractions b across it */
    const double *edge_axial;     /* (n_edge,) fractions a of the edge samples on each side */
    const double *value_of_level; /* (256,) V = q / 255 of a map level q */
    const double *cost_of_level;  /* (256,) (1 - q / 255)^2 */
    double lower[N_DOF];
    double upper[N_DOF];
} hm_settings;

int hmmapf_native_abi(void) { return HMMAPF_NATIVE_ABI; }

/* ------------------------------------------------------------------ small matrix helpers */

static void mat_mul(const double *a, const double *b, double *out)
{
    double r[9];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            r[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
    memcpy(out, r, sizeof r);
}

/* E(ax, ay, az) = Rz(az) Rx(ax) Ry(ay) (kinematics.euler_zxy). */
static void euler_zxy(double ax, double ay, double az, double *out)
{
    double cx = cos(ax), sx = sin(ax), cy = cos(ay), sy = sin(ay), cz = cos(az), sz = sin(az);
    out[0] = cz * cy - sz * sx * sy;
    out[1] = -sz * cx;
    out[2] = cz * sy + sz * sx * cy;
    out[3] = sz * cy + cz * sx * sy;
    out[4] = cz * cx;
    out[5] = sz * sy - cz * sx * cy;
    out[6] = -cx * sy;
    out[7] = sx;
    out[8] = cx * cy;
}

/* E(ax, ay, az)^T (kinematics._euler_zxy_transposed). */
static void euler_zxy_t(double ax, double ay, double az, double *out)
{
    double cx = cos(ax), sx = sin(ax), cy = cos(ay), sy = sin(ay), cz = cos(az), sz = sin(az);
    double sxsy = sx * sy, sxcy = sx * cy;
    out[0] = cz * cy - sz * sxsy;
    out[3] = -sz * cx;
    out[6] = cz * sy + sz * sxcy;
    out[1] = sz * cy + cz * sxsy;
    out[4] = cz * cx;
    out[7] = sz * sy - cz * sxcy;
    out[2] = -cx * sy;
    out[5] = sx;
    out[8] = cx * cy;
}

/* Ry(ay)^T, the hinge joints. */
static void ry_t(double ay, double *out)
{
    double c = cos(ay), s = sin(ay);
    out[0] = c;   out[1] = 0.0; out[2] = -s;
    out[3] = 0.0; out[4] = 1.0; out[5] = 0.0;
    out[6] = s;   out[7] = 0.0; out[8] = c;
}

/* parent @ offset @ local, in that order (as the numpy code multiplies). */
static void chain(const double *parent, const double *offset, const double *local, double *out)
{
    double tmp[9];
    mat_mul(parent, offset, tmp);
    mat_mul(tmp, local, out);
}

/* t_out = t + k * column c of R. */
static void along(const double *t, double k, const double *R, int c, double *out)
{
    for (int i = 0; i < 3; ++i)
        out[i] = t[i] + k * R[3 * i + c];
}

static const double Y_ROT_180[9] = {-1, 0, 0, 0, 1, 0, 0, 0, -1};
static const double X_ROT_180[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1};
static const double X_ROT_90[9] = {1, 0, 0, 0, 0, 1, 0, -1, 0};
static const double X_ROT_270[9] = {1, 0, 0, 0, 0, -1, 0, 1, 0};
static const double Z_ROT_180[9] = {-1, 0, 0, 0, -1, 0, 0, 0, 1};
static const double Y_ROT_90[9] = {0, 0, -1, 0, 1, 0, 1, 0, 0};

/* The cone frames of one pose (kinematics.forward_kinematics): R (10 x 9), t (10 x 3). */
static void cone_frames(const double *q, const double *L, double R[N_CONES][9],
                        double t[N_CONES][3])
{
    double shoulder_offset[9], tmp[9], local[9];
    mat_mul(X_ROT_90, Z_ROT_180, tmp);
    mat_mul(tmp, Y_ROT_90, shoulder_offset);

    double *R_p = R[0], *R_lthigh = R[1], *R_lcalf = R[2], *R_rthigh = R[3], *R_rcalf = R[4];
    double *R_lua = R[5], *R_lfa = R[6], *R_rua = R[7], *R_rfa = R[8], *R_head = R[9];
    double R_thorax[9], R_lclav[9], R_rclav[9];

    euler_zxy(q[0], q[1], q[2], R_p);
    memcpy(t[0], q + 3, 3 * sizeof(double));

    euler_zxy_t(q[6], q[7], q[8], local);
    chain(R_p, Y_ROT_180, local, R_lthigh);
    along(t[0], L[1], R_p, 1, t[1]);                       /* left hip */
    ry_t(q[9], local);
    mat_mul(R_lthigh, local, R_lcalf);
    along(t[1], L[2], R_lthigh, 2, t[2]);                  /* left knee */

    euler_zxy_t(q[10], q[11], q[12], local);
    chain(R_p, Y_ROT_180, local, R_rthigh);
    along(t[0], -L[5], R_p, 1, t[3]);                      /* right hip */
    ry_t(q[13], local);
    mat_mul(R_rthigh, local, R_rcalf);
    along(t[3], L[6], R_rthigh, 2, t[4]);                  /* right knee */

    euler_zxy_t(0.0, q[26], q[27], local);
    chain(R_p, X_ROT_180, local, R_thorax);
    along(t[0], -L[0], R_thorax, 2, t[9]);                 /* thorax: the head cone's origin */

    euler_zxy_t(q[14], q[15], 0.0, local);
    chain(R_thorax, X_ROT_90, local, R_lclav);
    along(t[9], -L[9], R_lclav, 2, t[5]);                  /* left shoulder */
    euler_zxy_t(q[16], q[17], q[18], local);
    chain(R_lclav, shoulder_offset, local, R_lua);
    along(t[5], -L[10], R_lua, 2, t[6]);                   /* left elbow */
    ry_t(q[19], local);
    mat_mul(R_lua, local, R_lfa);

    euler_zxy_t(q[20], q[21], 0.0, local);
    chain(R_thorax, X_ROT_270, local, R_rclav);
    along(t[9], -L[13], R_rclav, 2, t[7]);                 /* right shoulder */
    euler_zxy_t(q[22], q[23], q[24], local);
    chain(R_rclav, shoulder_offset, local, R_rua);
    along(t[7], -L[14], R_rua, 2, t[8]);                   /* right elbow */
    ry_t(q[25], local);
    mat_mul(R_rua, local, R_rfa);

    euler_zxy_t(q[28], q[29], q[30], local);
    chain(R_thorax, X_ROT_180, local, R_head);
}

/* Cone frames of n poses: R_out (n, 10, 3, 3), t_out (n, 10, 3). For the agreement tests. */
void hmmapf_cone_frames(int64_t n, const double *q, const hm_body *body, double *R_out,
                        double *t_out)
{
    for (int64_t i = 0; i < n; ++i)
        cone_frames(q + i * N_DOF, body->lengths_m, (double (*)[9])(R_out + i * N_CONES * 9),
                    (double (*)[3])(t_out + i * N_CONES * 3));
}

/* The 15 virtual markers of n poses (kinematics.forward_kinematics, MARKER_NAMES order):
 * markers_out (n, 15, 3). */
void hmmapf_markers(int64_t n, const double *q, const hm_body *body, double *markers_out)
{
    const double *L = body->lengths_m;
    for (int64_t i = 0; i < n; ++i) {
        double R[N_CONES][9], t[N_CONES][3], torso_top[3];
        double (*m)[3] = (double (*)[3])(markers_out + i * 15 * 3);
        cone_frames(q + i * N_DOF, L, R, t);
        along(t[0], L[0], R[0], 2, torso_top);
        for (int k = 0; k < 3; ++k)
            m[0][k] = 0.5 * (torso_top[k] + t[9][k]);
        memcpy(m[1], t[0], sizeof m[1]);
        memcpy(m[2], t[5], sizeof m[2]);                  /* left shoulder, elbow, wrist */
        memcpy(m[3], t[6], sizeof m[3]);
        along(t[6], -L[11], R[6], 2, m[4]);
        memcpy(m[5], t[7], sizeof m[5]);                  /* right shoulder, elbow, wrist */
        memcpy(m[6], t[8], sizeof m[6]);
        along(t[8], -L[15], R[8], 2, m[7]);
        memcpy(m[8], t[1], sizeof m[8]);                  /* left hip, knee, ankle */
        memcpy(m[9], t[2], sizeof m[9]);
        along(t[2], L[3], R[2], 2, m[10]);
        memcpy(m[11], t[3], sizeof m[11]);                /* right hip, knee, ankle */
        memcpy(m[12], t[4], sizeof m[12]);
        along(t[4], L[7], R[4], 2, m[13]);
        along(t[9], L[17], R[9], 2, m[14]);               /* head top */
    }
}

/* ------------------------------------------------------------------ rejection tests */

/* numpy.mod for a positive divisor: the result has the divisor's sign. */
static double py_mod(double a, double b)
{
    double m = fmod(a, b);
    if (m != 0.0) {
        if ((b < 0.0) != (m < 0.0))
            m += b;
    } else {
        m = copysign(0.0, b);
    }
    return m;
}

/* JointLimits.contains for one pose. */
static int within_limits(const double *q, const double *lower, const double *upper)
{
    for (int i = 0; i < N_DOF; ++i) {
        if (i >= 3 && i <= 5) {
            if (!(q[i] >= lower[i] && q[i] <= upper[i]))
                return 0;
            continue;
        }
        double width = upper[i] - lower[i];
        int unlimited = !isfinite(width) || width >= TWO_PI;
        if (unlimited)
            continue;
        if (!(py_mod(q[i] - lower[i], TWO_PI) <= width))
            return 0;
    }
    return 1;
}

/* limits._axis_inside_cone: does a sphere along cone a's axis reach into cone b? */
static int axis_inside_cone(const double R[N_CONES][9], const double t[N_CONES][3],
                            const hm_body *body, int a, int b)
{
    const double *Ra = R[a], *ta = t[a], *Rb = R[b], *tb = t[b];
    double len_a = body->cone_axis_lengths_m[a], len_b = body->cone_axis_lengths_m[b];
    double min_scale = fmin(body->scales[a][0], body->scales[a][1]);
    double ra0 = body->radii_m[a][0], ra1 = body->radii_m[a][1];
    double rb0 = body->radii_m[b][0], rb1 = body->radii_m[b][1];
    for (int k = 0; k < N_AXIS_SAMPLES; ++k) {
        double s = (k == N_AXIS_SAMPLES - 1) ? 1.0 : k * (1.0 / (N_AXIS_SAMPLES - 1));
        double sl = s * len_a;
        double c[3];
        for (int i = 0; i < 3; ++i)
            c[i] = ta[i] + sl * Ra[3 * i + 2] - tb[i];
        double rho = (ra0 + s * (ra1 - ra0)) * min_scale;
        double local[3];
        for (int j = 0; j < 3; ++j)
            local[j] = Rb[j] * c[0] + Rb[3 + j] * c[1] + Rb[6 + j] * c[2];
        double s_b = local[2] / len_b;
        if (!(s_b >= 0.0 && s_b <= 1.0))
            continue;
        double r_b = rb0 + s_b * (rb1 - rb0);
        double ax = r_b * body->scales[b][0] + rho;
        double ay = r_b * body->scales[b][1] + rho;
        double x = local[0] / ax, y = local[1] / ay;
        if (x * x + y * y < 1.0)
            return 1;
    }
    return 0;
}

static int self_intersecting(const double R[N_CONES][9], const double t[N_CONES][3],
                             const hm_body *body)
{
    /* limits.INTERSECTION_PAIRS: forearms vs torso, calf vs calf. */
    return axis_inside_cone(R, t, body, 6, 0) || axis_inside_cone(R, t, body, 8, 0) ||
           axis_inside_cone(R, t, body, 2, 4);
}

/* ------------------------------------------------------------------ projection */

/*
 * likelihood._project_quads for one pose: quad corners (10 x 4 x 2) and visibility.
 *
 * For speed it runs in two passes, the 40 corners in the optical frame, then their projection
 * (Camera.project_xyz) in one branch-free loop that the compiler can vectorise; and the
 * corners t -+ r side, far -+ r side are moved to the optical frame as R^T t - R^T eye
 * -+ r R^T side (three rotations a cone instead of four), equal to rounding.
 */
static void project_quads(const double R[N_CONES][9], const double t[N_CONES][3],
                          const hm_body *body, const hm_camera *cam, double quads[N_CONES][4][2],
                          int visible[N_CONES])
{
    const double *eye = cam->t_world_cam, *Rc = cam->R_world_cam;
    double eye_cam[3];
    for (int j = 0; j < 3; ++j)
        eye_cam[j] = Rc[j] * eye[0] + Rc[3 + j] * eye[1] + Rc[6 + j] * eye[2];
    /* The line of sight to each axis mid-point in the cone frame, cross-section rescaled;
     * cone by cone in separate loops, so that the divisions and square roots of different
     * cones overlap. */
    double sight_x[N_CONES], sight_y[N_CONES], ux[N_CONES], uy[N_CONES];
    for (int c = 0; c < N_CONES; ++c) {
        const double *Rk = R[c], *tk = t[c];
        double d0 = tk[0] - eye[0], d1 = tk[1] - eye[1], d2 = tk[2] - eye[2];
        sight_x[c] = (Rk[0] * d0 + Rk[3] * d1 + Rk[6] * d2) / body->scales[c][0];
        sight_y[c] = (Rk[1] * d0 + Rk[4] * d1 + Rk[7] * d2) / body->scales[c][1];
    }
    for (int c = 0; c < N_CONES; ++c) {
        double dx = sight_x[c], dy = sight_y[c];
        double norm = sqrt(dx * dx + dy * dy);   /* np.hypot to rounding */
        int end_on = !(norm > END_ON_TOL);
        double safe = end_on ? 1.0 : norm;
        ux[c] = end_on ? 1.0 : -dy / safe;
        uy[c] = end_on ? 0.0 : dx / safe;
    }
    double px[4 * N_CONES], py[4 * N_CONES], pz[4 * N_CONES];
    for (int c = 0; c < N_CONES; ++c) {
        const double *Rk = R[c], *tk = t[c];
        double sx = body->scales[c][0], sy = body->scales[c][1];
        double len = body->cone_axis_lengths_m[c];
        double far[3];
        for (int i = 0; i < 3; ++i)
            far[i] = tk[i] + Rk[3 * i + 2] * len;
        double side[3], side_cam[3], t_cam[3], far_cam[3];
        for (int i = 0; i < 3; ++i)
            side[i] = Rk[3 * i] * sx * ux[c] + Rk[3 * i + 1] * sy * uy[c];
        for (int i = 0; i < 3; ++i) {
            side_cam[i] = Rc[i] * side[0] + Rc[3 + i] * side[1] + Rc[6 + i] * side[2];
            t_cam[i] = Rc[i] * tk[0] + Rc[3 + i] * tk[1] + Rc[6 + i] * tk[2] - eye_cam[i];
            far_cam[i] = Rc[i] * far[0] + Rc[3 + i] * far[1] + Rc[6 + i] * far[2] - eye_cam[i];
        }
        double r_prox = body->radii_m[c][0], r_dist = body->radii_m[c][1];
        double *x = px + 4 * c, *y = py + 4 * c, *z = pz + 4 * c;
        x[0] = t_cam[0] - side_cam[0] * r_prox;
        y[0] = t_cam[1] - side_cam[1] * r_prox;
        z[0] = t_cam[2] - side_cam[2] * r_prox;
        x[1] = far_cam[0] - side_cam[0] * r_dist;
        y[1] = far_cam[1] - side_cam[1] * r_dist;
        z[1] = far_cam[2] - side_cam[2] * r_dist;
        x[2] = far_cam[0] + side_cam[0] * r_dist;
        y[2] = far_cam[1] + side_cam[1] * r_dist;
        z[2] = far_cam[2] + side_cam[2] * r_dist;
        x[3] = t_cam[0] + side_cam[0] * r_prox;
        y[3] = t_cam[1] + side_cam[1] * r_prox;
        z[3] = t_cam[2] + side_cam[2] * r_prox;
    }
    const double *dd = cam->D, *k = cam->K;
    const int rational = cam->n_distortion == 8, fisheye = cam->n_distortion == 4;
    const int skew = k[1] != 0.0;
    double u_out[4 * N_CONES], v_out[4 * N_CONES];
    int ok[4 * N_CONES];
    for (int j = 0; j < 4 * N_CONES; ++j) {
        int front = pz[j] > MIN_DEPTH_M;
        double inv_z = 1.0 / (front ? pz[j] : 1.0);
        double x = px[j] * inv_z, y = py[j] * inv_z;
        double xd, yd;
        if (fisheye) {
            /* Camera._fisheye_distort: theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8). */
            double r = sqrt(x * x + y * y), theta = atan(r), t2 = theta * theta;
            double theta_d = (((t2 * dd[3] + dd[2]) * t2 + dd[1]) * t2 + dd[0]) * t2 + 1.0;
            theta_d *= theta;
            double factor = r > FISHEYE_MIN_R ? theta_d / r : 1.0;
            xd = x * factor;
            yd = y * factor;
        } else {
            double xx = x * x, yy = y * y, r2 = xx + yy;
            double radial = ((r2 * dd[4] + dd[1]) * r2 + dd[0]) * r2 + 1.0;
            if (rational)
                radial /= ((r2 * dd[7] + dd[6]) * r2 + dd[5]) * r2 + 1.0;
            double xy2 = x * y * 2.0;
            xd = x * radial + dd[2] * xy2 + (xx * 2.0 + r2) * dd[3];
            yd = y * radial + dd[3] * xy2 + (yy * 2.0 + r2) * dd[2];
        }
        double u = xd * k[0] + k[2];
        if (skew)
            u += k[1] * yd;
        double v = yd * k[4] + k[5];
        u_out[j] = u;
        v_out[j] = v;
        ok[j] = front & (fabs(u) <= DBL_MAX) & (fabs(v) <= DBL_MAX);
    }
    for (int c = 0; c < N_CONES; ++c) {
        visible[c] = ok[4 * c] & ok[4 * c + 1] & ok[4 * c + 2] & ok[4 * c + 3];
        for (int j = 0; j < 4; ++j) {
            quads[c][j][0] = visible[c] ? u_out[4 * c + j] : FAR_PX;
            quads[c][j][1] = visible[c] ? v_out[4 * c + j] : FAR_PX;
        }
    }
}

/*
 * Forward kinematics and the quads of every cone in one camera for n poses
 * (likelihood.cone_quads): quads_out (n, 10, 4, 2) pixels, FAR_PX where a cone is not visible
 * (cone_quads has NaN only at the corners behind the camera), visible_out (n, 10).
 */
void hmmapf_cone_quads(int64_t n, const double *q, const hm_body *body, const hm_camera *cam,
                       double *quads_out, uint8_t *visible_out)
{
    for (int64_t i = 0; i < n; ++i) {
        double R[N_CONES][9], t[N_CONES][3];
        int visible[N_CONES];
        cone_frames(q + i * N_DOF, body->lengths_m, R, t);
        project_quads(R, t, body, cam, (double (*)[4][2])(quads_out + i * N_CONES * 8),
                      visible);
        for (int c = 0; c < N_CONES; ++c)
            visible_out[i * N_CONES + c] = (uint8_t)visible[c];
    }
}

/* ------------------------------------------------------------------ map lookups */

static inline double clip(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* likelihood._nearest for one sample (coordinates already shifted by 1.5). */
static inline double nearest_cost(const uint8_t *padded, const double *cost_of_level, int width,
                                  int height, double u, double v)
{
    intptr_t col = (intptr_t)clip(u, 0.0, width + 1.0);
    intptr_t row = (intptr_t)clip(v, 0.0, height + 1.0);
    return cost_of_level[padded[row * (width + 2) + col]];
}

/* Whether a (shifted) nearest-pixel sample's pixel lies in the image (likelihood._nearest). */
static inline int nearest_inside(int width, int height, double u, double v)
{
    intptr_t col = (intptr_t)clip(u, 0.0, width + 1.0);
    intptr_t row = (intptr_t)clip(v, 0.0, height + 1.0);
    return col >= 1 && col <= width && row >= 1 && row <= height;
}

/* likelihood._bilinear_cost for one sample: (1 - V)^2 of the bilinearly read map. */
static double bilinear_cost(const uint8_t *padded, const double *value_of_level, int width,
                            int height, double u, double v, int *inside)
{
    *inside = u >= -0.5 && u < width - 0.5 && v >= -0.5 && v < height - 0.5;
    intptr_t stride = width + 2;
    double uc = clip(u, -1.0, width), vc = clip(v, -1.0, height);
    double u0 = floor(uc), v0 = floor(vc);
    double fu = uc - u0, fv = vc - v0;
    intptr_t i00 = (intptr_t)((v0 + 1.0) * stride + (u0 + 1.0));
    intptr_t du = u0 < width, dv = (v0 < height) * stride;
    double m00 = value_of_level[padded[i00]], m01 = value_of_level[padded[i00 + du]];
    double m10 = value_of_level[padded[i00 + dv]];
    double m11 = value_of_level[padded[i00 + dv + du]];
    double value = (1 - fv) * ((1 - fu) * m00 + fu * m01) + fv * ((1 - fu) * m10 + fu * m11);
    return (1.0 - value) * (1.0 - value);
}

/* likelihood._inside_quads for one point and one quad. */
static int inside_quad(double u, double v, const double q[4][2])
{
    int all_pos = 1, all_neg = 1;
    for (int k = 0; k < 4; ++k) {
        double x0 = q[k][0], y0 = q[k][1];
        double x1 = q[(k + 1) % 4][0], y1 = q[(k + 1) % 4][1];
        double cross = (x1 - x0) * (v - y0) - (y1 - y0) * (u - x0);
        all_pos &= cross >= 0;
        all_neg &= cross <= 0;
    }
    return all_pos || all_neg;
}

static double quad_area(const double q[4][2])
{
    double d1x = q[2][0] - q[0][0], d1y = q[2][1] - q[0][1];
    double d2x = q[3][0] - q[1][0], d2y = q[3][1] - q[1][1];
    return 0.5 * fabs(d1x * d2y - d1y * d2x);
}

/* The corners of a quad, shifted, coordinate by coordinate: xs[4], ys[4]. */
static inline void shifted_corners(const double q[4][2], double shift, double *xs, double *ys)
{
    for (int k = 0; k < 4; ++k) {
        xs[k] = q[k][0] + shift;
        ys[k] = q[k][1] + shift;
    }
}

/* ------------------------------------------------------------------ the weighting function */

/* Eq. 9's W (likelihood.foreground_ratio_factor). */
static double ratio_factor(double g_z, double g_x, double gamma)
{
    if (gamma == 0.0)
        return 1.0;
    double top = fmax(g_z, g_x);
    double ratio = top > 0.0 ? fabs(g_z - g_x) / top : 0.0;
    return pow(clip(1.0 - ratio, 0.0, 1.0), gamma);
}

/*
 * The samples of one line of a quad: the points S + a_i D for the fractions a_i. A point of
 * the quad at fractions (a, b) is the bilinear blend of its corners,
 *     (1 - a)(1 - b) P0 + a (1 - b) P1 + a b P2 + (1 - a) b P3,
 * which for a fixed b is S + a D with S = (1 - b) P0 + b P3 and D = (1 - b)(P1 - P0) +
 * b (P2 - P3): the same points (to rounding) for two multiply-adds each.
 */
typedef struct {
    double sx, sy, dx, dy;
} hm_line;

static inline hm_line quad_line(const double *xs, const double *ys, double b)
{
    hm_line l;
    l.sx = (1.0 - b) * xs[0] + b * xs[3];
    l.sy = (1.0 - b) * ys[0] + b * ys[3];
    l.dx = (1.0 - b) * (xs[1] - xs[0]) + b * (xs[2] - xs[3]);
    l.dy = (1.0 - b) * (ys[1] - ys[0]) + b * (ys[2] - ys[3]);
    return l;
}

/*
 * Sum of (1 - V)^2 over nearest-pixel samples of a line that lies wholly in the padded map
 * (coordinates shifted by 1.5): no clipping needed; two partial sums to shorten the chain of
 * additions.
 */
static inline double line_cost_in_map(const uint8_t *padded, const double *cost_of_level,
                                      intptr_t stride, hm_line l, const double *a, int n)
{
    double s0 = 0.0, s1 = 0.0;
    int i = 0;
    for (; i + 1 < n; i += 2) {
        intptr_t c0 = (intptr_t)(l.sx + a[i] * l.dx), r0 = (intptr_t)(l.sy + a[i] * l.dy);
        intptr_t c1 = (intptr_t)(l.sx + a[i + 1] * l.dx);
        intptr_t r1 = (intptr_t)(l.sy + a[i + 1] * l.dy);
        s0 += cost_of_level[padded[r0 * stride + c0]];
        s1 += cost_of_level[padded[r1 * stride + c1]];
    }
    if (i < n) {
        intptr_t c0 = (intptr_t)(l.sx + a[i] * l.dx), r0 = (intptr_t)(l.sy + a[i] * l.dy);
        s0 += cost_of_level[padded[r0 * stride + c0]];
    }
    return s0 + s1;
}

/* One sample at (u, v) (shifted for nearest lookup) on any path: cost, and inside-ness. */
static inline double sample_cost(const uint8_t *padded, const hm_settings *s, int W, int H,
                                 double u, double v, int *inside)
{
    if (s->bilinear)
        return bilinear_cost(padded, s->value_of_level, W, H, u, v, inside);
    *inside = nearest_inside(W, H, u, v);
    return nearest_cost(padded, s->cost_of_level, W, H, u, v);
}

/* The terms of one pose in one camera: e_sil, e_edge, g_x (NaN when gamma = 0). */
static void camera_terms(const double R[N_CONES][9], const double t[N_CONES][3],
                         const hm_body *body, const hm_camera *cam, const hm_settings *s,
                         double *e_sil, double *e_edge, double *g_x)
{
    double quads[N_CONES][4][2];
    int visible[N_CONES];
    project_quads(R, t, body, cam, quads, visible);
    const int W = cam->width, H = cam->height;
    const intptr_t stride = W + 2;
    const double shift = s->bilinear ? 0.0 : 1.5;
    const int want_g_x = s->gamma > 0.0;
    const int n_axial = s->n_axial, n_across = s->n_across, n_edge = s->n_edge;
    const int n_sil = n_axial * n_across, n_edge_samples = 2 * n_edge;
    double sil_sum = 0.0, edge_sum = 0.0, area_sum = 0.0;
    for (int c = 0; c < N_CONES; ++c) {
        if (!visible[c]) {
            /* Every sample of a cone that is not wholly in front reads 0: it costs 1. */
            sil_sum += n_sil;
            if (s->use_edges)
                edge_sum += n_edge_samples;
            continue;
        }
        double xs[4], ys[4];
        shifted_corners(quads[c], shift, xs, ys);
        /* Samples are convex blends of the corners: if these lie in the padded map (with a
         * margin for rounding), so do the samples, and nearest lookups need no clipping. */
        int in_map = !s->bilinear;
        for (int k = 0; k < 4 && in_map; ++k)
            in_map = xs[k] >= 0.5 && xs[k] <= W + 0.5 && ys[k] >= 0.5 && ys[k] <= H + 0.5;
        int n_inside = 0;
        for (int j = 0; j < n_across; ++j) {
            hm_line l = quad_line(xs, ys, s->across[j]);
            if (in_map && !want_g_x) {
                sil_sum += line_cost_in_map(cam->silhouette, s->cost_of_level, stride, l,
                                            s->axial, n_axial);
                continue;
            }
            for (int i = 0; i < n_axial; ++i) {
                double u = l.sx + s->axial[i] * l.dx, v = l.sy + s->axial[i] * l.dy;
                int inside;
                sil_sum += sample_cost(cam->silhouette, s, W, H, u, v, &inside);
                if (!want_g_x || !inside)
                    continue;
                if (s->union_g_x) {
                    /* Count a sample once: skip it if an earlier visible cone's quad covers
                     * it. */
                    double uu = u - shift, vv = v - shift;
                    int covered = 0;
                    for (int k = 0; k < c && !covered; ++k)
                        covered = visible[k] && inside_quad(uu, vv, quads[k]);
                    if (covered)
                        continue;
                }
                ++n_inside;
            }
        }
        if (s->use_edges) {
            for (int side = 0; side < 2; ++side) {
                hm_line l = quad_line(xs, ys, (double)side);
                if (in_map) {
                    edge_sum += line_cost_in_map(cam->edges, s->cost_of_level, stride, l,
                                                 s->edge_axial, n_edge);
                    continue;
                }
                for (int i = 0; i < n_edge; ++i) {
                    int inside;
                    edge_sum += sample_cost(cam->edges, s, W, H,
                                            l.sx + s->edge_axial[i] * l.dx,
                                            l.sy + s->edge_axial[i] * l.dy, &inside);
                }
            }
        }
        if (want_g_x && n_inside > 0)
            area_sum += quad_area(quads[c]) * ((double)n_inside / n_sil);
    }
    *e_sil = sil_sum / ((double)N_CONES * n_sil);
    *e_edge = s->use_edges ? edge_sum / ((double)N_CONES * n_edge_samples) : 0.0;
    *g_x = want_g_x ? fmin(area_sum / ((double)W * H), 1.0) : NAN;
}

/*
 * The weighting function for n poses and n_cameras cameras (likelihood.weighting_terms).
 *
 * q is (n, 31); every output is written for every pose: log_w (n), valid (n), and e_sil,
 * e_edge, g_x, ratio_w (n, n_cameras). Non-finite or far poses are evaluated at the zero pose
 * (as the numpy version does) and rejected. Returns 0, or -1 for settings it cannot handle.
 */
int hmmapf_weighting_terms(int64_t n, const double *q, const hm_body *body,
                           const hm_settings *s, int32_t n_cameras, const hm_camera *cams,
                           double *log_w, uint8_t *valid, double *e_sil, double *e_edge,
                           double *g_x, double *ratio_w)
{
    if (n_cameras < 1 || s->n_axial < 1 || s->n_across < 1 || s->n_edge < 2)
        return -1;
    for (int64_t i = 0; i < n; ++i) {
        const double *qi = q + i * N_DOF;
        double pose[N_DOF];
        int ok = 1;
        for (int j = 0; j < N_DOF && ok; ++j)
            ok = isfinite(qi[j]);
        for (int j = 3; j < 6 && ok; ++j)
            ok = fabs(qi[j]) <= MAX_TRANSLATION_M;
        if (ok)
            memcpy(pose, qi, sizeof pose);
        else
            memset(pose, 0, sizeof pose);
        double R[N_CONES][9], t[N_CONES][3];
        cone_frames(pose, body->lengths_m, R, t);
        if (s->use_limits && !within_limits(pose, s->lower, s->upper))
            ok = 0;
        if (s->reject_self_intersection && self_intersecting(R, t, body))
            ok = 0;
        double total = 0.0;
        int zero = 0;
        for (int32_t c = 0; c < n_cameras; ++c) {
            int64_t k = i * n_cameras + c;
            camera_terms(R, t, body, cams + c, s, e_sil + k, e_edge + k, g_x + k);
            double gx = isnan(g_x[k]) ? 0.0 : g_x[k];
            ratio_w[k] = ratio_factor(cams[c].g_z, gx, s->gamma);
            double err = s->use_edges ? e_sil[k] + e_edge[k] : e_sil[k];
            if (ratio_w[k] <= 0.0)
                zero = 1;
            else if (s->divide)
                total += err / ratio_w[k];
            else
                total += err - log(ratio_w[k]);
        }
        valid[i] = (uint8_t)ok;
        log_w[i] = (!ok || zero) ? -INFINITY : -(total / n_cameras);
    }
    return 0;
}

/* ------------------------------------------------------------------ annealing (Eqs. 6-7) */

/* alpha(beta) = (sum w)^2 / (n sum w^2), w = exp(beta * shifted) (annealing._survival_rates). */
static double survival_rate(int64_t m, const double *shifted, int64_t n, double beta)
{
    double sum = 0.0, sum_sq = 0.0;
    for (int64_t i = 0; i < m; ++i) {
        double w = exp(beta * shifted[i]);
        sum += w;
        sum_sq += w * w;
    }
    return sum * sum / ((double)n * sum_sq);
}

/*
 * annealing.find_beta: the same bracket-narrowing on a grid of grid_points betas per round.
 * shifted holds the m finite log-weights minus their maximum (m >= 1); n is the number of
 * particles (rejected ones included). The caller handles the cases with no finite weight.
 */
double hmmapf_find_beta(int64_t m, const double *shifted, int64_t n, double target,
                        double beta_max, double tolerance, int32_t max_rounds,
                        int32_t grid_points)
{
    if ((double)m / (double)n <= target)
        return 0.0;
    if (survival_rate(m, shifted, n, beta_max) >= target)
        return beta_max;
    double low = 0.0, high = beta_max;
    for (int32_t round = 0; round < max_rounds; ++round) {
        double step = (high - low) / (grid_points - 1);
        double previous_beta = low, previous_rate = 0.0;
        int found = 0;
        for (int32_t k = 0; k < grid_points; ++k) {
            double beta = (k == grid_points - 1) ? high : low + k * step;
            double rate = survival_rate(m, shifted, n, beta);
            if (rate <= target) {
                /* The first grid beta at or past the target (k = 0 cannot be: alpha(low) is
                 * above the target by construction). */
                if (fabs(rate - target) <= tolerance)
                    return beta;
                if (k > 0 && fabs(previous_rate - target) <= tolerance)
                    return previous_beta;
                low = previous_beta;
                high = beta;
                found = 1;
                break;
            }
            previous_beta = beta;
            previous_rate = rate;
        }
        if (!found)
            return high;   /* not reached: alpha(high) <= target holds for every bracket */
    }
    return 0.5 * (low + high);
}
