#pragma once

// Shared by the tests that run the real binaries as child processes: ptsil-server
// (PTSIL_SERVER_BINARY) started with its output in a log file, the port it logged, its exit
// status and resident memory; ptsil-client (PTSIL_CLIENT_BINARY) run to completion.

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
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

/// Starts ptsil-server with `args`, stderr and stdout into `log`. With `huge_pages` false the
/// server runs with transparent huge pages disabled (PR_SET_THP_DISABLE, kept across exec), for
/// tests that read its RSS: khugepaged collapses the ranges the kNN graph marked MADV_HUGEPAGE
/// at any time, and one that is no longer fully resident grows RSS by up to 2 MiB at once.
inline pid_t Spawn(const std::vector<std::string>& args, const std::string& log,
                   bool huge_pages = true) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // never outlive a test that crashed
    if (!huge_pages) ::prctl(PR_SET_THP_DISABLE, 1, 0, 0, 0);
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

/// The exit status of `pid` if it exits within `seconds`; otherwise kills it (SIGKILL) and
/// returns -2. -1 if it was killed by a signal.
inline int WaitExitFor(pid_t pid, double seconds) {
  for (int i = 0; i < static_cast<int>(seconds * 100); ++i) {
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    ::usleep(10000);
  }
  ::kill(pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  return -2;
}

/// The port the server logged ("... (port N) ..."), waiting up to 30 s; 0 if none. With `pid`,
/// stops waiting as soon as that process has exited (it is left to be reaped).
inline int LoggedPort(const std::string& log, pid_t pid = -1) {
  for (int i = 0; i < 3000; ++i) {
    const std::string text = Slurp(log);
    const std::size_t at = text.find("(port ");
    if (at != std::string::npos) return std::stoi(text.substr(at + 6));
    siginfo_t info{};
    if (pid > 0 && ::waitid(P_PID, pid, &info, WEXITED | WNOHANG | WNOWAIT) == 0 &&
        info.si_pid == pid) {
      return 0;
    }
    ::usleep(10000);
  }
  return 0;
}

/// The number the server logged right after `marker`, waiting up to 30 s; 0 if none.
inline int LoggedNumberAfter(const std::string& log, const std::string& marker) {
  for (int i = 0; i < 3000; ++i) {
    const std::string text = Slurp(log);
    const std::size_t at = text.find(marker);
    if (at != std::string::npos) return std::atoi(text.c_str() + at + marker.size());
    ::usleep(10000);
  }
  return 0;
}

/// The --metrics-listen port the server logged ("metrics port N").
inline int MetricsPort(const std::string& log) { return LoggedNumberAfter(log, "(metrics port "); }

/// The --http-listen port the server logged ("web viewer on http://HOST:N/").
inline int WebPort(const std::string& log) {
  const std::string line = "web viewer on http://";
  for (int i = 0; i < 3000; ++i) {
    const std::string text = Slurp(log);
    const std::size_t at = text.find(line);
    const std::size_t end = text.find("/ (--http-listen)", at);
    if (at != std::string::npos && end != std::string::npos) {
      const std::size_t colon = text.rfind(':', end);
      return std::atoi(text.c_str() + colon + 1);
    }
    ::usleep(10000);
  }
  return 0;
}

/// Descriptors `pid` has open (entries of /proc/PID/fd), or -1 if unknown.
inline int OpenDescriptors(pid_t pid) {
  std::error_code ec;
  int n = 0;
  for (auto it = std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec);
       !ec && it != std::filesystem::directory_iterator(); it.increment(ec)) {
    ++n;
  }
  return ec ? -1 : n;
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

/// A ptsil-server binary started with `args` on a free 127.0.0.1 port with `data_dir`, no demo and
/// 2 threads, its output in `log`, and the port it logged (0 if none within 30 s). SIGKILLed by
/// the destructor unless the test reaped it and set `pid` to -1.
struct ServerProcess {
  ServerProcess(const std::string& data_dir, const std::string& log,
                const std::vector<std::string>& args = {})
      : log(log) {
    std::vector<std::string> all = {"--listen",  "127.0.0.1:0", "--data-dir", data_dir,
                                    "--no-demo", "--threads",   "2"};
    all.insert(all.end(), args.begin(), args.end());  // a later --listen wins
    pid = Spawn(all, log);
    port = LoggedPort(log, pid);
  }
  ~ServerProcess() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      WaitExit(pid);
    }
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  std::string target() const { return "127.0.0.1:" + std::to_string(port); }
  /// The exit status within `seconds` (see WaitExitFor); the process is reaped either way.
  int ExitStatus(double seconds) {
    const int status = WaitExitFor(pid, seconds);
    pid = -1;
    return status;
  }

  pid_t pid = -1;
  int port = 0;
  std::string log;
};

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
