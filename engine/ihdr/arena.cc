#include "engine/ihdr/arena.h"

#include <algorithm>
#include <cstring>

#include "util/hash.h"

namespace sail::engine::ihdr {
namespace {

constexpr size_t kPage = 4096;
// One chunk ≈ one page: a changed record costs its own page in Flush(),
// HashContent() and a snapshot's diff, not 64 KiB (docs/storage.md §8c).
constexpr uint64_t kChunkTargetBytes = kPage;
constexpr uint64_t kMaxGrowthBytes = 256ull << 20;
constexpr char kSumMagic[8] = {'S', 'A', 'I', 'L', 'S', 'U', 'M', '1'};

// The first page of every arena file. Field order and sizes are frozen per
// format version (docs/ihdr.md).
struct DiskHeader {
  char magic[8];
  uint32_t format_version;
  uint32_t oldest_readable;
  uint32_t header_bytes;
  uint32_t stride;
  uint64_t count;
  uint64_t capacity;
  uint32_t records_per_chunk;
  uint32_t meta_size;
  uint64_t sums_checksum;  // Checksum64 of the whole side file
  std::byte meta[kArenaMetaBytes];
  std::byte pad[kArenaHeaderBytes - 56 - kArenaMetaBytes - 8];
  uint64_t header_checksum;  // Checksum64 of bytes [0, 4088)
};
static_assert(sizeof(DiskHeader) == kArenaHeaderBytes);

uint64_t RoundUp(uint64_t v, uint64_t a) { return (v + a - 1) / a * a; }

std::vector<std::byte> SumFile(const std::vector<uint64_t>& sums, uint64_t chunks) {
  std::vector<std::byte> out(8 + 8 + chunks * 8 + 8);
  std::byte* p = out.data();
  if (p == nullptr) return out;  // unreachable (size >= 24); silences -Wnull-dereference
  std::memcpy(p, kSumMagic, 8);
  std::memcpy(p + 8, &chunks, 8);
  if (chunks > 0) std::memcpy(p + 16, sums.data(), chunks * 8);
  const uint64_t c = Checksum64(p, out.size() - 8);
  std::memcpy(p + out.size() - 8, &c, 8);
  return out;
}

}  // namespace

Arena::~Arena() {
  if (base_ != nullptr) (void)fs_->Unmap(base_, mapped_);
  if (fd_ >= 0) (void)fs_->Close(fd_);
}

StatusOr<std::unique_ptr<Arena>> Arena::Create(FileSystem* fs, const std::string& path,
                                               const ArenaSpec& spec,
                                               std::span<const std::byte> meta) {
  if (spec.stride == 0 || spec.stride % 8 != 0) return Status::InvalidArgument("arena stride must be a positive multiple of 8");
  if (meta.size() > kArenaMetaBytes) return Status::InvalidArgument("arena metadata too large");
  std::unique_ptr<Arena> a(new Arena(fs, path));
  std::memcpy(a->magic_, spec.magic, 8);
  a->version_ = spec.format_version;
  a->oldest_ = spec.oldest_readable;
  a->stride_ = spec.stride;
  a->records_per_chunk_ = static_cast<uint32_t>(std::max<uint64_t>(1, kChunkTargetBytes / spec.stride));
  a->meta_.assign(meta.begin(), meta.end());
  if (!path.empty()) {
    if (fs->Exists(path)) return Status::FailedPrecondition(path + " already exists");
    SAIL_ASSIGN_OR_RETURN(a->fd_, fs->Open(path, true));
  }
  SAIL_RETURN_IF_ERROR(a->MapCapacity(a->records_per_chunk_));
  SAIL_RETURN_IF_ERROR(a->Flush());
  return a;
}

StatusOr<std::unique_ptr<Arena>> Arena::Open(FileSystem* fs, const std::string& path,
                                             const char (&magic)[8], uint32_t reader_version) {
  std::unique_ptr<Arena> a(new Arena(fs, path));
  SAIL_ASSIGN_OR_RETURN(a->fd_, fs->Open(path, false));
  SAIL_ASSIGN_OR_RETURN(uint64_t file_size, fs->Size(a->fd_));
  if (file_size < kArenaHeaderBytes) return Status::Corruption(path + ": shorter than an arena header");
  auto h = std::make_unique<DiskHeader>();
  SAIL_RETURN_IF_ERROR(fs->PRead(a->fd_, 0, h.get(), sizeof(DiskHeader)));
  if (std::memcmp(h->magic, magic, 8) != 0) {
    return Status::Corruption(path + ": not a sail " + std::string(magic, 8) + " file (bad magic)");
  }
  if (Checksum64(h.get(), offsetof(DiskHeader, header_checksum)) != h->header_checksum) {
    return Status::Corruption(path + ": header checksum mismatch");
  }
  if (h->oldest_readable > reader_version) {
    return Status::Unsupported(path + ": format version " + std::to_string(h->format_version) +
                               " needs a newer reader");
  }
  if (h->header_bytes != kArenaHeaderBytes || h->stride == 0 || h->stride % 8 != 0 ||
      h->records_per_chunk == 0 || h->meta_size > kArenaMetaBytes || h->count > h->capacity ||
      file_size < kArenaHeaderBytes + h->capacity * h->stride) {
    return Status::Corruption(path + ": inconsistent header");
  }
  std::memcpy(a->magic_, h->magic, 8);
  a->version_ = h->format_version;
  a->oldest_ = h->oldest_readable;
  a->stride_ = h->stride;
  a->records_per_chunk_ = h->records_per_chunk;
  a->meta_.assign(h->meta, h->meta + h->meta_size);
  // Side file: chunk checksums.
  SAIL_ASSIGN_OR_RETURN(std::vector<std::byte> sum, ReadWholeFile(fs, path + ".sum"));
  if (sum.size() < 24 || std::memcmp(sum.data(), kSumMagic, 8) != 0 ||
      Checksum64(sum.data(), sum.size() - 8) != [&] { uint64_t c; std::memcpy(&c, sum.data() + sum.size() - 8, 8); return c; }() ||
      Checksum64(sum.data(), sum.size()) != h->sums_checksum) {
    return Status::Corruption(path + ".sum: checksum table damaged or from another write");
  }
  uint64_t chunks = 0;
  std::memcpy(&chunks, sum.data() + 8, 8);
  const uint64_t want = (h->count + h->records_per_chunk - 1) / h->records_per_chunk;
  if (chunks != want || sum.size() != 24 + chunks * 8) return Status::Corruption(path + ".sum: wrong chunk count");
  a->count_ = h->count;
  SAIL_RETURN_IF_ERROR(a->MapCapacity(h->capacity));
  a->count_ = h->count;
  // sums_ is already sized for the capacity (MapCapacity -> GrowBitmaps);
  // shrinking it to the current chunk count made Flush() write past its end
  // once appends within the capacity added chunks after a reopen.
  if (chunks > 0) std::memcpy(a->sums_.data(), sum.data() + 16, chunks * 8);
  for (uint64_t c = 0; c < chunks; ++c) {
    if (a->ChunkChecksum(c) != a->sums_[c]) {
      return Status::Corruption(path + ": checksum mismatch in records " +
                                std::to_string(c * a->records_per_chunk_) + ".." +
                                std::to_string(std::min<uint64_t>(a->count_, (c + 1) * a->records_per_chunk_) - 1));
    }
  }
  return a;
}

void Arena::GrowBitmaps() {
  const uint64_t words = (capacity_ / records_per_chunk_ + 1 + 63) / 64;
  if (stale_.size() < words) {
    stale_.resize(words, 0);
    dirty_.resize(words, 0);
  }
  const uint64_t chunks = capacity_ / records_per_chunk_ + 1;
  if (sums_.size() < chunks) sums_.resize(chunks, 0);
}

Status Arena::MapCapacity(uint64_t capacity) {
  capacity = RoundUp(capacity, records_per_chunk_);
  const uint64_t bytes = RoundUp(capacity * stride_, kPage);
  if (fd_ >= 0) {
    SAIL_ASSIGN_OR_RETURN(uint64_t file_size, fs_->Size(fd_));
    // Every mapping (the first at open, then every growth: each call maps
    // more than before) allocates the whole file, even when it is long enough
    // already: a growth whose allocation failed (a full disk) left it long but
    // sparse, a snapshot restore writes its zero pages as holes, and a write
    // to a hole through the mapping on a full disk is a SIGBUS. Never
    // shortened (the file may be longer than its mapping).
    SAIL_RETURN_IF_ERROR(fs_->Ftruncate(fd_, std::max<uint64_t>(file_size, kArenaHeaderBytes + bytes)));
  }
  if (base_ == nullptr) {
    SAIL_ASSIGN_OR_RETURN(void* p, fs_->Map(fd_, kArenaHeaderBytes, bytes));
    base_ = static_cast<std::byte*>(p);
  } else {
    SAIL_ASSIGN_OR_RETURN(void* p, fs_->Remap(base_, mapped_, bytes));
    base_ = static_cast<std::byte*>(p);
  }
  mapped_ = bytes;
  // Whole chunks only (the page rounding may leave room for a few records
  // more): the header stores this capacity, and a reopen maps it again, so it
  // must round to the same bytes, or the reopen would lengthen the file (and
  // a restored file would no longer equal its snapshot).
  capacity_ = bytes / stride_ / records_per_chunk_ * records_per_chunk_;
  GrowBitmaps();
  return Status::Ok();
}

Status Arena::Reserve(uint64_t n) {
  if (n <= capacity_) return Status::Ok();
  return MapCapacity(n);
}

uint64_t Arena::GrowthStep() const noexcept {
  return std::clamp<uint64_t>(capacity_ / 2, records_per_chunk_,
                              std::max<uint64_t>(records_per_chunk_, kMaxGrowthBytes / stride_));
}

Status Arena::ReserveAhead(uint64_t n) {
  if (capacity_ - count_ >= n) return Status::Ok();
  return MapCapacity(std::max(count_ + n, capacity_ + GrowthStep()));
}

StatusOr<uint64_t> Arena::Append() {
  if (count_ == capacity_) {
    SAIL_RETURN_IF_ERROR(MapCapacity(capacity_ + GrowthStep()));
    ++append_growths_;
  }
  const uint64_t i = count_++;
  std::memset(mutable_record(i), 0, stride_);
  return i;
}

void Arena::SetMeta(std::span<const std::byte> m) { meta_.assign(m.begin(), m.end()); }

uint64_t Arena::ChunkChecksum(uint64_t c) const noexcept {
  const uint64_t first = c * records_per_chunk_;
  const uint64_t last = std::min<uint64_t>(count_, first + records_per_chunk_);
  return Checksum64(base_ + first * stride_, (last - first) * stride_);
}

void Arena::ClearDirty() noexcept { std::fill(dirty_.begin(), dirty_.end(), 0); }

void Arena::RefreshSums() const noexcept {
  const uint64_t chunks = chunk_count();
  for (uint64_t w = 0; w < stale_.size(); ++w) {
    uint64_t bits = stale_[w];
    while (bits != 0) {
      const uint64_t c = w * 64 + static_cast<uint64_t>(__builtin_ctzll(bits));
      bits &= bits - 1;
      if (c < chunks) sums_[c] = ChunkChecksum(c);
    }
    stale_[w] = 0;
  }
}

void Arena::HashContent(Hasher& h) const noexcept {
  RefreshSums();
  const uint64_t chunks = chunk_count();
  h.UpdateString("sail.arena.v1");
  h.UpdateU64(stride_);
  h.UpdateU64(count_);
  h.UpdateU64(records_per_chunk_);
  if (chunks > 0) h.Update(sums_.data(), chunks * sizeof(uint64_t));
}

Status Arena::Flush() {
  RefreshSums();
  const uint64_t chunks = chunk_count();
  if (fd_ < 0) return Status::Ok();
  SAIL_RETURN_IF_ERROR(fs_->SyncMapped(base_, mapped_));
  const std::vector<std::byte> sum = SumFile(sums_, chunks);
  SAIL_RETURN_IF_ERROR(WriteFileAtomically(fs_, path_ + ".sum", sum.data(), sum.size()));
  auto h = std::make_unique<DiskHeader>();
  std::memset(h.get(), 0, sizeof(DiskHeader));
  std::memcpy(h->magic, magic_, 8);
  h->format_version = version_;
  h->oldest_readable = oldest_;
  h->header_bytes = kArenaHeaderBytes;
  h->stride = stride_;
  h->count = count_;
  h->capacity = capacity_;
  h->records_per_chunk = records_per_chunk_;
  h->meta_size = static_cast<uint32_t>(meta_.size());
  h->sums_checksum = Checksum64(sum.data(), sum.size());
  if (!meta_.empty()) std::memcpy(h->meta, meta_.data(), meta_.size());
  h->header_checksum = Checksum64(h.get(), offsetof(DiskHeader, header_checksum));
  SAIL_RETURN_IF_ERROR(fs_->PWrite(fd_, 0, h.get(), sizeof(DiskHeader)));
  return fs_->Fsync(fd_);
}

}  // namespace sail::engine::ihdr
