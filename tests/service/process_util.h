#pragma once

// Shared by the tests that run the real binaries as child processes: ptsil-server
// (PTSIL_SERVER_BINARY) started with its output in a log file, the port it logged, its exit
// status and resident memory; ptsil-client (PTSIL_CLIENT_BINARY) run to completion.

#include <fcntl.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace ptsil::testing {

/// The whole file, or "" if it cannot be read.
inline std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// Starts ptsil-server with `args`, stderr and stdout into `log`.
inline pid_t Spawn(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(PTSIL_SERVER_BINARY));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(PTSIL_SERVER_BINARY, argv.data());
    ::_exit(127);
  }
  return pid;
}

/// The exit status of `pid`, or -1 if it did not exit normally (e.g. killed by a signal).
inline int WaitExit(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// The port the server logged ("... (port N) ..."), waiting up to 30 s; 0 if none.
inline int LoggedPort(const std::string& log) {
  for (int i = 0; i < 3000; ++i) {
    const std::string text = Slurp(log);
    const std::size_t at = text.find("(port ");
    if (at != std::string::npos) return std::stoi(text.substr(at + 6));
    ::usleep(10000);
  }
  return 0;
}

/// The resident set size of `pid` in KiB (VmRSS in /proc/PID/status), or -1 if unknown.
inline long ResidentKiB(pid_t pid) {
  std::istringstream status(Slurp("/proc/" + std::to_string(pid) + "/status"));
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

/// What a run of the real ptsil-client binary printed and its exit status.
struct CliRun {
  int status = -1;
  std::string out, err;
};

/// Runs `ptsil-client --server SERVER ARGS` (PTSIL_CLIENT_BINARY) with no stdin, its output in
/// files under `scratch_dir`.
inline CliRun RunClientBinary(const std::string& server, const std::string& args,
                              const std::string& scratch_dir) {
  const std::string out = scratch_dir + "/stdout.txt", err = scratch_dir + "/stderr.txt";
  const std::string command = std::string(PTSIL_CLIENT_BINARY) + " --server " + server + " " +
                              args + " >" + out + " 2>" + err + " </dev/null";
  const int raw = std::system(command.c_str());
  CliRun r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = Slurp(out);
  r.err = Slurp(err);
  return r;
}

}  // namespace ptsil::testing
