#include "storage/pread_paged_file.h"

#include <algorithm>
#include <bit>
#include <cstring>

namespace sail::storage {

StatusOr<std::unique_ptr<PreadPagedFile>> PreadPagedFile::Open(Env* env, const std::string& path,
                                                               const std::string& name, uint32_t page_size,
                                                               std::function<void()> on_clear) {
  if (!IsValidPagedFileName(name)) return Status::InvalidArgument("paged file: invalid name '" + name + "'");
  if (page_size == 0 || page_size % kSlotBytes != 0 || page_size > kMaxPageBytes) {
    return Status::InvalidArgument("paged file " + name + ": page size must be a multiple of 4096 up to 1 MiB");
  }
  std::unique_ptr<PreadPagedFile> f(new PreadPagedFile(env, path, name, page_size, std::move(on_clear)));
  SAIL_ASSIGN_OR_RETURN(f->file_, env->NewRandomAccessFile(path));
  SAIL_RETURN_IF_ERROR(f->Refresh());
  return f;
}

Status PreadPagedFile::Refresh() {
  SAIL_ASSIGN_OR_RETURN(size_, env_->GetFileSize(path_));
  const uint64_t pages = (size_ + page_size_ - 1) / page_size_;
  dirty_.resize(std::max<size_t>(dirty_.size(), (pages + 63) / 64), 0);
  return Status::Ok();
}

void PreadPagedFile::MarkDirty(uint64_t offset, uint64_t length) {
  if (length == 0) return;
  const uint64_t first = offset / page_size_, last = (offset + length - 1) / page_size_;
  if (dirty_.size() < (last + 64) / 64) dirty_.resize((last + 64) / 64, 0);
  for (uint64_t p = first; p <= last; ++p) dirty_[p / 64] |= uint64_t{1} << (p % 64);
}

void PreadPagedFile::MarkAllDirty() { MarkDirty(0, std::max<uint64_t>(size_, 1)); }

std::vector<uint64_t> PreadPagedFile::DirtyPages() const {
  const uint64_t pages = (size_ + page_size_ - 1) / page_size_;
  std::vector<uint64_t> out;
  for (size_t w = 0; w < dirty_.size(); ++w) {
    uint64_t bits = dirty_[w];
    while (bits != 0) {
      const uint64_t p = w * 64 + static_cast<uint64_t>(std::countr_zero(bits));
      if (p >= pages) return out;
      out.push_back(p);
      bits &= bits - 1;
    }
  }
  return out;
}

Status PreadPagedFile::ReadPage(uint64_t index, char* out) const {
  const uint64_t off = index * page_size_;
  if (off >= size_) return Status::OutOfRange(name_ + ": page " + std::to_string(index) + " past end of file");
  const size_t want = static_cast<size_t>(std::min<uint64_t>(page_size_, size_ - off));
  size_t got = 0;
  SAIL_RETURN_IF_ERROR(file_->Read(off, want, out, &got));
  if (got != want) {
    return Status::FailedPrecondition(name_ + ": file shrank under the snapshot (call Refresh after resizing)");
  }
  if (got < page_size_) std::memset(out + got, 0, page_size_ - got);
  return Status::Ok();
}

void PreadPagedFile::ClearDirty() {
  std::fill(dirty_.begin(), dirty_.end(), 0);
  if (on_clear_) on_clear_();
}

}  // namespace sail::storage
