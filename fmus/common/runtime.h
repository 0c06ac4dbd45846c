/* The runtime shared by the generic FMI glue and the models: status codes, logging,
 * allocation, and the names of internal symbols.
 *
 * Internal (non-FMI) functions carry the same prefix as the FMI functions when
 * FMI2_FUNCTION_PREFIX or FMI3_FUNCTION_PREFIX is defined, so the sources of several FMUs
 * can be compiled into one program (the prefix is unset for the shared library, where
 * -fvisibility=hidden keeps every internal symbol private).
 */
#ifndef SWD_RUNTIME_H
#define SWD_RUNTIME_H

#include <stddef.h>

#if defined(FMI2_FUNCTION_PREFIX)
#define SWD_PREFIX FMI2_FUNCTION_PREFIX
#elif defined(FMI3_FUNCTION_PREFIX)
#define SWD_PREFIX FMI3_FUNCTION_PREFIX
#endif
#if defined(SWD_PREFIX)
#define SWD_PASTE(a, b) a##b
#define SWD_PASTE2(a, b) SWD_PASTE(a, b)
#define SWD_NAME(name) SWD_PASTE2(SWD_PREFIX, name)
#else
#define SWD_NAME(name) name
#endif

#define rt_log SWD_NAME(rt_log)
#define rt_alloc SWD_NAME(rt_alloc)
#define rt_free SWD_NAME(rt_free)
#define rt_strdup SWD_NAME(rt_strdup)
#define rt_error SWD_NAME(rt_error)

/* The same numbers as fmi2Status and fmi3Status (OK .. Fatal). */
typedef enum { STATUS_OK, STATUS_WARNING, STATUS_DISCARD, STATUS_ERROR, STATUS_FATAL } Status;

/* Log categories declared in modelDescription.xml, one bit each. */
enum {
    LOG_EVENTS = 1 << 0,
    LOG_STATUS_WARNING = 1 << 1,
    LOG_STATUS_DISCARD = 1 << 2,
    LOG_STATUS_ERROR = 1 << 3,
    LOG_STATUS_FATAL = 1 << 4,
    LOG_ALL = (1 << 5) - 1
};

typedef struct Runtime Runtime;

/* What the glue provides: delivery of one finished message to the importer. */
typedef void (*RuntimeLogger)(const Runtime *rt, Status status, const char *category,
                              const char *message);

struct Runtime {
    RuntimeLogger logger;
    void *(*allocate)(size_t nobj, size_t size);   /* zero-filled, like calloc */
    void (*release)(void *p);
    void *owner;                /* the glue's instance (for the logger) */
    char *instance_name;
    const char *caller;         /* the FMI function being run: the prefix of every message */
    unsigned log_mask;
    int escape_hash;            /* FMI 2 reads '#' as the start of a value-reference escape */
};

/* Error and fatal messages are always delivered, so every non-OK return carries its
 * reason; other messages only when their category is enabled. */
void rt_log(const Runtime *rt, Status status, unsigned category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
/* rt_log of an error (category logStatusError); returns STATUS_ERROR. */
Status rt_error(const Runtime *rt, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
void *rt_alloc(const Runtime *rt, size_t nobj, size_t size);
void rt_free(const Runtime *rt, void *p);
char *rt_strdup(const Runtime *rt, const char *s);

#endif
