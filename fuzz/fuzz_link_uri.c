/* Fuzz target for the link URI parser (tn_link_uri_parse, hw/link.h), which
 * reads what users type after `tendon hw ping`, rig `uri:` fields and
 * --link options, and for tn_link_uri_check, the validator `rig check`
 * relies on. The input is the URI (cut at its first NUL). A parsed URI
 * must hold only terminated, in-bounds parts that satisfy the grammar, and
 * writing it back out must parse to the same parts; the line-settings
 * reader must accept or refuse it without crashing; the check must refuse
 * whatever the parser refuses, accept only known schemes, answer only 0,
 * TN_EINVAL or TN_ENOTSUP, always with a terminated reason, and give the
 * same verdict twice. It does not open any backend. */
#include "core/err.h"
#include "hw/link.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_part(const char *s, size_t cap) {
  if (memchr(s, '\0', cap) == NULL)
    abort();
}

static void same(const tn_link_uri *a, const tn_link_uri *b) {
  if (strcmp(a->scheme, b->scheme) || strcmp(a->target, b->target) ||
      a->n_params != b->n_params)
    abort();
  for (int i = 0; i < a->n_params; i++)
    if (strcmp(a->params[i].key, b->params[i].key) ||
        strcmp(a->params[i].value, b->params[i].value))
      abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  char *s = malloc(size + 1);
  if (!s)
    return 0;
  memcpy(s, data, size);
  s[size] = '\0';
  tn_link_uri u;
  int rc = tn_link_uri_parse(s, &u);
  char why[96];
  memset(why, 'x', sizeof why);
  int chk = tn_link_uri_check(s, NULL, why, sizeof why);
  if ((chk != 0 && chk != TN_EINVAL && chk != TN_ENOTSUP) ||
      !memchr(why, '\0', sizeof why) || (chk != 0 && why[0] == '\0') ||
      (chk == 0 && why[0] != '\0'))
    abort();
  if (tn_link_uri_check(s, NULL, NULL, 0) != chk)
    abort();
  if (rc != 0) {
    if (rc != TN_EINVAL || chk != TN_EINVAL)
      abort();
    free(s);
    return 0;
  }
  if (chk == 0) {
    int known = 0;
    for (const tn_link_ops *const *b = tn_link_backends(); *b; b++)
      known |= strcmp((*b)->scheme, u.scheme) == 0;
    if (!known)
      abort();
  }
  check_part(u.scheme, sizeof u.scheme);
  check_part(u.target, sizeof u.target);
  if (u.scheme[0] == '\0' || u.n_params < 0 ||
      u.n_params > TN_LINK_MAX_PARAMS)
    abort();
  for (const char *p = u.scheme; *p; p++)
    if (!((*p >= 'a' && *p <= 'z') || (*p >= '0' && *p <= '9')))
      abort();
  if (strchr(u.target, '?'))
    abort();
  for (int i = 0; i < u.n_params; i++) {
    const tn_link_param *kv = &u.params[i];
    check_part(kv->key, sizeof kv->key);
    check_part(kv->value, sizeof kv->value);
    if (kv->key[0] == '\0' || strpbrk(kv->key, "=&") ||
        strchr(kv->value, '&'))
      abort();
    /* The first parameter of a repeated key wins. */
    const char *v = tn_link_uri_param(&u, kv->key);
    if (!v)
      abort();
  }
  /* Round trip: scheme:target?k=v&k=v parses to the same parts. */
  size_t cap = strlen(s) + 2;
  char *back = malloc(cap);
  if (!back)
    abort();
  size_t n = (size_t)snprintf(back, cap, "%s:%s", u.scheme, u.target);
  for (int i = 0; i < u.n_params && n < cap; i++)
    n += (size_t)snprintf(back + n, cap - n, "%c%s=%s", i ? '&' : '?',
                          u.params[i].key, u.params[i].value);
  if (n >= cap)
    abort();
  tn_link_uri u2;
  if (tn_link_uri_parse(back, &u2) != 0)
    abort();
  same(&u, &u2);
  tn_line_settings ls = {.baud = 115200, .data_bits = 8, .stop_bits = 1};
  rc = tn_line_from_uri(&u, &ls);
  if (rc != 0 && rc != TN_EINVAL)
    abort();
  if (rc == 0 && (ls.baud < 50 || ls.baud > 12000000 || ls.data_bits < 5 ||
                  ls.data_bits > 8 || (ls.stop_bits != 1 && ls.stop_bits != 2)))
    abort();
  free(back);
  free(s);
  return 0;
}
