// ptsil-client load: the load generator of ptsil/load.h on the command line.

#include <unistd.h>

#include <cmath>
#include <cstdio>

#include "commands.h"
#include "ptsil/load.h"

namespace ptsil::cli {
namespace {

int PositiveInt(const Options& o, const std::string& name, int fallback, int max) {
  const auto v = o.number(name);
  if (!v) return fallback;
  if (*v != std::floor(*v) || *v < 1 || *v > max) {
    Usage(name + " must be an integer in [1, " + std::to_string(max) + "]");
  }
  return static_cast<int>(*v);
}

void PrintReport(const LoadOptions& o, const LoadReport& r) {
  const char* boundary = o.boundary == BoundaryMode::kAlwaysOn      ? "always"
                         : o.boundary == BoundaryMode::kFrontFacing ? "front"
                                                                    : "none";
  std::printf(
      "load: %d viewers on %d channels, %g Hz each for %.1f s, dataset %s (%s, boundary %s)\n",
      r.viewers, r.channels, r.rate_hz, r.duration_s, o.dataset.c_str(),
      o.method == SilhouetteMethod::kSgs ? "sgs" : "threshold", boundary);
  std::printf(
      "  views       %llu sent, %llu answered (%.1f Hz per viewer), %llu coalesced by "
      "the server, %llu skipped by the client\n",
      static_cast<unsigned long long>(r.sent), static_cast<unsigned long long>(r.answered),
      r.achieved_hz, static_cast<unsigned long long>(r.coalesced),
      static_cast<unsigned long long>(r.skipped));
  std::printf(
      "  latency ms  p50 %.3f  p95 %.3f  p99 %.3f  max %.3f  (server compute p50 %.3f, "
      "p99 %.3f)\n",
      r.p50_ms, r.p95_ms, r.p99_ms, r.max_ms, r.server_p50_ms, r.server_p99_ms);
  std::printf("  silhouette  %.0f ids on average\n", r.mean_set_size);
  std::printf("  deltas      %.1f bytes each, %.2f bytes per id (%s ids)\n", r.bytes_per_delta,
              r.bytes_per_id, r.compact_ids ? "Rice-coded" : "plain");
  std::printf("  streams     %llu opened, %llu verified against GetSilhouette, %llu mismatched\n",
              static_cast<unsigned long long>(r.streams),
              static_cast<unsigned long long>(r.verified_streams),
              static_cast<unsigned long long>(r.mismatched_streams));
  std::printf("  reconnects  %llu (streams whose server went away, replaced)\n",
              static_cast<unsigned long long>(r.reconnects));
  std::printf("  errors      ");
  if (r.errors.empty()) std::printf("none");
  for (const auto& [code, count] : r.errors) {
    std::printf("%s %llu  ", code.c_str(), static_cast<unsigned long long>(count));
  }
  std::printf("\n  result      %s\n", r.verified ? "verified" : "NOT verified");
}

}  // namespace

int Load(const std::string& server, const Connection& connection,
         const std::vector<std::string>& args) {
  const Options o(args,
                  {"--dataset", "--viewers", "--rate", "--duration", "--views", "--channels",
                   "--method", "--threshold", "--boundary", "--orbit-deg-per-s", "--churn"},
                  {"--json", "--plain-ids"});
  if (!o.positional().empty()) Usage("unexpected argument '" + o.positional()[0] + "' for load");
  LoadOptions l;
  l.dataset = o.value("--dataset").value_or("demo");
  l.viewers = PositiveInt(o, "--viewers", l.viewers, kMaxLoadViewers);
  l.channels = PositiveInt(o, "--channels", 0, kMaxLoadViewers);
  if (l.channels > l.viewers) Usage("--channels must not exceed --viewers");
  if (const auto v = o.number("--rate")) {
    if (!(*v > 0 && *v <= 1000)) Usage("--rate must be in (0, 1000] Hz");
    l.rate_hz = *v;
  }
  if (const auto v = o.number("--duration")) {
    if (!(*v > 0 && *v <= 86400)) Usage("--duration must be in (0, 86400] seconds");
    l.duration_s = *v;
  }
  l.method = o.method();
  l.threshold = o.threshold();
  l.boundary = o.boundary();
  l.compact_ids = !o.flag("--plain-ids");
  if (const auto v = o.number("--orbit-deg-per-s")) l.orbit_deg_per_s = *v;
  if (const auto v = o.number("--churn")) {
    if (!(*v >= 0)) Usage("--churn must be >= 0 seconds");
    l.churn_s = *v;
  }
  if (const auto views = o.value("--views")) {
    for (const Camera& c : ReadViewsFile(*views)) l.views.push_back(c.eye);
  }
  const bool json = o.flag("--json");

  // Progress on a terminal only, so scripts and --json get the report alone.
  const bool live = ::isatty(STDERR_FILENO) == 1;
  l.connection = connection;
  const LoadReport report = RunLoad(server, l, [&](double t, const LoadReport& r) {
    if (!live) return;
    std::fprintf(stderr, "\r%5.0f s  %llu sent, %llu answered", t,
                 static_cast<unsigned long long>(r.sent),
                 static_cast<unsigned long long>(r.answered));
    std::fflush(stderr);
  });
  if (live) std::fputc('\n', stderr);
  if (json) {
    std::printf("%s\n", LoadReportJson(report).c_str());
  } else {
    PrintReport(l, report);
  }
  return report.verified ? 0 : 1;
}

}  // namespace ptsil::cli
