#include "engine/ihdr/open_regressor.h"

#include "engine/ihdr/brute_force.h"
#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/model_config.h"

namespace sail::engine {

using ihdr::Arena;
using ihdr::ArenaSpec;
using ihdr::ModelConfig;
using ihdr::PrototypeStore;

std::string_view RegressorKindName(RegressorKind k) noexcept {
  switch (k) {
    case RegressorKind::kIhdr: return "ihdr";
    case RegressorKind::kNearestNeighbor: return "nn";
    case RegressorKind::kAny: return "any";
  }
  return "?";
}

StatusOr<RegressorKind> ParseRegressorKind(std::string_view name) {
  if (name == "ihdr") return RegressorKind::kIhdr;
  if (name == "nn") return RegressorKind::kNearestNeighbor;
  return Status::InvalidArgument("unknown regressor '" + std::string(name) + "' (ihdr|nn)");
}

namespace {

std::string Path(const std::string& dir, const char* file) {
  return dir.empty() ? std::string() : dir + "/" + file;
}

StatusOr<std::unique_ptr<Regressor>> Build(ihdr::FileSystem* fs, const std::string& dir,
                                           const ModelConfig& config,
                                           std::unique_ptr<Arena> protos, bool create,
                                           uint32_t format_version = ihdr::kModelFormatVersion) {
  auto store = std::make_unique<PrototypeStore>(config.shape, std::move(protos));
  if (config.kind == "nn") {
    return std::unique_ptr<Regressor>(new ihdr::BruteForceRegressor(config, std::move(store)));
  }
  if (create) {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<ihdr::IhdrRegressor> r,
                          ihdr::IhdrRegressor::Create(fs, dir, config, std::move(store), format_version));
    return std::unique_ptr<Regressor>(std::move(r));
  }
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<ihdr::IhdrRegressor> r,
                        ihdr::IhdrRegressor::Open(fs, dir, config, std::move(store)));
  return std::unique_ptr<Regressor>(std::move(r));
}

}  // namespace

StatusOr<std::unique_ptr<Regressor>> OpenRegressor(const RegressorOptions& options) {
  ihdr::FileSystem* fs = options.fs != nullptr ? options.fs : ihdr::DefaultFileSystem();
  const std::string& dir = options.directory;
  const std::string proto_path = Path(dir, ihdr::kPrototypeFile);
  if (!dir.empty() && fs->Exists(proto_path)) {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<Arena> protos,
                          Arena::Open(fs, proto_path, ihdr::kPrototypeMagic, ihdr::kModelFormatVersion));
    SAIL_ASSIGN_OR_RETURN(ModelConfig config, ihdr::DecodeConfig(protos->meta(), protos->format_version()));
    if (protos->stride() != PrototypeStore::StrideFor(config.shape)) {
      return Status::Corruption(proto_path + ": record stride does not match the stored shape");
    }
    if (options.kind != RegressorKind::kAny && RegressorKindName(options.kind) != config.kind) {
      return Status::InvalidArgument("model directory " + dir + " holds a '" + config.kind +
                                     "' regressor, not '" + std::string(RegressorKindName(options.kind)) + "'");
    }
    if (options.shape.x_dim != 0 &&
        (options.shape.x_dim != config.shape.x_dim || options.shape.y_dim != config.shape.y_dim ||
         options.shape.payload_bytes != config.shape.payload_bytes)) {
      return Status::InvalidArgument("model directory " + dir + " has shape x_dim=" +
                                     std::to_string(config.shape.x_dim) + " y_dim=" +
                                     std::to_string(config.shape.y_dim) + " payload=" +
                                     std::to_string(config.shape.payload_bytes) + ", not the requested one");
    }
    return Build(fs, dir, config, std::move(protos), false);
  }
  if (options.shape.x_dim == 0) {
    return Status::NotFound(dir.empty() ? std::string("no shape given for a new memory")
                                        : "no sail model in " + dir + " (missing " + ihdr::kPrototypeFile + ")");
  }
  if (options.kind == RegressorKind::kAny) {
    return Status::InvalidArgument("a new memory needs a kind (ihdr|nn)");
  }
  ModelConfig config{std::string(RegressorKindName(options.kind)), options.shape, options.params};
  SAIL_RETURN_IF_ERROR(ihdr::ValidateConfig(config));
  const uint32_t version = options.format_version == 0 ? ihdr::kModelFormatVersion : options.format_version;
  if (version < 3 || version > ihdr::kModelFormatVersion) {
    return Status::InvalidArgument("a new memory can be written as format version 3 to " +
                                   std::to_string(ihdr::kModelFormatVersion) + ", not " + std::to_string(version));
  }
  if (!dir.empty()) SAIL_RETURN_IF_ERROR(fs->CreateDir(dir));
  ArenaSpec spec{};
  std::memcpy(spec.magic, ihdr::kPrototypeMagic, 8);
  spec.format_version = version;
  spec.oldest_readable = version;
  spec.stride = PrototypeStore::StrideFor(config.shape);
  const std::vector<std::byte> meta = ihdr::EncodeConfig(config);
  if (!dir.empty() && config.kind == "ihdr" &&
      (fs->Exists(dir + "/" + ihdr::kInternalFile) || fs->Exists(dir + "/" + ihdr::kLeafFile))) {
    return Status::Corruption(dir + ": tree files without " + ihdr::kPrototypeFile + " (not a complete sail model)");
  }
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<Arena> protos, Arena::Create(fs, proto_path, spec, meta));
  return Build(fs, dir, config, std::move(protos), true, version);
}

}  // namespace sail::engine
