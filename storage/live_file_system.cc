#include "storage/live_file_system.h"

namespace sail::storage {

LiveFileSystem::LiveFileSystem(engine::ihdr::FileSystem* base)
    : base_(base != nullptr ? base : engine::ihdr::DefaultFileSystem()) {}

StatusOr<int> LiveFileSystem::Open(const std::string& path, bool create) { return base_->Open(path, create); }
Status LiveFileSystem::Close(int fd) { return base_->Close(fd); }
StatusOr<uint64_t> LiveFileSystem::Size(int fd) { return base_->Size(fd); }
Status LiveFileSystem::PRead(int fd, uint64_t offset, void* data, size_t size) {
  return base_->PRead(fd, offset, data, size);
}
Status LiveFileSystem::PWrite(int fd, uint64_t offset, const void* data, size_t size) {
  return base_->PWrite(fd, offset, data, size);
}
// The live files are a cache of head + journal: never synced (header comment).
Status LiveFileSystem::Fsync(int) { return Status::Ok(); }
Status LiveFileSystem::Ftruncate(int fd, uint64_t size) { return base_->Ftruncate(fd, size); }
StatusOr<void*> LiveFileSystem::Map(int fd, uint64_t offset, size_t size) { return base_->Map(fd, offset, size); }
StatusOr<void*> LiveFileSystem::Remap(void* addr, size_t old_size, size_t new_size) {
  return base_->Remap(addr, old_size, new_size);
}
Status LiveFileSystem::Unmap(void* addr, size_t size) { return base_->Unmap(addr, size); }
Status LiveFileSystem::SyncMapped(void*, size_t) { return Status::Ok(); }
Status LiveFileSystem::Rename(const std::string& from, const std::string& to) { return base_->Rename(from, to); }
Status LiveFileSystem::CreateDir(const std::string& path) { return base_->CreateDir(path); }
bool LiveFileSystem::Exists(const std::string& path) { return base_->Exists(path); }
Status LiveFileSystem::SyncDir(const std::string&) { return Status::Ok(); }

LiveFileSystem* DefaultLiveFileSystem() {
  static LiveFileSystem* fs = new LiveFileSystem();
  return fs;
}

}  // namespace sail::storage
