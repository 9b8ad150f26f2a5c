// ptsil-client: the command line over ptsil::Client, as ../shared/CONTRACT.md specifies it.
// Exit status: 0 success, 1 failure (bad input file, server error, dataset FAILED), 2 usage.

#include <unistd.h>

#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "commands.h"
#include "ptsil/client.h"
#include "ptsil/error.h"
#include "ptsil/health.h"
#include "ptsil/io.h"

namespace {

constexpr char kUsage[] = R"(usage: ptsil-client [--server HOST:PORT] COMMAND [options]

  ingest FILE [--name NAME] [--k 16] [--omega-deg 30] [--omega-t-deg 10] [--phi-deg 150]
              [--gamma 2] [--jet-smoothing 0]
      Upload a PLY, XYZ or OFF cloud, wait until it is READY, print a summary.
      NAME defaults to the file name without its extension. --jet-smoothing N denoises a
      noisy scan with N rounds (0..16; 4 is a good start) before the reconstruction; leave
      it 0 for mesh vertices and clean clouds.
  list                      List the datasets.
  info NAME                 Show one dataset's state, parameters and statistics.
  delete NAME               Delete a dataset (from memory and disk).
  health [--service NAME] [--timeout S]
      Ask grpc.health.v1.Health/Check (NAME "" = the whole server, the default, or
      ptsil.v1.Silhouettes; S default 5): prints SERVING or NOT_SERVING, exit status 0 only
      for SERVING (a container's or a probe's health check).
  export NAME --out FILE.ply [--faces]
      Write one vertex per point (x y z nx ny nz boundary feature umbrellas); with --faces
      also every umbrella triangle.
  --stream-views FILE [--dataset demo] [--method sgs|threshold] [--threshold T]
                 [--boundary none|front|always] [--full] [--arcs] [--plain-ids]
                 [--out FILE.jsonl]
      Send each view of FILE (lines "ex ey ez [tx ty tz [ux uy uz [fov_deg]]]") on one
      stream and write one JSON object per view. Deltas travel with Rice-coded ids unless
      --plain-ids (the output is the same).
      --boundary: how boundary edges take part in the silhouette test (paper §3). none (the
      default): the silhouette is the contour generator, the points whose umbrella faces are
      both front- and back-facing; boundaries are their own curve class (export flags,
      boundary arcs, pictures). front: also points with a boundary edge whose face is
      front-facing. always: also every point with a boundary edge.

  load [--dataset demo] [--viewers 16] [--rate 60] [--duration 10] [--views FILE]
       [--channels C] [--method sgs|threshold] [--threshold T]
       [--boundary none|front|always] [--orbit-deg-per-s 30] [--churn S] [--plain-ids]
       [--json]
      N concurrent view streams sending views at HZ each for S seconds (an orbit around the
      dataset, each viewer at its own phase, distance and elevation, or FILE's views), then
      a report: views sent and answered, achieved rate, latency from view sent to delta
      received (p50, p95, p99, max), coalesced views, errors by status code, and whether
      every stream's set equals GetSilhouette, and the deltas' size on the wire (bytes per
      delta and per id). --churn S: streams are replaced every S seconds. --plain-ids: ask
      for plain id lists instead of Rice-coded ones, to compare. Exit status 1 unless every
      stream ended OK and verified.

global options (before or after the command):
  --server HOST:PORT        default $PTSIL_SERVER, else 127.0.0.1:50051
  --tls-ca FILE             use TLS; FILE is the PEM CA that signed the server's certificate
  --tls-cert FILE --tls-key FILE
                            a client certificate and its key, for servers that require one
  --token-file FILE         send FILE's first line as "authorization: Bearer TOKEN"
                            (default: $PTSIL_TOKEN, if set)

Exit status: 0 success, 1 failure, 2 usage error.
)";

// A failure reported as "ptsil-client: <message>" with exit status 1.
struct Failure {
  std::string message;
};

using ptsil::cli::Usage;
using Args = ptsil::cli::Options;

// "[#####.....]  42% label" on stderr, redrawn in place; only on a terminal.
class ProgressBar {
 public:
  ProgressBar() : enabled_(::isatty(STDERR_FILENO) == 1) {}
  ~ProgressBar() { Done(); }
  void Show(const std::string& label, double fraction) {
    if (!enabled_) return;
    const int width = 30;
    const int filled = static_cast<int>(std::clamp(fraction, 0.0, 1.0) * width + 0.5);
    std::fprintf(stderr, "\r%-14s [%s%s] %3d%%", label.c_str(), std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), static_cast<int>(fraction * 100));
    std::fflush(stderr);
    shown_ = true;
  }
  void Done() {
    if (shown_) std::fputc('\n', stderr);
    shown_ = false;
  }

