/* windward's C example: estimate a log in windward's CSV schema through the C ABI and write
 * the estimates as CSV (docs/embedding.md).
 *
 *   estimate_csv [--thrust-advice] VESSEL METHOD LOG.csv > estimates.csv
 *
 * VESSEL is a file with the vessel in the core's form (JSON or TOML; `windward vessels NAME
 * --core -o vessel.json` writes one), METHOD a method's name (kalman, baseline, ...) or its
 * JSON. The log's columns are those of docs/log-format.md: time_s, north_m, east_m,
 * heading_deg, u_mps, v_mps, r_dps (optional) and each thruster's helm columns, prefixed by
 * its id. An empty field is a missing value (NaN). The log is read first; then every sample
 * goes through ww_estimator_update in one timed loop, whose time is printed to stderr in
 * microseconds per sample; then the estimates are written. With --thrust-advice the
 * estimates carry the thrust the suggested heading saves (ww_estimator_set_thrust_advice).
 *
 * Build: cc -O2 -Icrates/windward-ffi/include examples/c/estimate_csv.c \
 *            target/release/libwindward.a -lm -lpthread -ldl -o estimate_csv
 */
#include "windward.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAX_COLUMNS 512
#define PI 3.14159265358979323846 /* M_PI, which strict C lacks */
#define DEG (PI / 180.0)
#define NONE (-2) /* a thruster without this signal */

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) { free(buf); buf = NULL; }
    if (buf) buf[n] = '\0';
    fclose(f);
    return buf;
}

/* Splits a CSV line in place at commas (windward's logs quote nothing it reads here). */
static int split(char *line, char **fields, int max) {
    int n = 0;
    line[strcspn(line, "\r\n")] = '\0';
    char *p = line;
    while (n < max) {
        fields[n++] = p;
        char *c = strchr(p, ',');
        if (!c) break;
        *c = '\0';
        p = c + 1;
    }
    return n;
}

static int column(char **names, int n, const char *name) {
    for (int i = 0; i < n; i++)
        if (strcmp(names[i], name) == 0) return i;
    return -1;
}

