// Arena: fixed-stride records in one memory-mapped file (or anonymous memory).
//
// File layout (all little-endian; documented in docs/ihdr.md "Formats"):
//   [0, 4096)          ArenaHeader (magic, versions, stride, count, capacity,
//                      chunking, up to kMetaBytes of owner metadata, checksum)
//   [4096, ...)        capacity × stride bytes of records, mapped MAP_SHARED
// and a side file "<path>.sum": the XXH3 checksum (Checksum64) of every chunk of
// records_per_chunk records, written atomically at Flush(). Open() verifies the
// header checksum, the side file's own checksum and every chunk, so a flipped
// byte anywhere is reported as kCorruption. A new arena's chunk is about one
// 4 KiB page of records (max(1, 4096 / stride) records); a file keeps the
// records_per_chunk it was created with (older files: 64 KiB chunks).
//
// Change tracking: every mutable access marks its chunk in two bitmaps:
//   stale  — checksum must be recomputed at the next Flush() or HashContent()
//            (cleared by either);
//   dirty  — changed since the last ClearDirty() (for page snapshots, storage/).
//
// Spans/pointers returned by record()/mutable_record() stay valid until the next
// Append()/Reserve() (which may remap).
// Thread-safety: none; one owner.
#ifndef SAIL_ENGINE_IHDR_ARENA_H_
#define SAIL_ENGINE_IHDR_ARENA_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "engine/ihdr/file.h"
#include "util/hash.h"
#include "util/status.h"

namespace sail::engine::ihdr {

inline constexpr size_t kArenaHeaderBytes = 4096;
inline constexpr size_t kArenaMetaBytes = 3072;

struct ArenaSpec {
  char magic[8];                 // identifies the kind of file, e.g. "SAILPROT"
  uint32_t format_version = 1;   // version written
  uint32_t oldest_readable = 1;  // oldest reader version that understands it
  uint32_t stride = 0;           // bytes per record, multiple of 8
};

class Arena {
 public:
  // Creates a new, empty arena. path empty = anonymous memory (no files).
  // Fails with kFailedPrecondition if path already exists.
  static StatusOr<std::unique_ptr<Arena>> Create(FileSystem* fs, const std::string& path,
                                                 const ArenaSpec& spec,
                                                 std::span<const std::byte> meta);
  // Opens and fully verifies an existing arena. `reader_version` is the newest
  // format this code reads; a file whose oldest_readable > reader_version is
  // kUnsupported, a wrong magic or any checksum mismatch is kCorruption.
  static StatusOr<std::unique_ptr<Arena>> Open(FileSystem* fs, const std::string& path,
                                               const char (&magic)[8], uint32_t reader_version);
  ~Arena();
  Arena(const Arena&) = delete;
  Arena& operator=(const Arena&) = delete;

  uint64_t size() const noexcept { return count_; }
  uint32_t stride() const noexcept { return stride_; }
  uint32_t format_version() const noexcept { return version_; }
  bool anonymous() const noexcept { return fd_ < 0; }

  // REQUIRES: i < size().
  const std::byte* record(uint64_t i) const noexcept { return base_ + i * stride_; }
  std::byte* mutable_record(uint64_t i) noexcept {
    MarkChanged(i);
    return base_ + i * stride_;
  }
  // Marks record i changed without touching it (e.g. when a writable span is
  // handed to an owner who writes later).
  void MarkChanged(uint64_t i) noexcept {
    const uint64_t c = i / records_per_chunk_;
    stale_[c >> 6] |= 1ull << (c & 63);
    dirty_[c >> 6] |= 1ull << (c & 63);
  }

  // Appends one zero-filled record and returns its index. May remap.
  // Failure (kNoSpace/kIOError): nothing appended.
  StatusOr<uint64_t> Append();
  // Makes room for at least n records without remapping until then.
  Status Reserve(uint64_t n);
  // Makes room for n more records beyond size(), growing by Append()'s policy
  // (so a caller that reserves before every change grows the file as often as
  // Append alone would). Until n more records are appended, Append() neither
  // fails nor remaps. Failure (kNoSpace/kIOError): the records, size() and
  // the mapping are unchanged.
  Status ReserveAhead(uint64_t n);
  // Append()s that had to grow the mapping themselves (each such growth can
  // fail or remap); for tests and benchmarks of the reserve-first rule.
  uint64_t append_growths() const noexcept { return append_growths_; }

  // Relabels the file's versions (written at the next Flush()), for an owner
  // that upgrades an older file it opened by writing the newer layout.
  void SetVersion(uint32_t format_version, uint32_t oldest_readable) noexcept {
    version_ = format_version;
    oldest_ = oldest_readable;
  }
  std::span<const std::byte> meta() const noexcept { return {meta_.data(), meta_.size()}; }
  // REQUIRES: m.size() <= kArenaMetaBytes. Written to the file at Flush().
  void SetMeta(std::span<const std::byte> m);

  // Recomputes stale checksums, syncs the records, writes the side file and the
  // header. No-op for anonymous arenas except clearing the stale bits.
  Status Flush();

  // Folds the records' content into h: "sail.arena.v1", stride, count,
  // records_per_chunk, then the Checksum64 of every chunk in order. Only the
  // chunks marked since the last Flush()/HashContent() are checksummed again
  // (the others' checksums are kept current in memory), so the cost follows
  // what changed plus 8 bytes per chunk. Equal records (and chunking) give an
  // equal hash whether the arena was just written, reopened or restored.
  // Not thread-safe even though const (it refreshes the checksum cache).
  void HashContent(Hasher& h) const noexcept;

  uint32_t records_per_chunk() const noexcept { return records_per_chunk_; }
  uint64_t chunk_count() const noexcept { return (count_ + records_per_chunk_ - 1) / records_per_chunk_; }
  // Bit c set: chunk c changed since ClearDirty().
  const std::vector<uint64_t>& dirty_chunks() const noexcept { return dirty_; }
  void ClearDirty() noexcept;
  uint64_t mapped_bytes() const noexcept { return mapped_; }
  const std::string& path() const noexcept { return path_; }

 private:
  Arena(FileSystem* fs, std::string path) : fs_(fs), path_(std::move(path)) {}
  Status MapCapacity(uint64_t capacity);
  uint64_t GrowthStep() const noexcept;
  Status WriteHeader();
  uint64_t ChunkChecksum(uint64_t c) const noexcept;
  // Recomputes the checksum of every stale chunk below chunk_count() and
  // clears the stale bits.
  void RefreshSums() const noexcept;
  void GrowBitmaps();

  FileSystem* fs_;
  std::string path_;
  int fd_ = -1;
  char magic_[8] = {};
  uint32_t version_ = 0, oldest_ = 0;
  uint32_t stride_ = 0;
  uint32_t records_per_chunk_ = 1;
  uint64_t count_ = 0;
  uint64_t capacity_ = 0;
  std::byte* base_ = nullptr;
  uint64_t mapped_ = 0;
  uint64_t append_growths_ = 0;
  std::vector<std::byte> meta_;
  // sums_ (and the stale bits saying which entries are out of date) are a
  // cache of the records' content, refreshed by the const HashContent().
  mutable std::vector<uint64_t> sums_;
  mutable std::vector<uint64_t> stale_;
  std::vector<uint64_t> dirty_;
};

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_ARENA_H_
