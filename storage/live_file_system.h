// sail::storage::LiveFileSystem: the ihdr::FileSystem the daemon gives the
// trees' live arenas (DIR/live). It forwards everything to the POSIX file
// system except the three durability calls, Fsync, SyncDir and SyncMapped,
// which do nothing.
//
// Why that is safe: the durable state is the head snapshot plus the journal
// after it (docs/storage.md, the rule at the top). The live files are a cache
// of that state: after any crash they are restored from the head with every
// page compared against its checksum (SnapshotStore::Restore, basis 0), or
// rebuilt from the journal when there is no head. Nothing ever reads them as
// durable, so syncing them only costs time on the tick thread (Agent::Flush:
// an msync of every arena and ~20 fsyncs per snapshot, 100-190 ms on the dev
// disk) and disk bandwidth the snapshot's own fdatasync competes with.
// Snapshots read the live files through the page cache (pread), which is
// coherent with the arenas' MAP_SHARED stores, so no msync is needed for them.
//
// Thread-safety: stateless; any thread. Failure: as the POSIX file system.
#ifndef SAIL_STORAGE_LIVE_FILE_SYSTEM_H_
#define SAIL_STORAGE_LIVE_FILE_SYSTEM_H_

#include <string>

#include "engine/ihdr/file.h"

namespace sail::storage {

class LiveFileSystem final : public engine::ihdr::FileSystemWrapper {
 public:
  // base: where everything but the syncs goes (nullptr = POSIX). REQUIRES:
  // base outlives this object.
  explicit LiveFileSystem(engine::ihdr::FileSystem* base = nullptr);

  Status Fsync(int fd) override;                        // no-op
  Status SyncMapped(void* addr, size_t size) override;  // no-op
  Status SyncDir(const std::string& path) override;     // no-op
};

// The process-wide instance over POSIX (never deleted).
LiveFileSystem* DefaultLiveFileSystem();

}  // namespace sail::storage

#endif  // SAIL_STORAGE_LIVE_FILE_SYSTEM_H_
