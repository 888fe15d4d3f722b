/* What the two native DDS peers share (C and C++): the command line, JSON output, value
 * parsing for `path=value` arguments and the stop flag. */
#ifndef RADAR_PEER_COMMON_H
#define RADAR_PEER_COMMON_H

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define PEER_USAGE                                                                              \
    "usage: %s sub TOPIC TYPE [--count N] [--timeout S] [--qos QOS]\n"                          \
    "       %s pub TOPIC TYPE [--count N] [--interval S] [--timeout S] [--qos QOS] [PATH=VALUE...]\n" \
    "TOPIC is a ROS name (/radar/state; on DDS rt/radar/state), TYPE a ROS type\n"              \
    "(radar_msgs/msg/PlantState). QOS: RELIABILITY,DURABILITY,DEPTH, e.g. reliable,volatile,10\n" \
    "(default) or best_effort,volatile,1 or reliable,transient_local,10.\n"                     \
    "sub prints each sample as a JSON line {\"topic\",\"type\",\"message\"} and exits 0 after N\n" \
    "(default 1; 0: until the timeout or SIGTERM); 3 if fewer came within S s (default 10).\n"  \
    "pub waits up to S s for a matched reader (else exits 3), then writes N samples (default 1;\n" \
    "0: until SIGTERM) every S s (default 0.1). PATH is a field (header.stamp.sec); a sequence\n" \
    "field takes one element per argument (values=1 values=2); in a sequence of messages\n"     \
    "PATH[i].field sets element i (i = length appends). Domain: ROS_DOMAIN_ID (default 0).\n"

/* Exit codes. */
enum { PEER_OK = 0, PEER_ERROR = 1, PEER_USAGE_ERROR = 2, PEER_TIMEOUT = 3 };

struct peer_opts {
    int pub;
    const char *topic;
    const char *type;
    long count;
    double timeout_s;
    double interval_s;
    int reliable;
    int transient_local;
    int depth;
    int nassign;
    char **assign;
    char dds_topic[300];
    int domain;
};

static volatile sig_atomic_t peer_stop = 0;

static void peer_on_signal(int sig) {
    (void)sig;
    peer_stop = 1;
}

static double peer_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static void peer_sleep(double s) {
    struct timespec ts;
    ts.tv_sec = (time_t)s;
    ts.tv_nsec = (long)((s - (double)ts.tv_sec) * 1e9);
    nanosleep(&ts, NULL);
}

static int peer_qos(const char *s, struct peer_opts *o) {
    char rel[32], dur[32];
    int depth;
    if (sscanf(s, "%31[a-z_],%31[a-z_],%d", rel, dur, &depth) != 3 || depth < 1) return -1;
    if (!strcmp(rel, "reliable")) o->reliable = 1;
    else if (!strcmp(rel, "best_effort")) o->reliable = 0;
    else return -1;
    if (!strcmp(dur, "volatile")) o->transient_local = 0;
    else if (!strcmp(dur, "transient_local")) o->transient_local = 1;
    else return -1;
    o->depth = depth;
    return 0;
}

