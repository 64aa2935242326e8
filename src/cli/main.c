/* The tendon program: dispatches to one subcommand per file (commands.def).
 * It sets the library's log sink to stderr; the library itself never prints.
 * Whatever a command returns, standard output is flushed and checked last,
 * so output lost to a full disk or a closed terminal is never a success.
 * SIGPIPE keeps its default: a filter whose reader went away just ends. */
#include "cli/cli.h"

#include "core/log.h"

#include <stdio.h>
#include <string.h>

typedef struct command {
  const char *name;
  const char *summary;
  int (*fn)(int argc, char **argv);
} command;

static const command commands[] = {
#define TN_CMD(n, s) {#n, s, tn_cmd_##n},
#include "cli/commands.def"
#undef TN_CMD
};

static void usage(FILE *f) {
  fprintf(f, "usage: tendon <command> [options] [files]\n\ncommands:\n");
  for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
    fprintf(f, "  %-10s %s\n", commands[i].name, commands[i].summary);
  fprintf(f, "\n'tendon <command> --help' describes each command.\n"
             "Exit status: 0 done, 1 failed, 2 usage error.\n");
}

int main(int argc, char **argv) {
  tn_log_set_sink(tn_log_sink_stderr, NULL);
  tn_log_set_level(TN_LOG_WARN);
  if (argc < 2) {
    usage(stderr);
    return TN_EXIT_USAGE;
  }
  if (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h") ||
      !strcmp(argv[1], "help")) {
    usage(stdout);
    return tn_cli_finish(TN_EXIT_OK);
  }
  if (!strcmp(argv[1], "--version")) {
    printf("tendon 0.1.0\n");
    return tn_cli_finish(TN_EXIT_OK);
  }
  for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
    if (!strcmp(argv[1], commands[i].name))
      return tn_cli_finish(commands[i].fn(argc - 1, argv + 1));
  fprintf(stderr, "tendon: unknown command '%s'\n", argv[1]);
  usage(stderr);
  return TN_EXIT_USAGE;
}
