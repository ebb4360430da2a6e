/*
 * The C API's error paths, from C (crates/evsc-capi/tests/c_example.rs builds it against the
 * static library and runs it): null pointers, an unknown name, invalid UTF-8 and TOML, an
 * out-of-range value and argument, NaN measurements, freeing null twice, the ECU subset's
 * buffer checks. Prints `msg <what> <last error>` for the messages the Rust test compares with
 * the library's, `FAIL <what>` for each check that fails, then `checks <n> failed <k>`; exit
 * status 0 when none failed.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "evsc.h"

static int checks, failed;

static void check(int ok, const char *what) {
    checks++;
    if (!ok) {
        failed++;
        printf("FAIL %s (last error: %s)\n", what, evsc_last_error());
    }
}

/* Straight driving at 20 m/s on a dry road, sample k. */
static EvscMeasurement cruise(int k) {
    EvscMeasurement m;
    int i;
    memset(&m, 0, sizeof m);
    m.t = 0.01 * k;
    m.vx = 20.0;
    for (i = 0; i < 4; i++) m.omega[i] = 20.0 / 0.31;
    m.mu = 0.8;
    return m;
}

static int zero_torque(const EvscOutput *o) {
    return o->torque_add[0] == 0.0 && o->torque_add[1] == 0.0 && o->torque_add[2] == 0.0 &&
           o->torque_add[3] == 0.0;
}

static int finite_torque(const EvscOutput *o) {
    int i;
    for (i = 0; i < 4; i++)
        if (!isfinite(o->torque_add[i])) return 0;
    return 1;
}

static union {
    unsigned char bytes[256 * 1024 + 16];
    double align;
} memory;

