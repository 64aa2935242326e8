/* Fuzz target for the simulator's fault-spec parser (tn_sim_fault_parse,
 * sim/fault.h), which reads `tendon sim --fault` and rig fault lists. The
 * input is the spec (cut at its first NUL). A parsed fault must be within
 * the documented ranges (kind known, probability 0..1, times not negative,
 * "for good" only as -1, IDs '*' or 0..253, a device name without ':' or
 * '@'), parsing must be deterministic, and a refusal is TN_EPARSE only.
 * It does not run an emulator. */
#include "core/err.h"
#include "sim/fault.h"

#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *s = malloc(size + 1);
  if (!s)
    return 0;
  memcpy(s, data, size);
  s[size] = '\0';
  tn_sim_fault f, g;
  memset(&f, 0xA5, sizeof f);
  int rc = tn_sim_fault_parse(s, &f);
  if (rc != 0) {
    if (rc != TN_EPARSE)
      abort();
    free(s);
    return 0;
  }
  if (memchr(f.device, '\0', sizeof f.device) == NULL ||
      strpbrk(f.device, ":@"))
    abort();
  switch (f.kind) {
  case TN_SIM_FAULT_DROP:
  case TN_SIM_FAULT_CORRUPT:
    if (!(f.prob >= 0 && f.prob <= 1))
      abort();
    break;
  case TN_SIM_FAULT_LATENCY:
    if (f.delay_ns < 0)
      abort();
    break;
  case TN_SIM_FAULT_SILENT:
    if (f.at_ns < 0 || f.dur_ns < -1)
      abort();
    break;
  case TN_SIM_FAULT_OVERLOAD:
  case TN_SIM_FAULT_OVERHEAT:
  case TN_SIM_FAULT_STALL:
    if (f.at_ns < 0 || (f.id != TN_SIM_FAULT_ALL_IDS && (f.id < 0 ||
                                                         f.id > 253)))
      abort();
    break;
  case TN_SIM_FAULT_BROWNOUT:
    if (f.at_ns < 0)
      abort();
    break;
  default:
    abort();
  }
  const char *name = tn_sim_fault_kind_name(f.kind);
  if (!name || !strstr(s, name))
    abort();
  memset(&g, 0x5A, sizeof g);
  if (tn_sim_fault_parse(s, &g) != 0 || g.kind != f.kind ||
      strcmp(g.device, f.device) || g.prob != f.prob ||
      g.delay_ns != f.delay_ns || g.at_ns != f.at_ns ||
      g.dur_ns != f.dur_ns || g.id != f.id)
    abort();
  free(s);
  return 0;
}