/* Parses argv into `o`; prints why and returns PEER_USAGE_ERROR if it cannot. */
static int peer_parse_args(int argc, char **argv, struct peer_opts *o) {
    int i;
    const char *dom = getenv("ROS_DOMAIN_ID");
    memset(o, 0, sizeof *o);
    o->count = 1;
    o->timeout_s = 10.0;
    o->interval_s = 0.1;
    o->reliable = 1;
    o->depth = 10;
    o->assign = (char **)calloc((size_t)argc, sizeof(char *));
    if (argc < 4 || (strcmp(argv[1], "sub") && strcmp(argv[1], "pub"))) goto usage;
    o->pub = !strcmp(argv[1], "pub");
    o->topic = argv[2];
    o->type = argv[3];
    if (o->topic[0] != '/' || strlen(o->topic) > 250) {
        fprintf(stderr, "peer: TOPIC must be an absolute ROS name, got %s\n", o->topic);
        return PEER_USAGE_ERROR;
    }
    snprintf(o->dds_topic, sizeof o->dds_topic, "rt%s", o->topic);
    for (i = 4; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        char *end = NULL;
        if (!strcmp(a, "--count") && v) {
            o->count = strtol(v, &end, 10);
            if (*end || o->count < 0) goto usage;
        } else if ((!strcmp(a, "--timeout") || !strcmp(a, "--interval")) && v) {
            double x = strtod(v, &end);
            if (*end || !(x >= 0.0 && x < 3600.0)) goto usage;
            if (a[2] == 't') o->timeout_s = x;
            else o->interval_s = x;
        } else if (!strcmp(a, "--qos") && v) {
            if (peer_qos(v, o)) goto usage;
        } else if (o->pub && a[0] != '-' && strchr(a, '=')) {
            o->assign[o->nassign++] = argv[i];
            continue;
        } else {
            goto usage;
        }
        i++;
    }
    o->domain = dom && *dom ? atoi(dom) : 0;
    if (o->domain < 0 || o->domain > 232) {
        fprintf(stderr, "peer: ROS_DOMAIN_ID must be in [0, 232], got %s\n", dom);
        return PEER_USAGE_ERROR;
    }
    return 0;
usage:
    fprintf(stderr, PEER_USAGE, argv[0], argv[0]);
    return PEER_USAGE_ERROR;
}

static void peer_install_signals(void) {
    signal(SIGTERM, peer_on_signal);
    signal(SIGINT, peer_on_signal);
}

/* --- JSON output ------------------------------------------------------------------------- */

static void json_s(FILE *f, const char *s) {
    const unsigned char *p = (const unsigned char *)(s ? s : "");
    fputc('"', f);
    for (; *p; p++) {
        if (*p == '"' || *p == '\\') fprintf(f, "\\%c", *p);
        else if (*p < 0x20) fprintf(f, "\\u%04x", *p);
        else fputc(*p, f);
    }
    fputc('"', f);
}

/* Shortest text that reads back as the same double is not in C; 17 digits always are. */
static void json_d(FILE *f, double x) {
    if (isfinite(x)) fprintf(f, "%.17g", x);
    else fputs("null", f);
}

static void json_i(FILE *f, long long x) { fprintf(f, "%lld", x); }
static void json_u(FILE *f, unsigned long long x) { fprintf(f, "%llu", x); }
static void json_b(FILE *f, int x) { fputs(x ? "true" : "false", f); }

/* --- path=value arguments ---------------------------------------------------------------- */

/* If `path` starts with member `name` (followed by end, '.' or '['), what follows it. */
static const char *peer_field(const char *path, const char *name) {
    size_t n = strlen(name);
    if (strncmp(path, name, n) || (path[n] && path[n] != '.' && path[n] != '[')) return NULL;
    return path + n;
}

/* Parses "[i]" at `s`; returns what follows or NULL. */
static const char *peer_index(const char *s, size_t *i) {
    char *end = NULL;
    unsigned long long v;
    if (*s != '[' || s[1] < '0' || s[1] > '9') return NULL;
    v = strtoull(s + 1, &end, 10);
    if (*end != ']' || v > 1000000) return NULL;
    *i = (size_t)v;
    return end + 1;
}

static int parse_i(const char *s, long long lo, long long hi, long long *out) {
    char *end = NULL;
    long long v;
    errno = 0;
    v = strtoll(s, &end, 0);
    if (!*s || *end || errno || v < lo || v > hi) return -1;
    *out = v;
    return 0;
}

static int parse_u(const char *s, unsigned long long hi, unsigned long long *out) {
    char *end = NULL;
    unsigned long long v;
    errno = 0;
    if (*s == '-') return -1;
    v = strtoull(s, &end, 0);
    if (!*s || *end || errno || v > hi) return -1;
    *out = v;
    return 0;
}

static int parse_d(const char *s, double *out) {
    char *end = NULL;
    double v = strtod(s, &end);
    if (!*s || *end) return -1;
    *out = v;
    return 0;
}

static int parse_b(const char *s, int *out) {
    if (!strcmp(s, "true") || !strcmp(s, "1")) *out = 1;
    else if (!strcmp(s, "false") || !strcmp(s, "0")) *out = 0;
    else return -1;
    return 0;
}

#endif
