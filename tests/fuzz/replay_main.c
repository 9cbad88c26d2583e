/* Replays fuzz inputs through a target without libFuzzer (any compiler, e.g. gcc with
 * -fsanitize=address,undefined): every file named on the command line; exit 0 when all ran clean. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int main(int argc, char **argv) {
  static uint8_t buf[1 << 20];
  int i;
  for (i = 1; i < argc; ++i) {
    FILE *f = fopen(argv[i], "rb");
    size_t n;
    if (!f) { fprintf(stderr, "%s: cannot open\n", argv[i]); return 2; }
    n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    LLVMFuzzerTestOneInput(buf, n);
  }
  printf("replayed %d inputs\n", argc - 1);
  return 0;
}
