#include "storage/live_file_system.h"

namespace sail::storage {

LiveFileSystem::LiveFileSystem(engine::ihdr::FileSystem* base)
    : FileSystemWrapper(base != nullptr ? base : engine::ihdr::DefaultFileSystem()) {}

// The live files are a cache of head + journal: never synced (header comment).
Status LiveFileSystem::Fsync(int) { return Status::Ok(); }
Status LiveFileSystem::SyncMapped(void*, size_t) { return Status::Ok(); }
Status LiveFileSystem::SyncDir(const std::string&) { return Status::Ok(); }

LiveFileSystem* DefaultLiveFileSystem() {
  static LiveFileSystem* fs = new LiveFileSystem();
  return fs;
}

}  // namespace sail::storage
