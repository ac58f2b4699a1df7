/*
 * config.h: reading numbers out of the config_json a helictl plugin's create receives
 * (include/helictl_plugin.h). Enough JSON for {"params": {"kp": [36.0, 36.0], ...}, ...}:
 * objects, arrays, numbers, strings; no allocation. helictl writes every number as the
 * shortest text that reads back to the same double, and strtod reads it back exactly.
 * cfg_instance makes the instance a create returns.
 */
#ifndef HELICTL_EXAMPLE_CONFIG_H
#define HELICTL_EXAMPLE_CONFIG_H

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Past one JSON value starting at p (whitespace skipped); NULL if malformed. */
static inline const char *cfg_skip_value(const char *p) {
    int depth = 0;
    while (*p == ' ' || *p == '\n' || *p == '\t' || *p == '\r') p++;
    do {
        if (*p == '\0') return NULL;
        if (*p == '"') {
            for (p++; *p != '"'; p++) {
                if (*p == '\0') return NULL;
                if (*p == '\\' && p[1] != '\0') p++;
            }
        } else if (*p == '{' || *p == '[') {
            depth++;
        } else if (*p == '}' || *p == ']') {
            depth--;
        } else if (depth == 0 && (*p == ',')) {
            return p;
        }
        p++;
    } while (depth > 0 || (*p != ',' && *p != '}' && *p != ']' && *p != '\0'));
    return p;
}

/* The value of key in the object starting at obj ('{'), or NULL. */
static inline const char *cfg_find(const char *obj, const char *key) {
    size_t n = strlen(key);
    const char *p = obj;
    if (p == NULL || *p != '{') return NULL;
    p++;
    while (*p != '\0' && *p != '}') {
        while (*p == ' ' || *p == ',' || *p == '\n') p++;
        if (*p != '"') return NULL;
        const char *k = p + 1;
        const char *v = strchr(k, '"');
        if (v == NULL || v[1] != ':') return NULL;
        if ((size_t)(v - k) == n && strncmp(k, key, n) == 0) return v + 2;
        p = cfg_skip_value(v + 2);
        if (p == NULL) return NULL;
    }
    return NULL;
}

/* params.<key> as two doubles: [a, b], or one number for both. Returns 0, or -1 after
   writing what is wrong into err. */
static inline int cfg_vec2(const char *json, const char *key, double out[2], char *err, size_t len) {
    const char *v = cfg_find(cfg_find(json, "params"), key);
    char *end = NULL;
    if (v == NULL) {
        snprintf(err, len, "params.%s is missing: give two numbers, e.g. %s = [1.0, 1.0]", key, key);
        return -1;
    }
    if (*v != '[') {
        out[0] = out[1] = strtod(v, &end);
        if (end == v) goto bad;
        return 0;
    }
    out[0] = strtod(v + 1, &end);
    if (end == v + 1 || *end != ',') goto bad;
    v = end + 1;
    out[1] = strtod(v, &end);
    if (end == v || *end != ']') goto bad;
    return 0;
bad:
    snprintf(err, len, "params.%s must be a number or two numbers [a, b]", key);
    return -1;
}

/* A number of the top level (e.g. "sample_period"); -1 with a message if absent. */
static inline int cfg_number(const char *json, const char *key, double *out, char *err, size_t len) {
    const char *v = cfg_find(json, key);
    char *end = NULL;
    if (v != NULL) *out = strtod(v, &end);
    if (v == NULL || end == v) {
        snprintf(err, len, "config_json has no number `%s`", key);
        return -1;
    }
    return 0;
}

/* What a create returns: a malloc'd copy of the `size` bytes at `value` (the instance's
 * state), or NULL with "out of memory" in err. */
static inline void *cfg_instance(const void *value, size_t size, char *err, size_t len) {
    void *self = malloc(size);
    if (self == NULL) {
        snprintf(err, len, "out of memory");
        return NULL;
    }
    memcpy(self, value, size);
    return self;
}

#endif
