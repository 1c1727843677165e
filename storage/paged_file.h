// sail::storage::PagedFile: what the snapshot store needs from a memory file
// (an IHDR arena, or any other file of learned state): its pages and which of
// them changed since the last snapshot. The IHDR arenas implement it with a
// thin adapter over their own dirty-page tracking; MappedPagedFile below is a
// complete implementation over sail::Env (mmap MAP_SHARED + a dirty bitmap)
// used by the tests and the benchmark, and usable by any owner of a file.
//
// The dirty-set contract (what makes a snapshot cost O(changed pages)):
// DirtyPages() must include every page whose bytes may differ from the head
// snapshot's copy of this file. Pages past the head copy's end need not be
// listed (the store treats them as changed), and a file absent from the head
// snapshot is read whole. The store calls ClearDirty() after a snapshot that
// captured the file commits; after SnapshotStore::Restore the owner must
// reopen/reload the file (its bytes changed underneath) with an empty dirty set.
//
// Thread-safety: not thread-safe; the tick thread owns the file and calls
// SnapshotStore::Create between ticks.
#ifndef SAIL_STORAGE_PAGED_FILE_H_
#define SAIL_STORAGE_PAGED_FILE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "util/env.h"
#include "util/status.h"

namespace sail::storage {

inline constexpr uint32_t kSlotBytes = 4096;         // page sizes are multiples of this
inline constexpr uint32_t kMaxPageBytes = 1u << 20;  // and at most this

class PagedFile {
 public:
  virtual ~PagedFile() = default;
  // The file's name in the live directory: 1..128 of [A-Za-z0-9._-], not
  // starting with '.', or "SUBDIR/FILE" (one level, each part such a name;
  // the daemon's trees live in one subdirectory each), unique within a
  // snapshot. Constant for the object's life.
  virtual const std::string& name() const = 0;
  // A multiple of kSlotBytes, at most kMaxPageBytes. Constant.
  virtual uint32_t page_size() const = 0;
  // Current size in bytes (need not be a multiple of page_size).
  virtual uint64_t size() const = 0;
  // Sorted, duplicate-free indices of pages changed since the last ClearDirty().
  virtual std::vector<uint64_t> DirtyPages() const = 0;
  // Copies page `index` (< ceil(size/page_size)) into out[0..page_size);
  // bytes past size() read as zero.
  virtual Status ReadPage(uint64_t index, char* out) const = 0;
  virtual void ClearDirty() = 0;
};

// Validates a PagedFile name (see PagedFile::name()).
bool IsValidPagedFileName(std::string_view name);

// A file in a directory, mapped read-write (MAP_SHARED) whole, with a dirty
// bitmap. Owners write through data() and MarkDirty(), or Write().
class MappedPagedFile final : public PagedFile {
 public:
  // Opens dir/name, creating an empty file if absent. The dirty set starts
  // empty (the file is assumed equal to the head snapshot's copy, or absent
  // from it). REQUIRES: valid name and page size (else kInvalidArgument).
  static StatusOr<std::unique_ptr<MappedPagedFile>> Open(Env* env, const std::string& dir, const std::string& name,
                                                         uint32_t page_size);
  ~MappedPagedFile() override;

  // Grows (zero-filled) or shrinks the file and remaps it; pages at or past
  // the old end, and a partial last page, become dirty. data() may move. If
  // the truncate fails nothing changes; if the remap fails, data() is null
  // (and ReadPage fails) until a later Resize succeeds.
  Status Resize(uint64_t new_size);
  char* data() { return region_ ? region_->data() : nullptr; }
  const char* data() const { return region_ ? region_->data() : nullptr; }
  // Marks the pages overlapping [offset, offset+length) dirty. REQUIRES: in range.
  void MarkDirty(uint64_t offset, uint64_t length);
  // memcpy + MarkDirty. REQUIRES: offset + bytes.size() <= size().
  void Write(uint64_t offset, std::string_view bytes);
  // msync the whole mapping (not needed for snapshot correctness; see docs).
  Status Sync();

  const std::string& name() const override { return name_; }
  uint32_t page_size() const override { return page_size_; }
  uint64_t size() const override { return size_; }
  std::vector<uint64_t> DirtyPages() const override;
  Status ReadPage(uint64_t index, char* out) const override;
  void ClearDirty() override;

 private:
  MappedPagedFile(Env* env, std::string path, std::string name, uint32_t page_size)
      : env_(env), path_(std::move(path)), name_(std::move(name)), page_size_(page_size) {}
  Status Map();

  Env* env_;
  std::string path_;
  std::string name_;
  uint32_t page_size_;
  uint64_t size_ = 0;
  std::unique_ptr<MappedRegion> region_;  // null when size_ == 0
  std::vector<uint64_t> dirty_;           // bitmap, one bit per page
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_PAGED_FILE_H_
