/* Logging through a replaceable sink. The library never prints: with no sink
 * set, messages are dropped. Each source file defines TN_LOG_TAG ("link.serial")
 * before using the TN_LOG* macros. The sink may be called from any thread,
 * including the streamer's; a sink must therefore be quick and thread-safe.
 * Messages are formatted into a stack buffer (no allocation). */
#ifndef TN_CORE_LOG_H
#define TN_CORE_LOG_H

typedef enum tn_log_level {
  TN_LOG_ERROR,
  TN_LOG_WARN,
  TN_LOG_INFO,
  TN_LOG_DEBUG,
} tn_log_level;

typedef void (*tn_log_sink)(void *user, tn_log_level level, const char *tag,
                            const char *msg);

/* Set the sink (NULL drops everything) and the most verbose level passed on.
 * Call before starting threads. */
void tn_log_set_sink(tn_log_sink sink, void *user);
void tn_log_set_level(tn_log_level max_level);
int tn_log_enabled(tn_log_level level);

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
void tn_log(tn_log_level level, const char *tag, const char *fmt, ...);

/* A ready-made sink that writes "tendon: tag: warning: msg" to stderr
 * (user is ignored). For programs, not used by the library itself. */
void tn_log_sink_stderr(void *user, tn_log_level level, const char *tag,
                        const char *msg);

#define TN_LOGE(...) tn_log(TN_LOG_ERROR, TN_LOG_TAG, __VA_ARGS__)
#define TN_LOGW(...) tn_log(TN_LOG_WARN, TN_LOG_TAG, __VA_ARGS__)
#define TN_LOGI(...) tn_log(TN_LOG_INFO, TN_LOG_TAG, __VA_ARGS__)
#define TN_LOGD(...) tn_log(TN_LOG_DEBUG, TN_LOG_TAG, __VA_ARGS__)

#endif