static double value(char **fields, int n, int col) {
    if (col < 0 || col >= n || fields[col][0] == '\0') return NAN;
    return strtod(fields[col], NULL);
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv) {
    int advice = argc > 1 && strcmp(argv[1], "--thrust-advice") == 0;
    argv += advice;
    argc -= advice;
    if (argc != 4) {
        fprintf(stderr, "usage: %s [--thrust-advice] VESSEL METHOD LOG.csv\n", argv[0]);
        return 2;
    }
    char *vessel = read_file(argv[1]);
    if (!vessel) { fprintf(stderr, "error: cannot read the vessel %s\n", argv[1]); return 1; }
    char err[512];
    WwEstimator *est = NULL;
    if (ww_estimator_new(vessel, argv[2], &est, err, sizeof err) != WW_RESULT_OK) {
        fprintf(stderr, "error: %s\n", err);
        return 1;
    }
    free(vessel);
    ww_estimator_set_thrust_advice(est, (uint8_t)advice);
    FILE *log = fopen(argv[3], "r");
    if (!log) { fprintf(stderr, "error: cannot read the log %s\n", argv[3]); return 1; }

    static char header[1 << 16], line[1 << 16];
    char *names[MAX_COLUMNS], *fields[MAX_COLUMNS];
    if (!fgets(header, sizeof header, log)) { fprintf(stderr, "error: empty log\n"); return 1; }
    int n_names = split(header, names, MAX_COLUMNS);
    const char *needed[] = {"time_s", "north_m", "east_m", "heading_deg", "u_mps", "v_mps"};
    int col[6];
    for (int k = 0; k < 6; k++) {
        col[k] = column(names, n_names, needed[k]);
        if (col[k] < 0) { fprintf(stderr, "error: log: no column %s\n", needed[k]); return 1; }
    }
    int col_r = column(names, n_names, "r_dps");
    size_t nt = ww_estimator_thruster_count(est);
    int col_a[WW_MAX_THRUSTERS], col_b[WW_MAX_THRUSTERS], col_angle[WW_MAX_THRUSTERS];
    uint32_t signals[WW_MAX_THRUSTERS];
    for (size_t i = 0; i < nt; i++) {
        WwThruster t;
        ww_estimator_thruster(est, i, &t);
        signals[i] = t.signals;
        char name[WW_ID_LEN + 32];
        if (t.signals & WW_SIGNAL_THROTTLE) {
            snprintf(name, sizeof name, "%s_throttle_pct", t.id);
            col_a[i] = column(names, n_names, name);
            snprintf(name, sizeof name, "%s_gear", t.id);
            col_b[i] = column(names, n_names, name);
        } else {
            snprintf(name, sizeof name, "%s_shaft_rpm", t.id);
            col_a[i] = column(names, n_names, name);
            col_b[i] = NONE;
        }
        col_angle[i] = NONE;
        if (t.signals & (WW_SIGNAL_STEERING | WW_SIGNAL_AZIMUTH)) {
            snprintf(name, sizeof name, "%s_%s_deg", t.id,
                     (t.signals & WW_SIGNAL_STEERING) ? "steering" : "azimuth");
            col_angle[i] = column(names, n_names, name);
        }
        if (col_a[i] == -1 || col_b[i] == -1 || col_angle[i] == -1) {
            fprintf(stderr, "error: log: thruster %s lacks a helm column\n", t.id);
            return 1;
        }
    }

    size_t rows = 0, cap = 1024;
    WwSample *samples = malloc(cap * sizeof *samples);
    while (samples && fgets(line, sizeof line, log)) {
        if (rows == cap) {
            cap *= 2;
            WwSample *more = realloc(samples, cap * sizeof *samples);
            if (!more) { free(samples); samples = NULL; break; }
            samples = more;
        }
        int n = split(line, fields, MAX_COLUMNS);
        WwSample *s = &samples[rows++];
        ww_sample_init(s);
        s->time_s = value(fields, n, col[0]);
        s->north_m = value(fields, n, col[1]);
        s->east_m = value(fields, n, col[2]);
        s->heading_rad = value(fields, n, col[3]) * DEG;
        s->u_mps = value(fields, n, col[4]);
        s->v_mps = value(fields, n, col[5]);
        s->r_radps = value(fields, n, col_r) * DEG;
        for (size_t i = 0; i < nt; i++) {
            if (signals[i] & WW_SIGNAL_THROTTLE) {
                s->throttle[i] = value(fields, n, col_a[i]) / 100.0;
                s->gear[i] = value(fields, n, col_b[i]);
                s->shaft_rpm[i] = 0.0;
            } else {
                s->throttle[i] = 0.0;
                s->gear[i] = 0.0;
                s->shaft_rpm[i] = value(fields, n, col_a[i]);
            }
            s->angle_rad[i] = col_angle[i] != NONE ? value(fields, n, col_angle[i]) * DEG : 0.0;
        }
    }
    WwEstimate *estimates = samples ? malloc((rows ? rows : 1) * sizeof *estimates) : NULL;
    if (!estimates) { fprintf(stderr, "error: out of memory\n"); return 1; }

    double t0 = now_s();
    for (size_t k = 0; k < rows; k++) {
        WwResult r = ww_estimator_update(est, &samples[k], &estimates[k]);
        if (r != WW_RESULT_OK) { fprintf(stderr, "error: update: %s\n", ww_result_message(r)); return 1; }
    }
    double spent = now_s() - t0;

    printf("time_s,weather_from_deg,relative_deg,force_n,sigma_deg,status,skipped,misfit,"
           "suggested_heading_deg,thrust_saving_pct\n");
    for (size_t k = 0; k < rows; k++) {
        const WwEstimate *e = &estimates[k];
        printf("%.17g,%.17g,%.17g,%.17g,%.17g,%s,%d,%.17g,%.17g,%.17g\n", samples[k].time_s,
               e->weather_from_rad / DEG, e->relative_rad / DEG, e->force_n, e->sigma_rad / DEG,
               ww_status_name(e->status), e->skipped, e->misfit,
               e->suggested_heading_rad / DEG, e->thrust_saving_pct);
    }
    fclose(log);
    ww_estimator_free(est);
    fprintf(stderr, "windward %s: %zu samples, %.3f us per sample in ww_estimator_update\n",
            ww_version(), rows, rows ? 1e6 * spent / (double)rows : 0.0);
    free(samples);
    free(estimates);
    return 0;
}
