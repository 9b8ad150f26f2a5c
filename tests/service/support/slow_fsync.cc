// A slow disk for the tests, loaded into the real server with LD_PRELOAD: fsync and fdatasync of
// a file whose name ends in ".tmp" (the server's snapshot writes) first sleep for the number of
// milliseconds written in the file $PTSIL_SLOW_FSYNC_FILE, read anew on every call (missing,
// empty or 0: no delay). Everything else goes straight to libc.

#include <dlfcn.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <string>

namespace {

// The delay now asked for, in milliseconds.
long DelayMs() {
  const char* control = std::getenv("PTSIL_SLOW_FSYNC_FILE");
  if (control == nullptr) return 0;
  std::FILE* f = std::fopen(control, "re");
  if (f == nullptr) return 0;
  long ms = 0;
  if (std::fscanf(f, "%ld", &ms) != 1) ms = 0;
  std::fclose(f);
  return ms;
}

bool IsTemporaryFile(int fd) {
  char path[4096];
  const std::string link = "/proc/self/fd/" + std::to_string(fd);
  const ssize_t n = ::readlink(link.c_str(), path, sizeof path - 1);
  if (n < 4) return false;
  path[n] = '\0';
  return std::strcmp(path + n - 4, ".tmp") == 0;
}

void MaybeSleep(int fd) {
  if (!IsTemporaryFile(fd)) return;
  const long ms = DelayMs();
  if (ms > 0) ::usleep(static_cast<useconds_t>(ms) * 1000);
}

}  // namespace

extern "C" int fsync(int fd) {
  static auto real = reinterpret_cast<int (*)(int)>(::dlsym(RTLD_NEXT, "fsync"));
  MaybeSleep(fd);
  return real(fd);
}

extern "C" int fdatasync(int fd) {
  static auto real = reinterpret_cast<int (*)(int)>(::dlsym(RTLD_NEXT, "fdatasync"));
  MaybeSleep(fd);
  return real(fd);
}
