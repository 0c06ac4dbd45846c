/* Logging and allocation for the glue and the models (see runtime.h). */
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "runtime.h"

static const char *category_name(unsigned category)
{
    switch (category) {
    case LOG_EVENTS: return "logEvents";
    case LOG_STATUS_WARNING: return "logStatusWarning";
    case LOG_STATUS_DISCARD: return "logStatusDiscard";
    case LOG_STATUS_FATAL: return "logStatusFatal";
    default: return "logStatusError";
    }
}

static void deliver(const Runtime *rt, Status status, unsigned category, const char *fmt,
                    va_list ap)
{
    char raw[640], msg[1280];
    size_t j = 0;
    int used = 0;
    int always = status == STATUS_ERROR || status == STATUS_FATAL;

    if (rt == NULL || rt->logger == NULL) return;
    if (!always && !(rt->log_mask & category)) return;
    if (rt->caller != NULL) used = snprintf(raw, sizeof raw, "%s: ", rt->caller);
    if (used < 0 || (size_t)used >= sizeof raw) used = 0;
    vsnprintf(raw + used, sizeof raw - (size_t)used, fmt, ap);
    for (size_t i = 0; raw[i] != '\0' && j + 2 < sizeof msg; ++i) {
        if (raw[i] == '#' && rt->escape_hash) msg[j++] = '#';
        msg[j++] = raw[i];
    }
    msg[j] = '\0';
    rt->logger(rt, status, category_name(category), msg);
}

void rt_log(const Runtime *rt, Status status, unsigned category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    deliver(rt, status, category, fmt, ap);
    va_end(ap);
}

Status rt_error(const Runtime *rt, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    deliver(rt, STATUS_ERROR, LOG_STATUS_ERROR, fmt, ap);
    va_end(ap);
    return STATUS_ERROR;
}

void *rt_alloc(const Runtime *rt, size_t nobj, size_t size)
{
    if (nobj == 0 || size == 0) return NULL;
    if (nobj > SIZE_MAX / size) return NULL;
    return rt->allocate(nobj, size);
}

void rt_free(const Runtime *rt, void *p)
{
    if (p != NULL) rt->release(p);
}

char *rt_strdup(const Runtime *rt, const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = (char *)rt_alloc(rt, n, 1);
    if (d != NULL) memcpy(d, s, n);
    return d;
}
