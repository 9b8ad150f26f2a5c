#pragma once

// Denoising before the reconstruction: every point moved onto the osculating jet (a
// least-squares quadric height field) fitted over the points its umbrellas connect it to, a few
// times over. The paper's clouds were all smoothed first (WLOP, §6); the §4 umbrellas of a raw
// noisy cloud see each sample's offset undamped in their face planes, so the silhouette-generating
// sets widen and a point is reported far off the contour (at 0.1 × spacing of noise SGS falls
// below normal thresholding). Off by default (UmbrellaOptions::jet_smoothing, the ingest
// parameter of the same name): mesh vertices and clean scans have no noise, and the fit would move
// the vertices of a coarse tessellation, whose facets are the truth.

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Parameters of JetSmooth.
struct JetSmoothingOptions {
  int iterations = 4;  // rounds of kNN, umbrellas and projection (0: the points unchanged)
  int rings = 3;       // the fit's neighbourhood: this many rings of umbrella neighbours
  int threads = 0;     // worker threads, 0 = all cores
};

/// Throws Error(kInvalidArgument) naming the first out-of-range field (iterations in [0,
/// kMaxJetSmoothing], rings in [1, 4]).
void ValidateJetSmoothing(const JetSmoothingOptions& options);

/// The points after `options.iterations` rounds of: k nearest neighbours and the §4 umbrellas
/// (with `umbrella`, its threads replaced by options.threads) on the current positions; then every
/// point with exactly one umbrella moves along its normal onto the quadric z = a u² + b uv + c v² +
/// d u + e v + f fitted by least squares, in a frame whose z axis is its normal, to itself and its
/// umbrella neighbours up to `rings` rings out, each taken only when it has one umbrella whose
/// normal lies within ω of p's (same side of a crease) and p sees it under an elevation of at most
/// ω over its tangent plane (same sheet: §4.1's filter; close parallel sheets share normals): p
/// moves by f. Points on a sharp
/// feature (several umbrellas), without umbrella, or with fewer than kJetMinNeighbours such
/// neighbours stay, so creases, corners and the gap between close sheets are kept. Ids and order
/// are kept. Deterministic for any thread count. `progress` sees the fraction of all rounds done;
/// returning false cancels (Error(kCancelled)).
Points JetSmooth(const Points& points, const UmbrellaOptions& umbrella,
                 const JetSmoothingOptions& options = {}, const ProgressFn& progress = {});

}  // namespace ptsil