 private:
  bool enabled_;
  bool shown_ = false;
};

std::string HumanBytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int u = 0;
  while (bytes >= 1024 && u < 4) {
    bytes /= 1024;
    ++u;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, u == 0 ? "%.0f %s" : "%.1f %s", bytes, units[u]);
  return buf;
}

const char* StateName(ptsil::v1::DatasetState s) {
  switch (s) {
    case ptsil::v1::DATASET_STATE_INGESTING:
      return "INGESTING";
    case ptsil::v1::DATASET_STATE_PREPROCESSING:
      return "PREPROCESSING";
    case ptsil::v1::DATASET_STATE_READY:
      return "READY";
    case ptsil::v1::DATASET_STATE_FAILED:
      return "FAILED";
    default:
      return "UNSPECIFIED";
  }
}

void PrintDataset(const ptsil::v1::Dataset& d, bool parameters) {
  const auto& s = d.stats();
  std::printf("dataset %s: %s", d.name().c_str(), StateName(d.state()));
  if (d.state() == ptsil::v1::DATASET_STATE_PREPROCESSING) {
    std::printf(" (%.0f%%)", d.progress() * 100);
  }
  std::printf("\n");
  if (d.state() == ptsil::v1::DATASET_STATE_FAILED) {
    std::printf("  reason            %s\n", d.failure_reason().c_str());
  }
  std::printf("  points            %llu\n", static_cast<unsigned long long>(s.points()));
  if (d.state() == ptsil::v1::DATASET_STATE_READY) {
    std::printf("  umbrellas         %llu (%llu faces)\n",
                static_cast<unsigned long long>(s.umbrellas()),
                static_cast<unsigned long long>(s.faces()));
    std::printf("  boundary points   %llu\n", static_cast<unsigned long long>(s.boundary_points()));
    std::printf("  multi-umbrella    %llu\n",
                static_cast<unsigned long long>(s.multi_umbrella_points()));
    std::printf("  without umbrella  %llu\n",
                static_cast<unsigned long long>(s.points_without_umbrella()));
    std::printf("  preprocessing     %.2f s\n", s.preprocessing_seconds());
    std::printf("  resident          %s\n", HumanBytes(s.resident_bytes()).c_str());
  }
  if (parameters) {
    const auto& p = d.parameters();
    std::printf(
        "  parameters        k=%u omega=%g° omega_t=%g° phi=%g° gamma=%g jet_smoothing=%u\n", p.k(),
        p.omega_deg(), p.omega_t_deg(), p.phi_deg(), p.gamma(), p.jet_smoothing());
    const auto &lo = s.bounds_min(), &hi = s.bounds_max();
    std::printf("  bounds            [%g, %g, %g] .. [%g, %g, %g]\n", lo.x(), lo.y(), lo.z(),
                hi.x(), hi.y(), hi.z());
  }
}

std::string DefaultName(const std::string& path) {
  std::string base = path.substr(path.find_last_of('/') + 1);
  const std::size_t dot = base.find_last_of('.');
  if (dot != std::string::npos && dot > 0) base = base.substr(0, dot);
  for (char& c : base) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-';
    if (!ok) c = '_';
  }
  if (base.empty() || base[0] == '.') base = "cloud" + base;
  return base.substr(0, 64);
}