int main(void) {
    EvscController *c = (EvscController *)&checks; /* not null: must be overwritten */
    EvscOutput out;
    EvscMeasurement m;
    double period = 0.0;
    int rc, k, status;

    /* Version and names. */
    check(evsc_version() != NULL && strlen(evsc_version()) > 0, "version");
    printf("version %s\n", evsc_version());
    check(strstr(evsc_controller_names(), "adaptive") != NULL, "names hold adaptive");

    /* Null pointers. */
    rc = evsc_controller_new(NULL, NULL, EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_NULL && c == NULL, "new with a null name");
    check(strlen(evsc_last_error()) > 0, "a null name has a message");
    printf("msg null_name %s\n", evsc_last_error());
    rc = evsc_controller_new("adaptive", NULL, EVSC_INPUTS_PARAMS, NULL);
    check(rc == EVSC_ERR_NULL, "new with a null out");

    /* Unknown name, invalid UTF-8. */
    rc = evsc_controller_new("pid", NULL, EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_UNKNOWN_CONTROLLER && c == NULL, "unknown name");
    check(strstr(evsc_last_error(), "pid") != NULL, "the message names the unknown name");
    printf("msg unknown %s\n", evsc_last_error());
    rc = evsc_controller_new("adapt\xff", NULL, EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_UTF8 && c == NULL, "a name not UTF-8");
    rc = evsc_controller_new("adaptive", "[vehicle]\nmass = 1650 # \xc3\x28\n", EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_UTF8 && c == NULL, "parameters not UTF-8");
    printf("msg utf8 %s\n", evsc_last_error());

    /* Bad TOML, an unknown key, an out-of-range value, an out-of-range argument. */
    rc = evsc_controller_new("adaptive", "[vehicle\nmass = 1650\n", EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_PARAMS && c == NULL, "TOML syntax");
    printf("msg syntax %s\n", evsc_last_error());
    rc = evsc_controller_new("adaptive", "[vehicle]\nmas = 1650\n", EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_PARAMS && c == NULL, "unknown key");
    printf("msg unknown_key %s\n", evsc_last_error());
    rc = evsc_controller_new("adaptive", "[vehicle]\nmass = -5\n", EVSC_INPUTS_PARAMS, &c);
    check(rc == EVSC_ERR_PARAMS && c == NULL, "mass out of range");
    check(strstr(evsc_last_error(), "vehicle.mass = -5 is outside the allowed range [100, 10000] kg") != NULL,
          "the message names key, value and range");
    printf("msg range %s\n", evsc_last_error());
    rc = evsc_controller_new("adaptive", NULL, 7, &c);
    check(rc == EVSC_ERR_ARGUMENT && c == NULL, "inputs out of range");
    printf("msg inputs %s\n", evsc_last_error());

    /* A good one: the message is cleared. */
    rc = evsc_controller_new("adaptive", "[vehicle]\nmass = 1700\n", EVSC_INPUTS_STATES, &c);
    check(rc == EVSC_OK && c != NULL, "new adaptive");
    check(strcmp(evsc_last_error(), "") == 0, "no message after success");
    rc = evsc_controller_period(c, &period);
    check(rc == EVSC_OK && period == 0.01, "period");

    /* Null handle, measurement, output. */
    m = cruise(0);
    rc = evsc_controller_step(NULL, &m, &out);
    check(rc == EVSC_ERR_NULL && zero_torque(&out) && out.status == EVSC_STATUS_INVALID_INPUT,
          "step with a null handle");
    rc = evsc_controller_step(c, NULL, &out);
    check(rc == EVSC_ERR_NULL, "step with a null measurement");
    rc = evsc_controller_step(c, &m, NULL);
    check(rc == EVSC_ERR_NULL, "step with a null output");
    check(evsc_controller_reset(NULL) == EVSC_ERR_NULL, "reset a null handle");
    check(evsc_controller_period(NULL, &period) == EVSC_ERR_NULL, "period of a null handle");

    /* NaN: on the first sample nothing plausible to hold, zero torque, status 2. */
    m = cruise(0);
    m.yaw_rate = NAN;
    rc = evsc_controller_step(c, &m, &out);
    check(rc == EVSC_OK && out.status == EVSC_STATUS_INVALID_INPUT && zero_torque(&out), "NaN first: status 2");
    for (k = 1; k <= 20; k++) {
        m = cruise(k);
        rc = evsc_controller_step(c, &m, &out);
    }
    check(rc == EVSC_OK && out.status == EVSC_STATUS_OK && finite_torque(&out), "plausible again: status 0");
    /* Then one NaN: the last plausible value held, status 5, the signal's bit set. */
    m = cruise(21);
    m.yaw_rate = NAN;
    rc = evsc_controller_step(c, &m, &out);
    check(rc == EVSC_OK && out.status == EVSC_STATUS_SUBSTITUTED && finite_torque(&out), "one NaN: status 5");
    check(out.rejected == (1u << 3), "the yaw rate's bit is set");
    /* Lasting longer than plausibility.fault_time (0.2 s): the safe mode, status 4. */
    status = -1;
    for (k = 22; k <= 60; k++) {
        m = cruise(k);
        m.yaw_rate = NAN;
        rc = evsc_controller_step(c, &m, &out);
        check(rc == EVSC_OK && finite_torque(&out), "NaN: finite torque");
        status = out.status;
    }
    check(status == EVSC_STATUS_SENSOR_FAULT, "lasting NaN: status 4");
    /* Reset: as new. */
    check(evsc_controller_reset(c) == EVSC_OK, "reset");
    m = cruise(0);
    rc = evsc_controller_step(c, &m, &out);
    check(rc == EVSC_OK && out.status == EVSC_STATUS_OK, "after reset: status 0");

    /* Sensor inputs: vx, vy and mu are not read (NaN is fine). */
    evsc_controller_free(c);
    c = NULL;
    rc = evsc_controller_new("adaptive", NULL, EVSC_INPUTS_SENSORS, &c);
    check(rc == EVSC_OK && c != NULL, "new on sensors");
    for (k = 0; k <= 20; k++) {
        m = cruise(k);
        m.vx = NAN;
        m.vy = NAN;
        m.mu = NAN;
        rc = evsc_controller_step(c, &m, &out);
    }
    check(rc == EVSC_OK && out.status == EVSC_STATUS_OK && isfinite(out.vx_est) && fabs(out.vx_est - 20.0) < 0.5,
          "on sensors: Vx estimated");
    evsc_controller_free(c);

    /* Freeing null, twice: a no-op. */
    evsc_controller_free(NULL);
    evsc_controller_free(NULL);
    check(1, "free null twice");

    /* Every name the library lists. */
    {
        const char *names[] = {"off", "esc", "fixed", "adaptive"};
        int n;
        for (n = 0; n < 4; n++) {
            c = NULL;
            rc = evsc_controller_new(names[n], NULL, EVSC_INPUTS_PARAMS, &c);
            check(rc == EVSC_OK && c != NULL, names[n]);
            m = cruise(0);
            rc = evsc_controller_step(c, &m, &out);
            check(rc == EVSC_OK && finite_torque(&out) && out.status >= 0 && out.status <= 5, names[n]);
            evsc_controller_free(c);
        }
    }

    /* The ECU subset: its buffer checks, then a step. */
    {
        EvscEcuController *e = (EvscEcuController *)&checks;
        size_t size = evsc_ecu_size_of_controller(), align = evsc_ecu_align_of_controller();
        printf("ecu size %lu align %lu\n", (unsigned long)size, (unsigned long)align);
        check(size > 0 && size <= 256 * 1024 && align >= 8, "ECU size and alignment");
        check(evsc_ecu_init(NULL, sizeof memory.bytes, &e) == EVSC_ERR_NULL && e == NULL, "ECU null memory");
        check(evsc_ecu_init(memory.bytes, sizeof memory.bytes, NULL) == EVSC_ERR_NULL, "ECU null out");
        check(evsc_ecu_init(memory.bytes, size - 1, &e) == EVSC_ERR_ARGUMENT && e == NULL, "ECU too small");
        check(evsc_ecu_init(memory.bytes + 4, size, &e) == EVSC_ERR_ARGUMENT && e == NULL, "ECU misaligned");
        check(evsc_ecu_init(memory.bytes, size, &e) == EVSC_OK && (void *)e == (void *)memory.bytes, "ECU init");
        m = cruise(0);
        check(evsc_ecu_step(NULL, &m, &out) == EVSC_ERR_NULL, "ECU step null");
        check(evsc_ecu_step(e, &m, &out) == EVSC_OK && out.status == EVSC_STATUS_OK, "ECU step");
        m.t = 0.01;
        m.omega[2] = NAN;
        check(evsc_ecu_step(e, &m, &out) == EVSC_OK && out.status == EVSC_STATUS_SUBSTITUTED, "ECU NaN: status 5");
        check(evsc_ecu_reset(e) == EVSC_OK && evsc_ecu_reset(NULL) == EVSC_ERR_NULL, "ECU reset");
    }

    printf("checks %d failed %d\n", checks, failed);
    return failed == 0 ? 0 : 1;
}
