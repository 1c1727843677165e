#include "storage/paged_file.h"

#include <algorithm>
#include <bit>
#include <cassert>
#include <cstring>

namespace sail::storage {

namespace {
bool IsValidComponent(std::string_view name) {
  if (name.empty() || name[0] == '.') return false;
  for (char c : name) {
    bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
              c == '-';
    if (!ok) return false;
  }
  return true;
}
}  // namespace

bool IsValidPagedFileName(std::string_view name) {
  if (name.empty() || name.size() > 128) return false;
  const size_t slash = name.find('/');
  if (slash == std::string_view::npos) return IsValidComponent(name);
  return IsValidComponent(name.substr(0, slash)) && IsValidComponent(name.substr(slash + 1));
}

StatusOr<std::unique_ptr<MappedPagedFile>> MappedPagedFile::Open(Env* env, const std::string& dir,
                                                                 const std::string& name, uint32_t page_size) {
  if (!IsValidPagedFileName(name)) return Status::InvalidArgument("paged file: invalid name '" + name + "'");
  if (page_size == 0 || page_size % kSlotBytes != 0 || page_size > kMaxPageBytes) {
    return Status::InvalidArgument("paged file " + name + ": page size must be a multiple of 4096 up to 1 MiB");
  }
  const std::string path = dir + "/" + name;
  if (!env->FileExists(path)) {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> f, env->NewWritableFile(path));
    SAIL_RETURN_IF_ERROR(f->Close());
  }
  std::unique_ptr<MappedPagedFile> m(new MappedPagedFile(env, path, name, page_size));
  SAIL_ASSIGN_OR_RETURN(m->size_, env->GetFileSize(path));
  SAIL_RETURN_IF_ERROR(m->Map());
  return m;
}

MappedPagedFile::~MappedPagedFile() = default;

Status MappedPagedFile::Map() {
  region_.reset();
  const uint64_t pages = (size_ + page_size_ - 1) / page_size_;
  dirty_.resize((pages + 63) / 64, 0);
  if (size_ == 0) return Status::Ok();
  SAIL_ASSIGN_OR_RETURN(region_, env_->MapFile(path_, 0, size_, /*writable=*/true));
  return Status::Ok();
}

Status MappedPagedFile::Resize(uint64_t new_size) {
  // Truncate with the old mapping still in place (nothing touches it until
  // the remap), so a failed truncate leaves the object exactly as it was.
  SAIL_RETURN_IF_ERROR(env_->TruncateFile(path_, new_size));
  const uint64_t old_size = size_;
  size_ = new_size;
  const uint64_t pages = (size_ + page_size_ - 1) / page_size_;
  dirty_.resize((pages + 63) / 64, 0);
  uint64_t first = std::min(old_size, new_size) / page_size_;  // the partial page (if any) and beyond
  for (uint64_t p = first; p < pages; ++p) dirty_[p / 64] |= uint64_t{1} << (p % 64);
  // Bits of pages that no longer exist are cleared so DirtyPages stays in range.
  for (uint64_t p = pages; p < dirty_.size() * 64; ++p) dirty_[p / 64] &= ~(uint64_t{1} << (p % 64));
  // If the remap fails, data() is null and ReadPage fails until a Resize succeeds.
  return Map();
}

void MappedPagedFile::MarkDirty(uint64_t offset, uint64_t length) {
  assert(offset + length <= size_);
  if (length == 0) return;
  const uint64_t first = offset / page_size_, last = (offset + length - 1) / page_size_;
  for (uint64_t p = first; p <= last; ++p) dirty_[p / 64] |= uint64_t{1} << (p % 64);
}

void MappedPagedFile::Write(uint64_t offset, std::string_view bytes) {
  assert(offset + bytes.size() <= size_);
  if (bytes.empty()) return;
  std::memcpy(region_->data() + offset, bytes.data(), bytes.size());
  MarkDirty(offset, bytes.size());
}

Status MappedPagedFile::Sync() { return region_ ? region_->Sync(0, size_) : Status::Ok(); }

std::vector<uint64_t> MappedPagedFile::DirtyPages() const {
  std::vector<uint64_t> out;
  for (size_t w = 0; w < dirty_.size(); ++w) {
    uint64_t bits = dirty_[w];
    while (bits != 0) {
      out.push_back(w * 64 + static_cast<uint64_t>(std::countr_zero(bits)));
      bits &= bits - 1;
    }
  }
  return out;
}

Status MappedPagedFile::ReadPage(uint64_t index, char* out) const {
  const uint64_t off = index * page_size_;
  if (off >= size_) return Status::OutOfRange(name_ + ": page " + std::to_string(index) + " past end of file");
  if (!region_) return Status::FailedPrecondition(name_ + ": not mapped (a Resize failed)");
  const uint64_t n = std::min<uint64_t>(page_size_, size_ - off);
  std::memcpy(out, region_->data() + off, n);
  if (n < page_size_) std::memset(out + n, 0, page_size_ - n);
  return Status::Ok();
}

void MappedPagedFile::ClearDirty() { std::fill(dirty_.begin(), dirty_.end(), 0); }

}  // namespace sail::storage
