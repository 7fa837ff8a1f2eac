#include "testlib.h"

int test_failures = 0;

int test_report(const char *name) {
  if (test_failures) {
    printf("%s: %d check(s) FAILED\n", name, test_failures);
    return 1;
  }
  printf("%s: ok\n", name);
  return 0;
}
