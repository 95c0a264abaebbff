/* The C ABI's error handling, seen from C: NULL pointers, a missing file, a bad accelerometer
 * count, NaN and a non-unit quaternion each give their code and a message, leave the observer
 * usable, and a good sample afterwards succeeds.
 *
 *   errors CALIBRATION.toml
 *
 * Prints one line per check and the struct layouts (`layout NAME size offsets...`, compared with
 * Rust's by ffi/tests/c_abi.rs); exits 0 when every check passed. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "forcefuse.h"

static int failed = 0;
static int passed = 0;

static void check(int ok, const char *what, const char *detail) {
    printf("%s: %s (%s)\n", ok ? "ok" : "FAILED", what, detail ? detail : "");
    if (ok) {
        passed++;
    } else {
        failed++;
    }
}

static const char *last(const ff_observer *obs) {
    return ff_error_message(ff_observer_last_error(obs));
}

/* Each call runs before its message is read (argument evaluation order is unspecified in C). */
#define CHECK_CODE(call, expected, what, obs)                                                      \
    do {                                                                                           \
        ff_code code_ = (call);                                                                    \
        check(code_ == (expected), what, last(obs));                                               \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: %s CALIBRATION.toml\n", argv[0]);
        return 2;
    }
    printf("layout ff_error %zu %zu %zu\n", sizeof(ff_error), offsetof(ff_error, code),
           offsetof(ff_error, message));
    printf("layout ff_input %zu %zu %zu %zu %zu %zu %zu\n", sizeof(ff_input),
           offsetof(ff_input, t), offsetof(ff_input, position),
           offsetof(ff_input, orientation_wxyz), offsetof(ff_input, force),
           offsetof(ff_input, accelerometer_count), offsetof(ff_input, accelerometers));
    printf("layout ff_output %zu %zu %zu %zu %zu\n", sizeof(ff_output),
           offsetof(ff_output, force_tool), offsetof(ff_output, force_world),
           offsetof(ff_output, trust), offsetof(ff_output, status));

    ff_error err;
    memset(&err, 0x55, sizeof err); /* not zeroed: forcefuse fills it */
    ff_observer *none = ff_observer_new_from_file(NULL, &err);
    check(none == NULL && err.code == FF_ERR_NULL_POINTER, "NULL path", ff_error_message(&err));
    none = ff_observer_new_from_file("/nonexistent/calibration.toml", &err);
    check(none == NULL && err.code == FF_ERR_IO &&
              strstr(err.message, "/nonexistent/calibration.toml") != NULL,
          "missing file named in the message", ff_error_message(&err));
    none = ff_observer_new_from_file(argv[0], &err);
    check(none == NULL && (err.code == FF_ERR_IO || err.code == FF_ERR_CALIBRATION),
          "not a calibration file", ff_error_message(&err));
    ff_observer *quiet = ff_observer_new_from_file(argv[1], NULL);
    check(quiet != NULL, "err may be NULL", NULL);
    ff_observer_free(quiet);
    ff_observer_free(NULL);

    ff_observer *obs = ff_observer_new_from_file(argv[1], &err);
    check(obs != NULL && err.code == FF_OK && err.message[0] == '\0', "load",
          ff_error_message(&err));
    if (!obs) {
        return 1;
    }
    size_t n = ff_observer_accelerometer_count(obs);
    check(n >= 1 && n <= 8, "accelerometer count", NULL);
    check(ff_observer_sample_period(obs) > 0.0 && isnan(ff_observer_sample_period(NULL)),
          "sample period", NULL);

    /* The tool at rest, pointing down: plausible readings (values need not be consistent). */
    double volts[8][3];
    for (size_t a = 0; a < n; a++) {
        volts[a][0] = 2.5;
        volts[a][1] = 2.5;
        volts[a][2] = 2.0;
    }
    ff_input in = {
        .t = 0.0,
        .position = {0.8, 0.0, 0.6},
        .orientation_wxyz = {0.0, 1.0, 0.0, 0.0},
        .force = {5.0, -3.0, -120.0},
        .accelerometer_count = n,
        .accelerometers = (const double(*)[3])volts,
    };
    const double reference[3] = {0.8, 0.0, 0.6};
    ff_output out;

    check(ff_observer_update(NULL, &in, &out) == FF_ERR_NULL_POINTER, "NULL observer", NULL);
    CHECK_CODE(ff_observer_update(obs, NULL, &out), FF_ERR_NULL_POINTER, "NULL input", obs);
    check(isnan(out.force_tool[0]), "NaN output after an error", NULL);
    CHECK_CODE(ff_observer_update(obs, &in, NULL), FF_ERR_NULL_POINTER, "NULL output", obs);

    ff_input bad = in;
    bad.accelerometer_count = n + 1;
    CHECK_CODE(ff_observer_update(obs, &bad, &out), FF_ERR_ACCELEROMETER_COUNT,
               "accelerometer count off", obs);
    bad = in;
    bad.accelerometers = NULL;
    CHECK_CODE(ff_observer_update(obs, &bad, &out), FF_ERR_NULL_POINTER, "NULL accelerometers",
               obs);
    bad = in;
    bad.force[1] = NAN;
    CHECK_CODE(ff_observer_update(obs, &bad, &out), FF_ERR_NON_FINITE, "NaN force", obs);
    check(strstr(last(obs), "force") != NULL && isnan(out.force_world[2]),
          "the message names the force", last(obs));
    bad = in;
    bad.position[0] = INFINITY;
    CHECK_CODE(ff_observer_update(obs, &bad, &out), FF_ERR_NON_FINITE, "infinite position", obs);
    bad = in;
    bad.orientation_wxyz[0] = NAN;
    CHECK_CODE(ff_observer_update(obs, &bad, &out), FF_ERR_NON_FINITE, "NaN orientation", obs);
    bad = in;
    bad.orientation_wxyz[0] = 0.1;
    CHECK_CODE(ff_observer_update(obs, &bad, &out), FF_ERR_BAD_QUATERNION,
               "non-unit quaternion", obs);
    volts[0][2] = NAN;
    CHECK_CODE(ff_observer_update(obs, &in, &out), FF_ERR_NON_FINITE, "NaN accelerometer", obs);
    volts[0][2] = 2.0;

    const double nan_reference[3] = {0.8, NAN, 0.6};
    CHECK_CODE(ff_observer_propagate(obs, NULL), FF_ERR_NULL_POINTER, "NULL reference", obs);
    CHECK_CODE(ff_observer_propagate(obs, nan_reference), FF_ERR_NON_FINITE, "NaN reference",
               obs);
    check(ff_observer_propagate(NULL, reference) == FF_ERR_NULL_POINTER, "NULL observer", NULL);

    /* After all that, the observer runs as if nothing happened. */
    CHECK_CODE(ff_observer_update(obs, &in, &out), FF_OK, "good sample", obs);
    check(isfinite(out.force_tool[0]) && (out.status & ~(uint32_t)FF_STATUS_DEFINED) == 0,
          "finite output, no reserved status bit", NULL);
    check(ff_observer_last_error(obs)->code == FF_OK && last(obs)[0] == '\0',
          "record cleared after a success", last(obs));
    CHECK_CODE(ff_observer_propagate(obs, reference), FF_OK, "propagate", obs);
    CHECK_CODE(ff_observer_reset(obs), FF_OK, "reset", obs);
    check(ff_observer_reset(NULL) == FF_ERR_NULL_POINTER, "reset NULL", NULL);
    check(ff_error_message(NULL) != NULL && ff_observer_last_error(NULL) == NULL,
          "NULL records", ff_error_message(NULL));
    ff_observer_free(obs);

    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