int Ingest(ptsil::Client& client, const std::vector<std::string>& argv) {
  const Args args(
      argv,
      {"--name", "--k", "--omega-deg", "--omega-t-deg", "--phi-deg", "--gamma", "--jet-smoothing"},
      {});
  if (args.positional().size() != 1) Usage("ingest needs exactly one FILE");
  const std::string file = args.positional()[0];
  ptsil::v1::UmbrellaParameters p;
  if (auto k = args.number("--k")) {
    if (*k != std::floor(*k) || *k < 1) Usage("--k must be a positive integer");
    p.set_k(static_cast<std::uint32_t>(*k));
  }
  if (auto v = args.number("--omega-deg")) p.set_omega_deg(*v);
  if (auto v = args.number("--omega-t-deg")) p.set_omega_t_deg(*v);
  if (auto v = args.number("--phi-deg")) p.set_phi_deg(*v);
  if (auto v = args.number("--gamma")) p.set_gamma(*v);
  if (auto v = args.number("--jet-smoothing")) {
    if (*v != std::floor(*v) || *v < 0) Usage("--jet-smoothing must be a non-negative integer");
    p.set_jet_smoothing(static_cast<std::uint32_t>(std::min(*v, 1e9)));
  }
  const std::string name = args.value("--name").value_or(DefaultName(file));

  const ptsil::Points points = ptsil::ReadPointCloud(file);  // throws with file and line
  ProgressBar bar;
  client.Ingest(name, points, p, [&](double f) { bar.Show("uploading", f); });
  const ptsil::v1::Dataset final_state = client.Watch(name, [&](const ptsil::v1::Dataset& d) {
    if (d.state() == ptsil::v1::DATASET_STATE_PREPROCESSING)
      bar.Show("preprocessing", d.progress());
  });
  bar.Done();
  if (final_state.state() != ptsil::v1::DATASET_STATE_READY) {
    throw Failure{"dataset '" + name + "' " + StateName(final_state.state()) + ": " +
                  final_state.failure_reason()};
  }
  PrintDataset(final_state, false);
  return 0;
}

int List(ptsil::Client& client, const std::vector<std::string>& argv) {
  const Args args(argv, {}, {});
  if (!args.positional().empty()) Usage("list takes no arguments");
  const auto datasets = client.ListDatasets();
  std::printf("%-24s %-14s %10s %10s %9s\n", "NAME", "STATE", "POINTS", "UMBRELLAS", "PROGRESS");
  for (const auto& d : datasets) {
    std::printf("%-24s %-14s %10llu %10llu %8.0f%%\n", d.name().c_str(), StateName(d.state()),
                static_cast<unsigned long long>(d.stats().points()),
                static_cast<unsigned long long>(d.stats().umbrellas()), d.progress() * 100);
  }
  return 0;
}

int Info(ptsil::Client& client, const std::vector<std::string>& argv) {
  const Args args(argv, {}, {});
  if (args.positional().size() != 1) Usage("info needs exactly one NAME");
  PrintDataset(client.GetDataset(args.positional()[0]), true);
  return 0;
}

int Delete(ptsil::Client& client, const std::vector<std::string>& argv) {
  const Args args(argv, {}, {});
  if (args.positional().size() != 1) Usage("delete needs exactly one NAME");
  client.DeleteDataset(args.positional()[0]);
  std::printf("deleted %s\n", args.positional()[0].c_str());
  return 0;
}

int Export(ptsil::Client& client, const std::vector<std::string>& argv) {
  const Args args(argv, {"--out"}, {"--faces"});
  if (args.positional().size() != 1) Usage("export needs exactly one NAME");
  const auto out = args.value("--out");
  if (!out) Usage("export needs --out FILE.ply");
  const bool faces = args.flag("--faces");
  const ptsil::ExportedDataset e = client.Export(args.positional()[0], faces);
  const std::size_t n = e.points.size();
  using Type = ptsil::PlyProperty::Type;
  std::vector<ptsil::PlyProperty> props = {
      {"nx", Type::kFloat, {}},      {"ny", Type::kFloat, {}},
      {"nz", Type::kFloat, {}},      {"boundary", Type::kUChar, {}},
      {"feature", Type::kFloat, {}}, {"umbrellas", Type::kUChar, {}}};
  for (auto& p : props) p.values.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) props[a].values.push_back(e.umbrellas.normals[i][a]);
    props[3].values.push_back((e.umbrellas.flags[i] & ptsil::kBoundary) ? 1 : 0);
    props[4].values.push_back(e.feature[i]);
    props[5].values.push_back(e.umbrellas.umbrella_count[i]);
  }
  std::vector<std::array<ptsil::PointId, 3>> triangles;
  if (faces) {
    for (std::size_t u = 0; u < e.umbrellas.num_umbrellas(); ++u) {
      ptsil::ForEachFace(e.umbrellas, u, [&](ptsil::PointId p, ptsil::PointId a, ptsil::PointId b) {
        triangles.push_back({p, a, b});
      });
    }
  }
  ptsil::WritePly(*out, e.points, props, triangles);
  std::printf("wrote %s: %zu vertices, %zu faces\n", out->c_str(), n, triangles.size());
  return 0;
}

