// The configuration of a model directory, stored in the metadata of its
// prototypes.arena: kind, shape and parameters (field by field, little-endian;
// docs/ihdr.md "Formats").
#ifndef SAIL_ENGINE_IHDR_MODEL_CONFIG_H_
#define SAIL_ENGINE_IHDR_MODEL_CONFIG_H_

#include <cstddef>
#include <string>
#include <vector>

#include "engine/ihdr/params.h"
#include "engine/regressor.h"
#include "util/hash.h"
#include "util/status.h"

namespace sail::engine::ihdr {

// Version 4 changed only the internal-node record layout, and version 5 only
// the tree metadata (the temporal chain) (docs/ihdr.md "Storage formats");
// version-3 and -4 models still open and keep their layout.
inline constexpr uint32_t kModelFormatVersion = 5;
// Written after the kind in a version-3 and later config (explicit layout
// tag; the config layout is the same in versions 3, 4 and 5).
inline constexpr uint32_t kConfigVersion = 3;
inline constexpr char kPrototypeMagic[8] = {'S', 'A', 'I', 'L', 'P', 'R', 'O', 'T'};
inline constexpr char kInternalMagic[8] = {'S', 'A', 'I', 'L', 'I', 'N', 'O', 'D'};
inline constexpr char kLeafMagic[8] = {'S', 'A', 'I', 'L', 'L', 'E', 'A', 'F'};
// Version 4: the prototypes' owning leaves, 1024 u32 per 4 KiB record.
inline constexpr char kOwnerMagic[8] = {'S', 'A', 'I', 'L', 'O', 'W', 'N', 'R'};
inline constexpr const char* kPrototypeFile = "prototypes.arena";
inline constexpr const char* kInternalFile = "internal.arena";
inline constexpr const char* kLeafFile = "leaves.arena";
inline constexpr const char* kOwnerFile = "owners.arena";

struct ModelConfig {
  std::string kind;  // "ihdr" or "nn"
  RegressorShape shape;
  IhdrParams params;
};

std::vector<std::byte> EncodeConfig(const ModelConfig& c);
// format_version: the version of the file the config was read from (its
// arena header); it names the layout (docs/ihdr.md "Model config").
StatusOr<ModelConfig> DecodeConfig(std::span<const std::byte> meta, uint32_t format_version);
Status ValidateConfig(const ModelConfig& c);
void HashConfig(const ModelConfig& c, Hasher& h);

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_MODEL_CONFIG_H_
