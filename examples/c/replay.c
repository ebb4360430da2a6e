/*
 * Replays a recorded measurement sequence through evsc's C API and prints the torques.
 *
 *   replay [--ecu] [--controller NAME] [--params FILE] RECORDING
 *
 * RECORDING holds 13 little-endian doubles per control period, the fields of EvscMeasurement in
 * order (t, vx, vy, yaw_rate, ax, ay, delta_f, omega fl fr rl rr, torque_driver, mu): evsc's
 * recordings (crates/evsc-embedded's `recording::encode`; crates/evsc-capi/tests/c_example.rs
 * writes one from a closed-loop dlc-decel run). The controller (default `adaptive`) runs on the
 * vehicle's states, over the defaults or over the parameter file FILE; with --ecu the heap-free
 * subset (evsc_ecu_*) runs controller A in a static buffer instead.
 *
 * Prints one line per step, the time and the four additional torques as the hex bit patterns of
 * the doubles (so that a comparison is exact) and the status code:
 *
 *   step <i> <t> <fl> <fr> <rl> <rr> <status>
 *
 * then `done <steps>`. Exit status 0, or 1 with the reason on stderr.
 *
 * Build (docs/c-api.md): cc -std=c99 -I crates/evsc-capi/include examples/c/replay.c \
 *   -L target/release -levsc_capi -Wl,-rpath,$PWD/target/release -o replay
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "evsc.h"

#define FIELDS 13

/* Controller A's memory for --ecu: a static buffer, as a firmware keeps it (checked against
 * evsc_ecu_size_of_controller() at run time). */
static union {
    unsigned char bytes[256 * 1024];
    double align_d;
    uint64_t align_u;
} ecu_memory;

static uint64_t bits(double x) {
    uint64_t b;
    memcpy(&b, &x, sizeof b);
    return b;
}

/* A double from 8 little-endian bytes, on any host. */
static double le_double(const unsigned char *p) {
    uint64_t b = 0;
    double x;
    int k;
    for (k = 7; k >= 0; k--) b = (b << 8) | p[k];
    memcpy(&x, &b, sizeof x);
    return x;
}

/* The whole file in a NUL-terminated buffer (free it), or NULL. */
static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    size_t cap = 0, n = 0, got;
    if (!f) return NULL;
    do {
        if (n + 4096 + 1 > cap) {
            char *more;
            cap = 2 * cap + 4096 + 1;
            more = realloc(buf, cap);
            if (!more) {
                free(buf);
                fclose(f);
                return NULL;
            }
            buf = more;
        }
        got = fread(buf + n, 1, cap - n - 1, f);
        n += got;
    } while (got > 0);
    if (ferror(f)) {
        free(buf);
        fclose(f);
        return NULL;
    }
    fclose(f);
    buf[n] = '\0';
    if (len) *len = n;
    return buf;
}

int main(int argc, char **argv) {
    const char *controller = "adaptive", *params_path = NULL, *recording = NULL;
    char *params = NULL, *data;
    size_t len, steps, i;
    int ecu = 0, a, rc;
    EvscController *c = NULL;
    EvscEcuController *e = NULL;

    for (a = 1; a < argc; a++) {
        if (strcmp(argv[a], "--ecu") == 0) {
            ecu = 1;
        } else if (strcmp(argv[a], "--controller") == 0 && a + 1 < argc) {
            controller = argv[++a];
        } else if (strcmp(argv[a], "--params") == 0 && a + 1 < argc) {
            params_path = argv[++a];
        } else if (argv[a][0] != '-' && !recording) {
            recording = argv[a];
        } else {
            fprintf(stderr, "usage: %s [--ecu] [--controller NAME] [--params FILE] RECORDING\n", argv[0]);
            return 1;
        }
    }
    if (!recording) {
        fprintf(stderr, "usage: %s [--ecu] [--controller NAME] [--params FILE] RECORDING\n", argv[0]);
        return 1;
    }
    data = read_file(recording, &len);
    if (!data) {
        fprintf(stderr, "replay: cannot read %s\n", recording);
        return 1;
    }
    if (len % (8 * FIELDS) != 0) {
        fprintf(stderr, "replay: %s: %lu bytes is not a whole number of %d-double measurements\n", recording,
                (unsigned long)len, FIELDS);
        free(data);
        return 1;
    }
    steps = len / (8 * FIELDS);

    if (ecu) {
        if (evsc_ecu_size_of_controller() > sizeof ecu_memory.bytes) {
            fprintf(stderr, "replay: controller A needs %lu bytes, the buffer has %lu\n",
                    (unsigned long)evsc_ecu_size_of_controller(), (unsigned long)sizeof ecu_memory.bytes);
            free(data);
            return 1;
        }
        rc = evsc_ecu_init(ecu_memory.bytes, sizeof ecu_memory.bytes, &e);
        if (rc != EVSC_OK) {
            fprintf(stderr, "replay: evsc_ecu_init: error %d\n", rc);
            free(data);
            return 1;
        }
    } else {
        if (params_path) {
            params = read_file(params_path, NULL);
            if (!params) {
                fprintf(stderr, "replay: cannot read %s\n", params_path);
                free(data);
                return 1;
            }
        }
        rc = evsc_controller_new(controller, params, EVSC_INPUTS_STATES, &c);
        free(params);
        if (rc != EVSC_OK) {
            fprintf(stderr, "replay: evsc_controller_new: error %d: %s\n", rc, evsc_last_error());
            free(data);
            return 1;
        }
    }

    for (i = 0; i < steps; i++) {
        const unsigned char *p = (const unsigned char *)data + i * 8 * FIELDS;
        double f[FIELDS];
        EvscMeasurement m;
        EvscOutput out;
        int k;
        for (k = 0; k < FIELDS; k++) f[k] = le_double(p + 8 * k);
        m.t = f[0];
        m.vx = f[1];
        m.vy = f[2];
        m.yaw_rate = f[3];
        m.ax = f[4];
        m.ay = f[5];
        m.delta_f = f[6];
        for (k = 0; k < 4; k++) m.omega[k] = f[7 + k];
        m.torque_driver = f[11];
        m.mu = f[12];
        rc = ecu ? evsc_ecu_step(e, &m, &out) : evsc_controller_step(c, &m, &out);
        if (rc != EVSC_OK) {
            fprintf(stderr, "replay: step %lu: error %d: %s\n", (unsigned long)i, rc, ecu ? "" : evsc_last_error());
            evsc_controller_free(c);
            free(data);
            return 1;
        }
        printf("step %lu %016llx %016llx %016llx %016llx %016llx %d\n", (unsigned long)i,
               (unsigned long long)bits(m.t), (unsigned long long)bits(out.torque_add[0]),
               (unsigned long long)bits(out.torque_add[1]), (unsigned long long)bits(out.torque_add[2]),
               (unsigned long long)bits(out.torque_add[3]), (int)out.status);
    }
    printf("done %lu\n", (unsigned long)steps);
    evsc_controller_free(c); /* null with --ecu: a no-op */
    free(data);
    return 0;
}
