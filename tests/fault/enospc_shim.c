// A full disk on demand, for the full-disk test (tests/fault/full_disk.sh), loaded with LD_PRELOAD.
//
// Counts the bytes written to regular files (write, pwrite, writev: what libc, libstdc++ and
// HDF5's sec2 driver use) and, once a budget is spent, fails every further write to them with
// ENOSPC, as a full file system does. Writes to pipes and terminals (stderr) are not counted, nor
// are the store's writes around the page cache (io_submit: docs/RELIABILITY.md, "A full disk").
//
//   GRANFLOW_FAULT_ENOSPC_AFTER=N    bytes that may still be written (unset: no fault, only counting)
//   GRANFLOW_FAULT_ENOSPC_MATCH=S    count and fail only files whose path contains S
//   GRANFLOW_FAULT_REPORT=FILE       at exit, append "<bytes counted> <writes refused>" to FILE,
//                                    then, for each S of GRANFLOW_FAULT_REPORT_CLASSES=S1,S2,...,
//                                    a line "S <bytes written to files whose path contains S>"
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <unistd.h>

static atomic_llong counted;  // bytes written to matching files
static atomic_llong refused;  // writes refused with ENOSPC
static atomic_int reporting;   // the report itself is never refused

static long long budget(void) {
  static long long b = -2;
  if (b == -2) {
    const char* s = getenv("GRANFLOW_FAULT_ENOSPC_AFTER");
    b = s ? atoll(s) : -1;
  }
  return b;
}

enum { kMaxClasses = 8 };
static char classes[kMaxClasses][256];
static int class_count = -1;
static atomic_llong class_bytes[kMaxClasses];

static void read_classes(void) {
  if (class_count >= 0) return;
  class_count = 0;
  const char* s = getenv("GRANFLOW_FAULT_REPORT_CLASSES");
  while (s && *s && class_count < kMaxClasses) {
    const char* end = strchr(s, ',');
    const size_t n = end ? (size_t)(end - s) : strlen(s);
    if (n > 0 && n < sizeof classes[0]) {
      memcpy(classes[class_count], s, n);
      classes[class_count++][n] = '\0';
    }
    s = end ? end + 1 : NULL;
  }
}

// 1 when fd is a regular file whose path contains GRANFLOW_FAULT_ENOSPC_MATCH (or that is unset);
// also adds `bytes` to the report classes the path falls in.
static int matches(int fd, size_t bytes) {
  struct stat st;
  if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) return 0;
  read_classes();
  const char* want = getenv("GRANFLOW_FAULT_ENOSPC_MATCH");
  const int match_all = !want || !*want;
  if (match_all && class_count == 0) return 1;
  char link[64], path[4096];
  snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
  const ssize_t n = readlink(link, path, sizeof path - 1);
  if (n < 0) return match_all;
  path[n] = '\0';
  for (int k = 0; k < class_count; ++k)
    if (strstr(path, classes[k])) atomic_fetch_add(&class_bytes[k], (long long)bytes);
  return match_all || strstr(path, want) != NULL;
}

// 1 when the write of `bytes` to fd must fail; counts it otherwise.
static int refuse(int fd, size_t bytes) {
  if (atomic_load(&reporting) || !matches(fd, bytes)) return 0;
  const long long b = budget();
  const long long before = atomic_fetch_add(&counted, (long long)bytes);
  if (b >= 0 && before + (long long)bytes > b) {
    atomic_fetch_sub(&counted, (long long)bytes);
    atomic_fetch_add(&refused, 1);
    errno = ENOSPC;
    return 1;
  }
  return 0;
}

ssize_t write(int fd, const void* buf, size_t n) {
  static ssize_t (*real)(int, const void*, size_t);
  if (!real) real = (ssize_t(*)(int, const void*, size_t))dlsym(RTLD_NEXT, "write");
  if (refuse(fd, n)) return -1;
  return real(fd, buf, n);
}

ssize_t pwrite(int fd, const void* buf, size_t n, off_t offset) {
  static ssize_t (*real)(int, const void*, size_t, off_t);
  if (!real) real = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite");
  if (refuse(fd, n)) return -1;
  return real(fd, buf, n, offset);
}

ssize_t pwrite64(int fd, const void* buf, size_t n, off_t offset) {
  static ssize_t (*real)(int, const void*, size_t, off_t);
  if (!real) real = (ssize_t(*)(int, const void*, size_t, off_t))dlsym(RTLD_NEXT, "pwrite64");
  if (refuse(fd, n)) return -1;
  return real(fd, buf, n, offset);
}

ssize_t writev(int fd, const struct iovec* iov, int count) {
  static ssize_t (*real)(int, const struct iovec*, int);
  if (!real) real = (ssize_t(*)(int, const struct iovec*, int))dlsym(RTLD_NEXT, "writev");
  size_t n = 0;
  for (int k = 0; k < count; ++k) n += iov[k].iov_len;
  if (refuse(fd, n)) return -1;
  return real(fd, iov, count);
}

__attribute__((destructor)) static void report(void) {
  const char* file = getenv("GRANFLOW_FAULT_REPORT");
  if (!file) return;
  atomic_store(&reporting, 1);
  FILE* f = fopen(file, "a");
  if (!f) return;
  fprintf(f, "%lld %lld\n", (long long)atomic_load(&counted), (long long)atomic_load(&refused));
  read_classes();
  for (int k = 0; k < class_count; ++k) fprintf(f, "%s %lld\n", classes[k], (long long)atomic_load(&class_bytes[k]));
  fclose(f);
}
