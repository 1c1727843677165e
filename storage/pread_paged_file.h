// sail::storage::PreadPagedFile: a PagedFile over a file that someone else
// writes (typically through its own MAP_SHARED mapping, e.g. an IHDR Arena:
// engine/ihdr/arena.h). Pages are read with pread, which sees the owner's
// mapped stores through the page cache. The owner reports what changed, in
// its own units, as byte ranges (MarkDirty): an Arena's dirty chunk c is
// [4096 + c*records_per_chunk*stride, +records_per_chunk*stride), and its
// header page [0, 4096) changes at every Flush(). ClearDirty() (called by the
// store after a committed snapshot) forwards to on_clear, so the owner can
// clear its own bitmaps (Arena::ClearDirty).
//
// Usage per snapshot: owner Flush() (so header and side files are current),
// Refresh() (size), MarkDirty(...) for each changed range, then
// SnapshotStore::Create/Capture. Small side files (e.g. an Arena's ".sum")
// can simply MarkAllDirty() each time: unchanged pages are recognised by
// checksum and not stored again.
//
// Thread-safety: not thread-safe (the owner's thread).
#ifndef SAIL_STORAGE_PREAD_PAGED_FILE_H_
#define SAIL_STORAGE_PREAD_PAGED_FILE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "storage/paged_file.h"
#include "util/env.h"
#include "util/status.h"

namespace sail::storage {

class PreadPagedFile final : public PagedFile {
 public:
  // Opens an existing file. The dirty set starts empty. REQUIRES: valid name
  // and page size (kInvalidArgument otherwise); kNotFound if path is absent.
  static StatusOr<std::unique_ptr<PreadPagedFile>> Open(Env* env, const std::string& path, const std::string& name,
                                                        uint32_t page_size, std::function<void()> on_clear = {});

  // Re-reads the file's size (after the owner grew or shrank it).
  Status Refresh();
  // Marks the pages overlapping [offset, offset+length) dirty; the range may
  // extend past the current size (it is clipped).
  void MarkDirty(uint64_t offset, uint64_t length);
  void MarkAllDirty();

  const std::string& name() const override { return name_; }
  uint32_t page_size() const override { return page_size_; }
  uint64_t size() const override { return size_; }
  std::vector<uint64_t> DirtyPages() const override;
  Status ReadPage(uint64_t index, char* out) const override;
  void ClearDirty() override;

 private:
  PreadPagedFile(Env* env, std::string path, std::string name, uint32_t page_size, std::function<void()> on_clear)
      : env_(env), path_(std::move(path)), name_(std::move(name)), page_size_(page_size),
        on_clear_(std::move(on_clear)) {}
  Env* env_;
  std::string path_;
  std::string name_;
  uint32_t page_size_;
  std::function<void()> on_clear_;
  uint64_t size_ = 0;
  std::unique_ptr<RandomAccessFile> file_;
  std::vector<uint64_t> dirty_;  // bitmap, grown on demand
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_PREAD_PAGED_FILE_H_