void AppendNumber(std::string* out, double v) {
  char buf[32];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  out->append(buf, ec == std::errc() ? end : buf);
}

template <typename Ids>
void AppendIds(std::string* out, const Ids& ids) {
  out->push_back('[');
  bool first = true;
  for (const auto id : ids) {
    if (!first) out->append(", ");
    first = false;
    out->append(std::to_string(id));
  }
  out->push_back(']');
}

void AppendArcs(std::string* out, const std::vector<ptsil::Arc>& arcs) {
  out->push_back('[');
  for (std::size_t i = 0; i < arcs.size(); ++i) {
    if (i) out->append(", ");
    out->append("[" + std::to_string(arcs[i][0]) + ", " + std::to_string(arcs[i][1]) + "]");
  }
  out->push_back(']');
}

template <typename T>
std::vector<T> Minus(const std::vector<T>& a, const std::vector<T>& b) {
  std::vector<T> out;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
  return out;
}

int Health(const std::string& server, const ptsil::Connection& connection,
           const std::vector<std::string>& argv) {
  const Args args(argv, {"--service", "--timeout"}, {});
  if (!args.positional().empty()) Usage("unexpected argument '" + args.positional()[0] + "'");
  const double timeout_s = args.number("--timeout").value_or(5);
  if (!(timeout_s > 0 && timeout_s <= 3600)) Usage("--timeout must be in (0, 3600] seconds");
  bool serving = false;
  const grpc::Status status = ptsil::CheckHealth(
      server, connection, args.value("--service").value_or(""), timeout_s, &serving);
  if (!status.ok()) throw ptsil::ClientError(status.error_code(), status.error_message());
  std::cout << (serving ? "SERVING" : "NOT_SERVING") << "\n";
  return serving ? 0 : 1;
}

