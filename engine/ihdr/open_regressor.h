// Creating and opening regressors (IHDR or brute force), in anonymous memory or
// in a model directory:
//   DIR/prototypes.arena(.sum)  prototypes; its metadata holds kind, shape, params
//   DIR/internal.arena(.sum)    IHDR internal nodes   (ihdr only)
//   DIR/leaves.arena(.sum)      IHDR leaves           (ihdr only)
//   DIR/owners.arena(.sum)      each prototype's leaf (ihdr, format version 4)
// Formats: docs/ihdr.md.
#ifndef SAIL_ENGINE_IHDR_OPEN_REGRESSOR_H_
#define SAIL_ENGINE_IHDR_OPEN_REGRESSOR_H_

#include <memory>
#include <string>
#include <string_view>

#include "engine/ihdr/file.h"
#include "engine/ihdr/params.h"
#include "engine/regressor.h"
#include "util/status.h"

namespace sail::engine {

using ihdr::IhdrParams;

enum class RegressorKind {
  kIhdr,             // "ihdr": IhdrRegressor
  kNearestNeighbor,  // "nn": BruteForceRegressor
  kAny,              // open only: whatever the directory holds
};

std::string_view RegressorKindName(RegressorKind k) noexcept;
// "ihdr" | "nn" -> kind; anything else is kInvalidArgument.
StatusOr<RegressorKind> ParseRegressorKind(std::string_view name);

struct RegressorOptions {
  RegressorKind kind = RegressorKind::kIhdr;
  // Shape of a NEW memory. Leave x_dim = 0 to require an existing directory.
  // When opening an existing directory a non-zero shape must equal the stored one.
  RegressorShape shape;
  // Model directory; empty = anonymous memory (nothing persists).
  std::string directory;
  // Parameters of a NEW memory. An existing directory keeps its stored params.
  IhdrParams params;
  // File-system seam for fault injection; nullptr = POSIX.
  ihdr::FileSystem* fs = nullptr;
  // Format version of a NEW memory: 0 = the current one (4); 3 writes the
  // version-3 internal-node layout (docs/ihdr.md "Storage formats"), for
  // compatibility tests and the layout comparison. An existing directory
  // keeps the version it was written with.
  uint32_t format_version = 0;
};

// Opens the memory in options.directory if it holds one (verifying every
// checksum), otherwise creates a new one (creating the directory).
// Errors: kInvalidArgument (bad shape/params, kind or shape mismatch),
// kNotFound (no model in the directory and x_dim == 0), kCorruption (a file
// fails its magic/version/checksum checks: "not a sail model" for foreign
// files), kUnsupported (newer format), kIOError/kNoSpace.
StatusOr<std::unique_ptr<Regressor>> OpenRegressor(const RegressorOptions& options);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_IHDR_OPEN_REGRESSOR_H_
