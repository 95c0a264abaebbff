/* Replays a SPEC §8 log through the C ABI, sample by sample, as a controller would run the
 * observer: per row, ff_observer_update with the row's readings, then ff_observer_propagate with
 * the row's position reference.
 *
 *   replay CALIBRATION.toml LOG.csv > EST.csv
 *
 * EST.csv: t,fx_hat,fy_hat,fz_hat,status (the observer's estimate, tool frame, N; the status bit
 * flags), as `forcefuse observe` writes its observer columns. Compiled and run by
 * ffi/tests/c_abi.rs; docs/integration.md shows the commands. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "forcefuse.h"

/* Index of column `name` in the header fields, or -1. */
static int column(char **fields, int count, const char *name) {
    for (int i = 0; i < count; i++) {
        if (strcmp(fields[i], name) == 0) {
            return i;
        }
    }
    return -1;
}

/* Splits `line` in place at commas (and strips the line end); returns the field count. */
static int split(char *line, char ***fields, int *capacity) {
    int n = 0;
    line[strcspn(line, "\r\n")] = '\0';
    for (char *p = line;; p++) {
        if (n == *capacity) {
            *capacity = *capacity ? 2 * *capacity : 64;
            *fields = realloc(*fields, (size_t)*capacity * sizeof **fields);
            if (!*fields) {
                perror("realloc");
                exit(1);
            }
        }
        (*fields)[n++] = p;
        p = strchr(p, ',');
        if (!p) {
            return n;
        }
        *p = '\0';
    }
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s CALIBRATION.toml LOG.csv > EST.csv\n", argv[0]);
        return 2;
    }
    ff_error err;
    ff_observer *obs = ff_observer_new_from_file(argv[1], &err);
    if (!obs) {
        fprintf(stderr, "error %d: %s\n", err.code, ff_error_message(&err));
        return 1;
    }
    FILE *log = fopen(argv[2], "r");
    if (!log) {
        fprintf(stderr, "%s: %s\n", argv[2], strerror(errno));
        return 1;
    }

    /* The columns this program reads, by name (SPEC §8). */
    const char *base[] = {"t",  "pref_x", "pref_y", "pref_z", "p_x", "p_y", "p_z", "qw",
                          "qx", "qy",     "qz",     "fx",     "fy",  "fz"};
    enum { T, PREF = 1, P = 4, Q = 7, F = 11, BASE = 14 };
    size_t n_acc = ff_observer_accelerometer_count(obs);
    int n_cols = BASE + 3 * (int)n_acc;
    int *index = malloc((size_t)n_cols * sizeof *index);
    double *value = malloc((size_t)n_cols * sizeof *value);
    double(*volts)[3] = malloc((n_acc ? n_acc : 1) * sizeof *volts);
    char **fields = NULL;
    int capacity = 0;
    char *line = NULL;
    size_t line_size = 0;
    if (!index || !value || !volts || getline(&line, &line_size, log) < 0) {
        fprintf(stderr, "%s: empty file or out of memory\n", argv[2]);
        return 1;
    }
    int n_header = split(line, &fields, &capacity);
    char name[32];
    for (int c = 0; c < n_cols; c++) {
        if (c < BASE) {
            snprintf(name, sizeof name, "%s", base[c]);
        } else {
            snprintf(name, sizeof name, "acc%d_%c", (c - BASE) / 3 + 1, "xyz"[(c - BASE) % 3]);
        }
        index[c] = column(fields, n_header, name);
        if (index[c] < 0) {
            fprintf(stderr, "%s: no column %s (the calibration has %zu accelerometers)\n",
                    argv[2], name, n_acc);
            return 1;
        }
    }

    printf("t,fx_hat,fy_hat,fz_hat,status\n");
    long row = 0;
    while (getline(&line, &line_size, log) >= 0) {
        row++;
        int n = split(line, &fields, &capacity);
        for (int c = 0; c < n_cols; c++) {
            char *end = NULL;
            if (index[c] >= n) {
                fprintf(stderr, "%s: data row %ld has %d fields\n", argv[2], row, n);
                return 1;
            }
            value[c] = strtod(fields[index[c]], &end);
            if (end == fields[index[c]] || *end != '\0') {
                fprintf(stderr, "%s: data row %ld, column %s: not a number: '%s'\n", argv[2], row,
                        c < BASE ? base[c] : "acc*", fields[index[c]]);
                return 1;
            }
        }
        for (size_t a = 0; a < n_acc; a++) {
            for (int i = 0; i < 3; i++) {
                volts[a][i] = value[BASE + 3 * (int)a + i];
            }
        }
        ff_input in = {
            .t = value[T],
            .position = {value[P], value[P + 1], value[P + 2]},
            .orientation_wxyz = {value[Q], value[Q + 1], value[Q + 2], value[Q + 3]},
            .force = {value[F], value[F + 1], value[F + 2]},
            .accelerometer_count = n_acc,
            .accelerometers = (const double(*)[3])volts,
        };
        ff_output out;
        ff_code code = ff_observer_update(obs, &in, &out);
        if (code != FF_OK) {
            fprintf(stderr, "%s: data row %ld: error %d: %s\n", argv[2], row, code,
                    ff_error_message(ff_observer_last_error(obs)));
            return 1;
        }
        printf("%.17g,%.17g,%.17g,%.17g,%u\n", value[T], out.force_tool[0], out.force_tool[1],
               out.force_tool[2], out.status);
        /* The reference sent for the coming period: the log's, of this row. */
        const double reference[3] = {value[PREF], value[PREF + 1], value[PREF + 2]};
        code = ff_observer_propagate(obs, reference);
        if (code != FF_OK) {
            fprintf(stderr, "%s: data row %ld: error %d: %s\n", argv[2], row, code,
                    ff_error_message(ff_observer_last_error(obs)));
            return 1;
        }
    }
    ff_observer_free(obs);
    free(line);
    free(fields);
    free(volts);
    free(value);
    free(index);
    fclose(log);
    fprintf(stderr, "replayed %ld rows\n", row);
    return 0;
}