int StreamViews(ptsil::Client& client, const std::string& views_file,
                const std::vector<std::string>& argv) {
  const Args args(argv, {"--dataset", "--method", "--threshold", "--boundary", "--out"},
                  {"--full", "--arcs", "--plain-ids"});
  if (!args.positional().empty()) {
    Usage("unexpected argument '" + args.positional()[0] + "' with --stream-views");
  }
  ptsil::ViewOptions options;
  options.method = args.method();
  options.threshold = args.threshold();
  options.arcs = args.flag("--arcs");
  options.boundary = args.boundary();
  options.compact_ids = !args.flag("--plain-ids");
  const bool full = args.flag("--full");
  const std::string dataset = args.value("--dataset").value_or("demo");

  // All errors before connecting; only the eyes matter here.
  const std::vector<ptsil::Camera> views = ptsil::ReadViewsFile(views_file);
  std::ofstream file;
  const auto out_path = args.value("--out");
  if (out_path) {
    file.open(*out_path, std::ios::trunc);
    if (!file) throw Failure{"cannot create " + *out_path};
  }
  std::ostream& out = out_path ? static_cast<std::ostream&>(file) : std::cout;

  auto stream = client.OpenViewStream(dataset, options);
  std::vector<ptsil::PointId> previous;
  std::vector<ptsil::Arc> previous_arcs;
  std::string line;
  for (std::size_t seq = 0; seq < views.size(); ++seq) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::uint64_t reconnects = stream->reconnects();
    const ptsil::v1::SilhouetteDelta delta = stream->Update(views[seq].eye, seq);
    const double latency_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (stream->reconnects() != reconnects) {
      std::cerr << "ptsil-client: view " << seq << ": the stream's server went away; reconnected ("
                << stream->reconnects() << " reconnection(s) so far, " << latency_ms
                << " ms for this view)\n";
    }
    if (delta.seq() != seq) {
      throw Failure{"the server answered view " + std::to_string(seq) + " with seq " +
                    std::to_string(delta.seq())};
    }
    line.clear();
    line += "{\"seq\": " + std::to_string(seq) + ", \"eye\": [";
    for (int a = 0; a < 3; ++a) {
      if (a) line += ", ";
      AppendNumber(&line, views[seq].eye[a]);
    }
    line += "], \"added\": ";
    // Relative to the previous view also after a resync (whose delta is relative to the empty
    // set), and whichever id encoding the delta used.
    AppendIds(&line, Minus(stream->silhouette(), previous));
    line += ", \"removed\": ";
    AppendIds(&line, Minus(previous, stream->silhouette()));
    line += ", \"size\": " + std::to_string(stream->silhouette().size());
    line += ", \"latency_ms\": ";
    AppendNumber(&line, std::round(latency_ms * 1000) / 1000);
    line += ", \"server_ms\": ";
    AppendNumber(&line, std::round(delta.server_ms() * 1000) / 1000);
    if (full) {
      line += ", \"silhouette\": ";
      AppendIds(&line, stream->silhouette());
    }
    if (options.arcs) {
      line += ", \"arcs_added\": ";
      AppendArcs(&line, Minus(stream->arcs(), previous_arcs));
      line += ", \"arcs_removed\": ";
      AppendArcs(&line, Minus(previous_arcs, stream->arcs()));
    }
    line += "}\n";
    out << line;
    previous = stream->silhouette();
    previous_arcs = stream->arcs();
  }
  stream->Close();
  if (stream->reconnects() > 0) {
    std::cerr << "ptsil-client: " << views.size() << " views streamed, " << stream->reconnects()
              << " reconnection(s)\n";
  }
  out.flush();
  if (!out) throw Failure{"cannot write " + out_path.value_or("stdout")};
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const char* env = std::getenv("PTSIL_SERVER");
  std::string server = env && *env ? env : "127.0.0.1:50051";
  std::vector<std::string> rest;
  std::optional<std::string> views_file;
  std::map<std::string, std::string> security;  // --tls-ca, --tls-cert, --tls-key, --token-file
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kUsage << ptsil::cli::kPictureUsage;
      return 0;
    } else if (a == "--server") {
      if (i + 1 >= argc) Usage("--server needs HOST:PORT");
      server = argv[++i];
    } else if (a == "--tls-ca" || a == "--tls-cert" || a == "--tls-key" || a == "--token-file") {
      if (i + 1 >= argc) Usage(a + " needs FILE");
      security[a] = argv[++i];
    } else if (a == "--stream-views") {
      if (i + 1 >= argc) Usage("--stream-views needs FILE");
      views_file = argv[++i];
    } else {
      rest.push_back(a);
    }
  }
  if (security.count("--tls-cert") != security.count("--tls-key")) {
    Usage("--tls-cert and --tls-key go together");
  }
  if (security.count("--tls-cert") && !security.count("--tls-ca")) {
    Usage("--tls-cert needs --tls-ca (a client certificate is only sent over TLS)");
  }
  try {
    auto flag = [&](const char* name) {  // find, not [], so that count() stays meaningful
      const auto it = security.find(name);
      return it == security.end() ? std::string() : it->second;
    };
    const ptsil::Connection connection = ptsil::ConnectionFromFlags(
        flag("--tls-ca"), flag("--tls-cert"), flag("--tls-key"), flag("--token-file"));
    ptsil::Client client(server, connection);
    if (views_file && ptsil::cli::HasOption(rest, "--render-dir")) {
      return ptsil::cli::RenderViews(client, *views_file, rest);
    }
    if (views_file) return StreamViews(client, *views_file, rest);
    if (rest.empty()) Usage("no command given");
    const std::string command = rest[0];
    rest.erase(rest.begin());
    if (command == "ingest") return Ingest(client, rest);
    if (command == "list") return List(client, rest);
    if (command == "info") return Info(client, rest);
    if (command == "delete") return Delete(client, rest);
    if (command == "export" && ptsil::cli::HasOption(rest, "--lines")) {
      return ptsil::cli::ExportLines(client, rest);
    }
    if (command == "export") return Export(client, rest);
    if (command == "render") return ptsil::cli::Render(client, rest);
    if (command == "load") return ptsil::cli::Load(server, connection, rest);
    if (command == "health") return Health(server, connection, rest);
    Usage("unknown command '" + command + "'");
  } catch (const Failure& f) {
    std::cerr << "ptsil-client: " << f.message << "\n";
  } catch (const ptsil::ClientError& e) {
    std::cerr << "ptsil-client: " << e.code_name() << ": " << e.what();
    if (e.code() == 14) {
      std::cerr << " (is ptsil-server running at " << server
                << (security.count("--tls-ca") ? " with TLS?)" : ", without TLS?)");
    }
    std::cerr << "\n";
  } catch (const ptsil::Error& e) {
    std::cerr << "ptsil-client: " << e.what() << "\n";
  } catch (const std::exception& e) {
    std::cerr << "ptsil-client: " << e.what() << "\n";
  }
  return 1;
}
