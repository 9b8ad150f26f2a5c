#pragma once

// ptsil-client subcommands that live outside ptsil_client.cc: pictures (render, --render-dir),
// line export and load tests. Each returns the exit status; a usage error exits with status 2, any
// other failure throws (ptsil::Error, ptsil::ClientError or std::runtime_error) for main to report.

#include <string>
#include <vector>

#include <map>
#include <optional>

#include "ptsil/client.h"
#include "ptsil/render.h"

namespace ptsil::cli {

/// True when `option` (e.g. "--lines") is one of `args`.
bool HasOption(const std::vector<std::string>& args, const std::string& option);

/// `render --dataset NAME --view "..." --out FILE.png|FILE.svg [--method sgs|threshold]
/// [--threshold T] [--boundary none|front|always] [--show LAYERS] [--size WxH] [--compare]`.
int Render(Client& client, const std::vector<std::string>& args);

/// `--stream-views FILE --render-dir DIR [--dataset demo] [--method ...] [--threshold T]
/// [--boundary ...] [--show LAYERS] [--size WxH] [--compare] [--format png|svg]`: one picture per
/// view.
int RenderViews(Client& client, const std::string& views_file,
                const std::vector<std::string>& args);

/// `load [--dataset demo] [--viewers 16] [--rate 60] [--duration 10] [--views FILE]
/// [--channels C] [--method sgs|threshold] [--threshold T] [--boundary none|front|always]
/// [--orbit-deg-per-s 30] [--churn S] [--json]` against `server`: exit 0 when every stream ended OK
/// and verified, else 1.
int Load(const std::string& server, const Connection& connection,
         const std::vector<std::string>& args);

/// `export NAME --lines FILE.ply|FILE.obj [--view "ex ey ez"] [--boundary ...]
/// [--feature-threshold W]`.
int ExportLines(Client& client, const std::vector<std::string>& args);

/// Prints "ptsil-client: MESSAGE" and the --help hint to stderr and exits with status 2.
[[noreturn]] void Usage(const std::string& message);

/// Options after a subcommand: `value_options` take the next argument, `flags` stand alone,
/// anything else starting with "--" is a usage error; the rest are positionals.
class Options {
 public:
  Options(const std::vector<std::string>& args, const std::vector<std::string>& value_options,
          const std::vector<std::string>& flags);
  const std::vector<std::string>& positional() const { return positional_; }
  bool flag(const std::string& name) const { return flags_.count(name) > 0; }
  std::optional<std::string> value(const std::string& name) const;
  /// The value of `name` as a finite number; a usage error if it is not one.
  std::optional<double> number(const std::string& name) const;
  /// --method sgs|threshold (default sgs) and --threshold T in (0, 1); usage errors otherwise.
  SilhouetteMethod method() const;
  std::optional<double> threshold() const;
  /// --boundary none|front|always (default none); a usage error otherwise.
  BoundaryMode boundary() const;

 private:
  std::vector<std::string> positional_;
  std::map<std::string, std::string> values_;
  std::map<std::string, bool> flags_;
};

/// The view-independent scene of dataset `name` through Export (points, flags, feature weights;
/// with `umbrellas`, also the umbrellas, from which the boundary arcs are derived). When `out`
/// is given it receives the exported umbrellas.
Scene LoadScene(Client& client, const std::string& name, bool umbrellas, Umbrellas* out = nullptr);

/// The usage text of the commands above, appended to ptsil-client --help.
extern const char kPictureUsage[];

}  // namespace ptsil::cli
