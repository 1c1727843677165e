#include "storage/snapshot_store.h"

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <set>
#include <thread>
#include <utility>

#include "storage/coding.h"
#include "util/hash.h"

namespace sail::storage {

namespace {

constexpr char kSegmentMagic[8] = {'S', 'A', 'I', 'L', 'S', 'E', 'G', '\0'};
constexpr char kManifestMagic[8] = {'S', 'A', 'I', 'L', 'M', 'N', 'F', '\0'};
constexpr char kFooterMagic[8] = {'S', 'A', 'I', 'L', 'S', 'E', 'G', 'E'};
constexpr size_t kFooterBytes = 16;  // u64 Checksum64-stream of every byte before it, magic
constexpr uint32_t kBlockMagic = 0x4B4C4253;  // "SBLK" little-endian
constexpr uint64_t kSegmentHeaderBytes = kSlotBytes;
constexpr size_t kBlockHeaderBytes = 16;
constexpr size_t kPageEntryBytes = 16;
constexpr size_t kMaxProblems = 100;

std::string SegmentName(uint32_t id) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%010" PRIu32 ".seg", id);
  return buf;
}

// "0000000012.seg" -> 12; "0000000012.seg.tmp" -> 12 with *tmp.
bool ParseSegmentName(const std::string& n, uint32_t* id, bool* tmp) {
  if (n.size() < 14 || n.compare(10, 4, ".seg") != 0) return false;
  if (n.size() == 14) {
    *tmp = false;
  } else if (n.size() == 18 && n.compare(14, 4, ".tmp") == 0) {
    *tmp = true;
  } else {
    return false;
  }
  uint64_t v = 0;
  for (int i = 0; i < 10; ++i) {
    if (n[i] < '0' || n[i] > '9') return false;
    v = v * 10 + static_cast<uint64_t>(n[i] - '0');
  }
  if (v == 0 || v > UINT32_MAX) return false;
  *id = static_cast<uint32_t>(v);
  return true;
}

std::string EncodeSegmentHeader(uint32_t id, int64_t created_ms) {
  std::string h(kSegmentMagic, 8);
  PutFixed32(&h, kSegmentVersion);
  PutFixed32(&h, 0);
  PutFixed32(&h, id);
  PutFixed32(&h, 0);
  PutFixed64(&h, static_cast<uint64_t>(created_ms));
  PutFixed64(&h, Checksum64(h.data(), h.size()));
  h.resize(kSegmentHeaderBytes, '\0');
  return h;
}

Status CheckSegmentHeader(const std::string& path, uint32_t id, std::string_view h) {
  if (h.size() < 40 || std::memcmp(h.data(), kSegmentMagic, 8) != 0) {
    return Status::Corruption(path + ": not a snapshot segment (bad magic)");
  }
  if (Checksum64(h.data(), 32) != DecodeFixed64(h.data() + 32)) {
    return Status::Corruption(path + ": segment header checksum mismatch");
  }
  const uint32_t version = DecodeFixed32(h.data() + 8);
  if (version != kSegmentVersion) {
    return Status::Unsupported(path + ": segment format version " + std::to_string(version));
  }
  if (DecodeFixed32(h.data() + 16) != id) return Status::Corruption(path + ": segment id disagrees with file name");
  if (h.size() == kSegmentHeaderBytes && h.find_first_not_of('\0', 40) != std::string_view::npos) {
    return Status::Corruption(path + ": segment header padding is not zero");
  }
  return Status::Ok();
}

std::string EncodeBlock(const std::vector<SnapshotStore::PageEntry>& pages, size_t first, size_t count) {
  std::string b;
  b.reserve(kBlockHeaderBytes + count * kPageEntryBytes);
  PutFixed32(&b, kBlockMagic);
  PutFixed32(&b, kIndexBlockVersion);
  PutFixed32(&b, static_cast<uint32_t>(count));
  PutFixed32(&b, 0);
  for (size_t i = first; i < first + count; ++i) {
    PutFixed64(&b, pages[i].checksum);
    PutFixed32(&b, pages[i].segment);
    PutFixed32(&b, pages[i].slot);
  }
  return b;
}

std::string EncodeManifest(const SnapshotStore::Index& index) {
  std::string m(kManifestMagic, 8);
  PutFixed32(&m, kManifestVersion);
  PutFixed32(&m, static_cast<uint32_t>(index.files.size()));
  for (const auto& f : index.files) {
    PutFixed16(&m, static_cast<uint16_t>(f.name.size()));
    m.append(f.name);
    PutFixed32(&m, f.page_size);
    PutFixed64(&m, f.size);
    PutFixed32(&m, f.pages_per_block);
    PutFixed32(&m, static_cast<uint32_t>(f.blocks.size()));
    for (const auto& b : f.blocks) {
      PutFixed32(&m, b.segment);
      PutFixed32(&m, b.entries);
      PutFixed64(&m, b.offset);
      PutFixed32(&m, b.length);
      PutFixed32(&m, 0);
      PutFixed64(&m, b.checksum);
    }
  }
  PutFixed64(&m, Checksum64(m.data(), m.size()));
  return m;
}

bool IsZero(const char* p, size_t n) {
  static const char kZero[4096] = {};
  for (size_t off = 0; off < n; off += sizeof kZero) {
    if (std::memcmp(p + off, kZero, std::min(sizeof kZero, n - off)) != 0) return false;
  }
  return true;
}

}  // namespace

// Sequential, buffered writer of one segment: to a file, or (f == null) into
// memory for SnapshotStore::Capture.
class SegmentWriter {
 public:
  SegmentWriter(std::unique_ptr<WritableFile> f, size_t buffer) : f_(std::move(f)), cap_(buffer) {
    if (f_) buf_.reserve(cap_);
  }
  // Memory mode over a recycled buffer: its pages are already faulted in,
  // which matters on VMs where a page fault costs tens of microseconds.
  explicit SegmentWriter(std::string recycled) : cap_(0), buf_(std::move(recycled)) { buf_.clear(); }
  Status Append(std::string_view d) {
    offset_ += d.size();
    hash_.Update(d.data(), d.size());
    buf_.append(d);
    if (f_ && buf_.size() >= cap_) return Flush();
    return Status::Ok();
  }
  Status Flush() {
    if (!f_ || buf_.empty()) return Status::Ok();
    Status s = f_->Append(buf_);
    buf_.clear();
    return s;
  }
  // Appends the footer (whole-file checksum); for a file also flushes,
  // fdatasyncs and closes.
  Status Finish() {
    std::string footer;
    PutFixed64(&footer, hash_.Digest());
    footer.append(kFooterMagic, 8);
    offset_ += footer.size();
    buf_.append(footer);
    if (!f_) return Status::Ok();
    SAIL_RETURN_IF_ERROR(Flush());
    SAIL_RETURN_IF_ERROR(f_->Sync());
    return f_->Close();
  }
  uint64_t offset() const { return offset_; }
  std::string Take() { return std::move(buf_); }  // memory mode: the whole segment
  // Memory mode: make room for n more bytes at once (one allocation, no
  // copying as the buffer grows).
  void Reserve(size_t n) {
    if (!f_) buf_.reserve(buf_.size() + n);
  }

 private:
  std::unique_ptr<WritableFile> f_;
  size_t cap_;
  std::string buf_;
  uint64_t offset_ = 0;
  Hasher hash_;
};

namespace {

// Streams a whole segment file and checks its footer checksum: finds a
// flipped byte anywhere in it, including pages no snapshot references any more.
Status CheckWholeSegment(Env* env, const std::string& path, uint64_t* bytes) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<SequentialFile> f, env->NewSequentialFile(path));
  Hasher h;
  std::string buf(1u << 20, '\0');
  std::string last;  // the final kFooterBytes seen
  uint64_t total = 0;
  for (;;) {
    size_t got = 0;
    SAIL_RETURN_IF_ERROR(f->Read(buf.size(), buf.data(), &got));
    if (got == 0) break;
    total += got;
    // Hash everything except the footer: hold back the last kFooterBytes.
    last.append(buf.data(), got);
    if (last.size() > kFooterBytes) {
      const size_t n = last.size() - kFooterBytes;
      h.Update(last.data(), n);
      last.erase(0, n);
    }
  }
  *bytes = total;
  if (total < kSegmentHeaderBytes + kFooterBytes || last.size() != kFooterBytes ||
      std::memcmp(last.data() + 8, kFooterMagic, 8) != 0) {
    return Status::Corruption(path + ": segment footer missing (truncated segment)");
  }
  if (DecodeFixed64(last.data()) != h.Digest()) return Status::Corruption(path + ": segment checksum mismatch");
  return Status::Ok();
}

}  // namespace

const SnapshotStore::FileIndex* SnapshotStore::Index::Find(const std::string& name) const {
  auto it = std::lower_bound(files.begin(), files.end(), name,
                             [](const FileIndex& f, const std::string& n) { return f.name < n; });
  return it != files.end() && it->name == name ? &*it : nullptr;
}

StatusOr<std::unique_ptr<SnapshotStore>> SnapshotStore::Open(Env* env, const std::string& dir,
                                                             SnapshotStoreOptions options) {
  if (options.pages_per_block == 0 || options.pages_per_block > 65536) {
    return Status::InvalidArgument("snapshot store: pages_per_block must be in [1, 65536]");
  }
  SAIL_RETURN_IF_ERROR(env->CreateDirIfMissing(dir));
  SAIL_RETURN_IF_ERROR(env->CreateDirIfMissing(dir + "/segments"));
  std::unique_ptr<SnapshotStore> s(new SnapshotStore(env, dir, options));
  SAIL_ASSIGN_OR_RETURN(s->catalog_, Catalog::Open(dir + "/catalog.db"));
  SAIL_ASSIGN_OR_RETURN(std::vector<SegmentRow> rows, s->catalog_->ListSegments());
  std::set<uint32_t> known;
  uint32_t max_id = 0;
  for (const SegmentRow& r : rows) {
    known.insert(r.id);
    max_id = std::max(max_id, r.id);
  }
  SAIL_ASSIGN_OR_RETURN(std::vector<std::string> names, env->GetChildren(dir + "/segments"));
  bool removed = false;
  for (const std::string& n : names) {
    uint32_t id = 0;
    bool tmp = false;
    if (!ParseSegmentName(n, &id, &tmp)) continue;
    max_id = std::max(max_id, id);
    if (tmp || known.count(id) == 0) {
      // Written but never committed to the catalog (a crash before step 5).
      SAIL_RETURN_IF_ERROR(env->RemoveFile(dir + "/segments/" + n));
      removed = true;
    }
  }
  if (removed) SAIL_RETURN_IF_ERROR(env->SyncDir(dir + "/segments"));
  s->next_segment_ = max_id + 1;
  return s;
}

SnapshotStore::~SnapshotStore() = default;

std::string SnapshotStore::SegmentPath(uint32_t id) const { return dir_ + "/segments/" + SegmentName(id); }

StatusOr<const RandomAccessFile*> SnapshotStore::Segment(uint32_t id) {
  auto it = segments_.find(id);
  if (it != segments_.end()) return it->second.get();
  const std::string path = SegmentPath(id);
  auto f = env_->NewRandomAccessFile(path);
  if (!f.ok()) {
    if (f.status().code() == StatusCode::kNotFound) {
      return Status::Corruption("segment " + path + " is missing");
    }
    return f.status();
  }
  std::string h(kSegmentHeaderBytes, '\0');
  SAIL_RETURN_IF_ERROR((*f)->ReadExact(0, h.size(), h.data()).WithContext(path));
  SAIL_RETURN_IF_ERROR(CheckSegmentHeader(path, id, h));
  const RandomAccessFile* raw = f->get();
  segments_.emplace(id, std::move(*f));
  return raw;
}

uint64_t SnapshotStore::ZeroChecksum(uint32_t page_size) {
  auto it = zero_checksums_.find(page_size);
  if (it != zero_checksums_.end()) return it->second;
  std::string z(page_size, '\0');
  uint64_t c = Checksum64(z.data(), z.size());
  zero_checksums_.emplace(page_size, c);
  return c;
}

StatusOr<std::shared_ptr<const SnapshotStore::Index>> SnapshotStore::LoadIndex(uint64_t id) {
  auto it = index_cache_.find(id);
  if (it != index_cache_.end()) return it->second;
  SAIL_ASSIGN_OR_RETURN(SnapshotRow row, catalog_->GetSnapshot(id));
  return LoadIndex(row);
}

StatusOr<std::shared_ptr<const SnapshotStore::Index>> SnapshotStore::LoadIndex(const SnapshotRow& row) {
  auto cached = index_cache_.find(row.id);
  if (cached != index_cache_.end()) return cached->second;
  const std::string where = "snapshot " + std::to_string(row.id);
  SAIL_ASSIGN_OR_RETURN(const RandomAccessFile* seg, Segment(row.segment));
  if (row.manifest_length < 24 || row.manifest_length > (1u << 30)) {
    return Status::Corruption(where + ": implausible manifest length");
  }
  std::string m(row.manifest_length, '\0');
  SAIL_RETURN_IF_ERROR(seg->ReadExact(row.manifest_offset, m.size(), m.data()).WithContext(where + " manifest"));
  if (Checksum64(m.data(), m.size()) != row.manifest_checksum ||
      Checksum64(m.data(), m.size() - 8) != DecodeFixed64(m.data() + m.size() - 8)) {
    return Status::Corruption(where + ": manifest checksum mismatch (segment " + SegmentName(row.segment) + ")");
  }
  if (std::memcmp(m.data(), kManifestMagic, 8) != 0) return Status::Corruption(where + ": bad manifest magic");
  Decoder d(std::string_view(m).substr(8, m.size() - 16));
  uint32_t version = 0, nfiles = 0;
  (void)d.GetFixed32(&version);
  (void)d.GetFixed32(&nfiles);
  if (version != kManifestVersion) {
    return Status::Unsupported(where + ": manifest format version " + std::to_string(version));
  }
  auto index = std::make_shared<Index>();
  std::string block;
  for (uint32_t i = 0; i < nfiles; ++i) {
    FileIndex f;
    uint16_t nlen = 0;
    std::string_view name;
    uint32_t nblocks = 0;
    if (!d.GetFixed16(&nlen) || !d.GetBytes(nlen, &name) || !d.GetFixed32(&f.page_size) || !d.GetFixed64(&f.size) ||
        !d.GetFixed32(&f.pages_per_block) || !d.GetFixed32(&nblocks)) {
      return Status::Corruption(where + ": truncated manifest");
    }
    f.name = std::string(name);
    if (f.page_size == 0 || f.page_size % kSlotBytes != 0 || f.page_size > kMaxPageBytes || f.pages_per_block == 0) {
      return Status::Corruption(where + ": bad page geometry for " + f.name);
    }
    const uint64_t npages = (f.size + f.page_size - 1) / f.page_size;
    if ((npages + f.pages_per_block - 1) / f.pages_per_block != nblocks) {
      return Status::Corruption(where + ": block count disagrees with size for " + f.name);
    }
    f.pages.reserve(npages);
    for (uint32_t b = 0; b < nblocks; ++b) {
      BlockRef r;
      uint32_t reserved = 0;
      if (!d.GetFixed32(&r.segment) || !d.GetFixed32(&r.entries) || !d.GetFixed64(&r.offset) ||
          !d.GetFixed32(&r.length) || !d.GetFixed32(&reserved) || !d.GetFixed64(&r.checksum)) {
        return Status::Corruption(where + ": truncated manifest");
      }
      const uint64_t want_entries = std::min<uint64_t>(f.pages_per_block, npages - uint64_t{b} * f.pages_per_block);
      if (r.entries != want_entries || r.length != kBlockHeaderBytes + r.entries * kPageEntryBytes) {
        return Status::Corruption(where + ": bad index block reference in " + f.name);
      }
      SAIL_ASSIGN_OR_RETURN(const RandomAccessFile* bseg, Segment(r.segment));
      block.resize(r.length);
      SAIL_RETURN_IF_ERROR(bseg->ReadExact(r.offset, r.length, block.data()).WithContext(where + " index block"));
      if (Checksum64(block.data(), block.size()) != r.checksum) {
        return Status::Corruption(where + ": index block " + std::to_string(b) + " of " + f.name +
                                  " checksum mismatch (segment " + SegmentName(r.segment) + ")");
      }
      if (DecodeFixed32(block.data()) != kBlockMagic || DecodeFixed32(block.data() + 4) != kIndexBlockVersion ||
          DecodeFixed32(block.data() + 8) != r.entries) {
        return Status::Corruption(where + ": bad index block header in " + f.name);
      }
      for (uint32_t e = 0; e < r.entries; ++e) {
        const char* p = block.data() + kBlockHeaderBytes + e * kPageEntryBytes;
        f.pages.push_back(PageEntry{DecodeFixed64(p), DecodeFixed32(p + 8), DecodeFixed32(p + 12)});
      }
      f.blocks.push_back(r);
    }
    index->files.push_back(std::move(f));
  }
  if (d.remaining() != 0) return Status::Corruption(where + ": trailing bytes in manifest");
  std::shared_ptr<const Index> out = index;
  while (index_cache_.size() >= 4) index_cache_.erase(index_cache_.begin());
  index_cache_[row.id] = out;
  return out;
}

Status SnapshotStore::ReadStoredPage(const PageEntry& e, uint32_t page_size, char* out) {
  if (e.segment == 0) {
    std::memset(out, 0, page_size);
    return Status::Ok();
  }
  SAIL_ASSIGN_OR_RETURN(const RandomAccessFile* seg, Segment(e.segment));
  const uint64_t off = kSegmentHeaderBytes + uint64_t{e.slot} * kSlotBytes;
  SAIL_RETURN_IF_ERROR(seg->ReadExact(off, page_size, out));
  if (Checksum64(out, page_size) != e.checksum) {
    return Status::Corruption("page checksum mismatch in segment " + SegmentName(e.segment) + " at offset " +
                              std::to_string(off));
  }
  return Status::Ok();
}

Status SnapshotStore::Build(std::span<PagedFile* const> files_in, const SnapshotMeta& meta, bool set_head,
                            SegmentWriter& w, Built* out) {
  CreateStats& stats = out->stats;
  std::vector<PagedFile*> files(files_in.begin(), files_in.end());
  std::sort(files.begin(), files.end(), [](PagedFile* a, PagedFile* b) { return a->name() < b->name(); });
  for (size_t i = 0; i < files.size(); ++i) {
    if (!IsValidPagedFileName(files[i]->name())) {
      return Status::InvalidArgument("snapshot: invalid file name '" + files[i]->name() + "'");
    }
    const uint32_t ps = files[i]->page_size();
    if (ps == 0 || ps % kSlotBytes != 0 || ps > kMaxPageBytes) {
      return Status::InvalidArgument("snapshot: bad page size for " + files[i]->name());
    }
    if (i > 0 && files[i]->name() == files[i - 1]->name()) {
      return Status::InvalidArgument("snapshot: duplicate file name " + files[i]->name());
    }
  }
  SAIL_ASSIGN_OR_RETURN(std::optional<Head> head, catalog_->GetHead());
  std::shared_ptr<const Index> parent;
  if (head) {
    auto p = LoadIndex(head->snapshot_id);
    if (p.ok()) {
      parent = *p;
    } else if (p.status().code() != StatusCode::kCorruption) {
      return p.status().WithContext("snapshot create");
    }
    // A corrupt head index: capture every page (a complete, independent
    // snapshot) rather than refuse to snapshot at all.
  }

  const uint32_t seg_id = out->segment;
  const int64_t now = env_->NowUnixMillis();
  Index& index = out->index;
  uint64_t logical_bytes = 0, page_count = 0;
  std::vector<std::vector<bool>> block_changed(files.size());

  auto write_all = [&]() -> Status {
    SAIL_RETURN_IF_ERROR(w.Append(EncodeSegmentHeader(seg_id, now)));
    uint32_t slot = 0;
    std::string page;
    // Pass 1: changed pages (4 KiB-aligned, right after the header).
    for (size_t fi = 0; fi < files.size(); ++fi) {
      PagedFile* pf = files[fi];
      const uint32_t ps = pf->page_size();
      const uint64_t size = pf->size();
      const uint64_t npages = (size + ps - 1) / ps;
      const FileIndex* old = parent ? parent->Find(pf->name()) : nullptr;
      if (old != nullptr && old->page_size != ps) old = nullptr;  // geometry changed: capture whole
      FileIndex f{pf->name(), ps, size, options_.pages_per_block, {}, {}};
      if (old != nullptr) f.pages = old->pages;
      const bool reuse_blocks = old != nullptr && old->pages_per_block == options_.pages_per_block;
      std::vector<bool> valid(npages, false);
      const uint64_t old_pages = old != nullptr ? old->pages.size() : 0;
      f.pages.resize(npages);
      for (uint64_t p = 0; p < std::min(npages, old_pages); ++p) valid[p] = true;
      const uint64_t nblocks = (npages + f.pages_per_block - 1) / f.pages_per_block;
      std::vector<bool>& changed = block_changed[fi];
      changed.assign(nblocks, !reuse_blocks);

      std::vector<uint64_t> todo;
      if (old == nullptr) {
        todo.reserve(npages);
        for (uint64_t p = 0; p < npages; ++p) todo.push_back(p);
      } else {
        todo = pf->DirtyPages();
        // After a size change: pages at or past the smaller end (the old
        // partial page, new pages) differ from the parent's copies.
        if (size != old->size) {
          for (uint64_t p = std::min(size, old->size) / ps; p < npages; ++p) todo.push_back(p);
        }
        // Pages of a capture whose commit failed (their dirty bits were cleared).
        if (auto c = carry_.find(pf->name()); c != carry_.end()) todo.insert(todo.end(), c->second.begin(), c->second.end());
        std::sort(todo.begin(), todo.end());
        todo.erase(std::unique(todo.begin(), todo.end()), todo.end());
        out->examined[pf->name()] = todo;
      }
      page.resize(ps);
      w.Reserve(todo.size() * ps);
      const uint64_t zero_cs = ZeroChecksum(ps);
      for (uint64_t p : todo) {
        if (p >= npages) break;
        ++stats.pages_examined;
        SAIL_RETURN_IF_ERROR(pf->ReadPage(p, page.data()).WithContext("snapshot: reading " + pf->name()));
        const uint64_t cs = Checksum64(page.data(), ps);
        if (valid[p] && f.pages[p].checksum == cs) continue;  // rewritten with the same bytes
        PageEntry e;
        if (cs == zero_cs && IsZero(page.data(), ps)) {
          e = PageEntry{zero_cs, 0, 0};
          ++stats.zero_pages;
        } else {
          e = PageEntry{cs, seg_id, slot};
          SAIL_RETURN_IF_ERROR(w.Append(page));
          slot += ps / kSlotBytes;
          ++stats.pages_written;
        }
        f.pages[p] = e;
        valid[p] = true;
        changed[p / f.pages_per_block] = true;
      }
      // Pages never examined must be valid (inherited); a new page always is examined.
      for (uint64_t p = 0; p < npages; ++p) {
        if (!valid[p]) return Status::Internal("snapshot: page " + std::to_string(p) + " of " + pf->name() + " unset");
      }
      if (reuse_blocks) {
        for (uint64_t b = 0; b < nblocks; ++b) {
          const uint64_t entries = std::min<uint64_t>(f.pages_per_block, npages - b * f.pages_per_block);
          if (!changed[b] && b < old->blocks.size() && old->blocks[b].entries == entries) {
            f.blocks.push_back(old->blocks[b]);
          } else {
            changed[b] = true;
            f.blocks.push_back(BlockRef{});
          }
        }
      } else {
        f.blocks.assign(nblocks, BlockRef{});
      }
      logical_bytes += size;
      page_count += npages;
      stats.pages_total += npages;
      index.files.push_back(std::move(f));
    }
    // Pass 2: changed index blocks.
    for (size_t fi = 0; fi < index.files.size(); ++fi) {
      FileIndex& f = index.files[fi];
      const uint64_t npages = f.pages.size();
      for (uint64_t b = 0; b < f.blocks.size(); ++b) {
        if (!block_changed[fi][b]) continue;
        const uint64_t first = b * f.pages_per_block;
        const uint64_t entries = std::min<uint64_t>(f.pages_per_block, npages - first);
        std::string enc = EncodeBlock(f.pages, first, entries);
        f.blocks[b] = BlockRef{seg_id, static_cast<uint32_t>(entries), w.offset(), static_cast<uint32_t>(enc.size()),
                               Checksum64(enc.data(), enc.size())};
        SAIL_RETURN_IF_ERROR(w.Append(enc));
        ++stats.blocks_written;
      }
    }
    return Status::Ok();
  };

  SnapshotRow& row = out->row;
  row.label = meta.label;
  row.kind = meta.kind;
  if (head) row.parent = head->snapshot_id;
  row.tick = meta.tick;
  row.created_ms = now;
  row.state_hash = meta.state_hash;
  row.journal_seq = meta.journal_seq;
  row.segment = seg_id;
  row.keys = meta.keys;
  row.app_meta = meta.app_meta;
  out->set_head = set_head;
  SAIL_RETURN_IF_ERROR(write_all());
  std::string manifest = EncodeManifest(index);
  row.manifest_offset = w.offset();
  row.manifest_length = manifest.size();
  row.manifest_checksum = Checksum64(manifest.data(), manifest.size());
  SAIL_RETURN_IF_ERROR(w.Append(manifest));
  SAIL_RETURN_IF_ERROR(w.Finish());
  row.written_bytes = w.offset();
  row.bytes = logical_bytes;
  row.page_count = static_cast<uint32_t>(std::min<uint64_t>(page_count, UINT32_MAX));
  stats.files = files.size();
  stats.segment_bytes = row.written_bytes;
  return Status::Ok();
}

Status SnapshotStore::Publish(Built* b) {
  // Steps 3-5 of the commit order (the data is already written and synced).
  SAIL_RETURN_IF_ERROR(env_->RenameFile(b->tmp_path, b->final_path));
  SAIL_RETURN_IF_ERROR(env_->SyncDir(dir_ + "/segments"));
  // The catalog commit is the linearisation point.
  SAIL_ASSIGN_OR_RETURN(b->row.id, catalog_->CommitSnapshot(b->row, b->row.written_bytes, b->set_head));
  while (index_cache_.size() >= 4) index_cache_.erase(index_cache_.begin());
  index_cache_[b->row.id] = std::make_shared<const Index>(std::move(b->index));
  carry_.clear();
  return Status::Ok();
}

void SnapshotStore::Discard(const Built& b) { DiscardSegment(b.segment, b.tmp_path, b.final_path); }

void SnapshotStore::DiscardSegment(uint32_t id, const std::string& tmp_path, const std::string& final_path) {
  // The segment id is not reused either way. The .tmp file was never
  // published. The final file may be referenced after all if the catalog
  // COMMIT failed ambiguously (SQLite can report an I/O error for a
  // transaction that did reach the WAL): delete it only when the catalog
  // positively does not know the segment; otherwise Open() sweeps it if it
  // really is an orphan.
  segments_.erase(id);
  if (env_->FileExists(tmp_path)) (void)env_->RemoveFile(tmp_path);
  if (!env_->FileExists(final_path)) return;
  auto known = catalog_->ListSegments();
  if (!known.ok()) return;
  for (const SegmentRow& r : *known) {
    if (r.id == id) return;
  }
  (void)env_->RemoveFile(final_path);
}

void SnapshotStore::StartBuilt(Built* b) {
  b->segment = next_segment_++;
  b->final_path = SegmentPath(b->segment);
  b->tmp_path = b->final_path + ".tmp";
}

StatusOr<SnapshotRow> SnapshotStore::Create(std::span<PagedFile* const> files, const SnapshotMeta& meta,
                                            bool set_head, CreateStats* stats_out) {
  auto lock = Lock();
  if (pending_) return Status::FailedPrecondition("snapshot create: a captured snapshot is still being committed");
  Built b;
  StartBuilt(&b);
  // Steps 1-2 of the commit order: write and fdatasync the segment.
  Status s = [&]() -> Status {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> wf, env_->NewWritableFile(b.tmp_path));
    SegmentWriter w(std::move(wf), options_.write_buffer_bytes);
    return Build(files, meta, set_head, w, &b);
  }();
  if (s.ok()) s = Publish(&b);
  if (!s.ok()) {
    Discard(b);
    return s.WithContext("snapshot create");
  }
  // Dirty sets are relative to the head: only a snapshot that becomes the
  // head may reset them (else the next snapshot, whose parent is still the
  // old head, would miss the pages this one captured).
  if (set_head) {
    for (PagedFile* f : files) f->ClearDirty();
  }
  if (stats_out != nullptr) *stats_out = b.stats;
  return b.row;
}

PendingSnapshot::~PendingSnapshot() {
  if (!done_ && store_ != nullptr) store_->Abandon(this);
}

void SnapshotStore::Abandon(PendingSnapshot* p) {
  auto lock = Lock();
  for (const auto& [name, pages] : p->built_.examined) {
    std::vector<uint64_t>& c = carry_[name];
    c.insert(c.end(), pages.begin(), pages.end());
  }
  p->done_ = true;
  pending_ = false;
}

StatusOr<std::unique_ptr<PendingSnapshot>> SnapshotStore::Capture(std::span<PagedFile* const> files,
                                                                  const SnapshotMeta& meta, bool set_head,
                                                                  CreateStats* stats_out) {
  auto lock = Lock();
  if (pending_) return Status::FailedPrecondition("snapshot capture: a captured snapshot is still being committed");
  std::unique_ptr<PendingSnapshot> p(new PendingSnapshot(this));
  StartBuilt(&p->built_);
  SegmentWriter w(std::move(spare_));
  spare_.clear();
  Status s = Build(files, meta, set_head, w, &p->built_);
  if (!s.ok()) {
    p->done_ = true;  // nothing captured: the dirty sets are untouched
    return s.WithContext("snapshot capture");
  }
  p->bytes_ = w.Take();
  if (set_head) {
    for (PagedFile* f : files) f->ClearDirty();  // see Create
  }
  pending_ = true;
  if (stats_out != nullptr) *stats_out = p->built_.stats;
  return p;
}

StatusOr<SnapshotRow> SnapshotStore::Commit(std::unique_ptr<PendingSnapshot> p) {
  if (!p || p->store_ != this || p->done_) return Status::InvalidArgument("snapshot commit: not a pending capture of this store");
  // Steps 1-2 without the lock: the owner thread keeps ticking meanwhile.
  Status s = [&]() -> Status {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> wf, env_->NewWritableFile(p->built_.tmp_path));
    SAIL_RETURN_IF_ERROR(wf->Append(p->bytes_));
    SAIL_RETURN_IF_ERROR(wf->Sync());
    return wf->Close();
  }();
  auto lock = Lock();
  if (p->bytes_.capacity() > spare_.capacity()) spare_ = std::move(p->bytes_);  // reused by the next Capture
  if (s.ok()) s = Publish(&p->built_);
  if (!s.ok()) {
    Discard(p->built_);
    Abandon(p.get());  // its pages go into the next snapshot
    return s.WithContext("snapshot commit");
  }
  p->done_ = true;
  pending_ = false;
  return p->built_.row;
}

void SnapshotStore::PrepareCaptureBuffer(size_t bytes) {
  {
    auto lock = Lock();
    if (spare_.capacity() >= bytes) return;
  }
  std::string b;
  b.resize(bytes);  // writes every byte: the pages are faulted in here
  b.clear();        // keeps the capacity (SegmentWriter appends into it)
  auto lock = Lock();
  if (b.capacity() > spare_.capacity()) spare_ = std::move(b);
}

StatusOr<std::vector<SnapshotRow>> SnapshotStore::List() {
  auto lock = Lock();
  return catalog_->ListSnapshots(false);
}
StatusOr<SnapshotRow> SnapshotStore::Get(uint64_t id) {
  auto lock = Lock();
  return catalog_->GetSnapshot(id);
}
StatusOr<std::optional<Head>> SnapshotStore::GetHead() {
  auto lock = Lock();
  return catalog_->GetHead();
}
Status SnapshotStore::SetHead(const Head& head) {
  auto lock = Lock();
  return catalog_->SetHead(head);
}

StatusOr<std::vector<SnapshotFileInfo>> SnapshotStore::Files(uint64_t id) {
  auto lock = Lock();
  SAIL_ASSIGN_OR_RETURN(std::shared_ptr<const Index> index, LoadIndex(id));
  std::vector<SnapshotFileInfo> out;
  for (const FileIndex& f : index->files) {
    SnapshotFileInfo i{f.name, f.page_size, f.size, f.pages.size(), 0};
    for (const PageEntry& e : f.pages) i.zero_pages += e.segment == 0 ? 1 : 0;
    out.push_back(std::move(i));
  }
  return out;
}

StatusOr<std::string> SnapshotStore::ReadFileContent(uint64_t id, const std::string& name) {
  auto lock = Lock();
  SAIL_ASSIGN_OR_RETURN(std::shared_ptr<const Index> index, LoadIndex(id));
  const FileIndex* f = index->Find(name);
  if (f == nullptr) return Status::NotFound("snapshot " + std::to_string(id) + " has no file " + name);
  std::string out(f->pages.size() * f->page_size, '\0');
  for (size_t p = 0; p < f->pages.size(); ++p) {
    SAIL_RETURN_IF_ERROR(ReadStoredPage(f->pages[p], f->page_size, out.data() + p * f->page_size)
                             .WithContext("snapshot " + std::to_string(id) + " file " + name + " page " +
                                          std::to_string(p)));
  }
  out.resize(f->size);
  return out;
}

Status SnapshotStore::Restore(uint64_t id, const std::string& live_dir, uint64_t basis, RestoreStats* stats_out) {
  auto lock = Lock();
  RestoreStats stats;
  SAIL_ASSIGN_OR_RETURN(std::shared_ptr<const Index> target, LoadIndex(id));
  std::shared_ptr<const Index> base;
  if (basis != 0) {
    SAIL_ASSIGN_OR_RETURN(base, LoadIndex(basis));
  }
  SAIL_RETURN_IF_ERROR(env_->CreateDirIfMissing(live_dir));
  // Directories whose entries changed (synced at the end): "" = live_dir, or
  // a subdirectory name (file names may be "SUBDIR/FILE", one level).
  std::set<std::string> dirs_changed;
  SAIL_ASSIGN_OR_RETURN(std::vector<std::string> names, env_->GetChildren(live_dir));
  for (const std::string& n : names) {
    if (target->Find(n) != nullptr) continue;
    // Only regular files are the store's business. A subdirectory is
    // searched one level deep for files the snapshot does not contain; its
    // own subdirectories (and the directory itself) are left alone.
    if (auto sub = env_->GetChildren(live_dir + "/" + n); sub.ok()) {
      for (const std::string& c : *sub) {
        const std::string rel = n + "/" + c;
        if (target->Find(rel) != nullptr || env_->GetChildren(live_dir + "/" + rel).ok()) continue;
        SAIL_RETURN_IF_ERROR(env_->RemoveFile(live_dir + "/" + rel).WithContext("restore"));
        ++stats.files_removed;
        dirs_changed.insert(n);
      }
      continue;
    }
    SAIL_RETURN_IF_ERROR(env_->RemoveFile(live_dir + "/" + n).WithContext("restore"));
    ++stats.files_removed;
    dirs_changed.insert("");
  }
  const std::string where = "restore of snapshot " + std::to_string(id);
  std::string page, live;
  for (const FileIndex& f : target->files) {
    const std::string path = live_dir + "/" + f.name;
    const FileIndex* b = base ? base->Find(f.name) : nullptr;
    const bool existed = env_->FileExists(path);
    if (!existed) {
      const size_t slash = f.name.find('/');
      const std::string sub = slash == std::string::npos ? std::string() : f.name.substr(0, slash);
      if (!sub.empty() && !env_->FileExists(live_dir + "/" + sub)) {
        SAIL_RETURN_IF_ERROR(env_->CreateDirIfMissing(live_dir + "/" + sub).WithContext(where));
        dirs_changed.insert("");
      }
      dirs_changed.insert(sub);
      b = nullptr;
    }
    if (b != nullptr && b->page_size != f.page_size) b = nullptr;
    const bool compare_live = b == nullptr && existed;  // unknown content: read and compare
    std::unique_ptr<RandomAccessFile> reader;
    if (compare_live) {
      SAIL_ASSIGN_OR_RETURN(reader, env_->NewRandomAccessFile(path));
    }
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> w, env_->NewAppendableFile(path));
    SAIL_RETURN_IF_ERROR(w->Truncate(f.size).WithContext(where));
    const uint32_t ps = f.page_size;
    const uint64_t npages = f.pages.size();
    const uint64_t bpages = b != nullptr ? b->pages.size() : 0;
    // Phase 1: which pages differ.
    std::vector<uint64_t> need;
    constexpr uint64_t kChunkPages = 64;  // live pages compared per read
    for (uint64_t p0 = 0; p0 < npages; p0 += kChunkPages) {
      const uint64_t pn = std::min(npages, p0 + kChunkPages);
      size_t got = 0;
      if (compare_live) {
        live.assign((pn - p0) * ps, '\0');
        SAIL_RETURN_IF_ERROR(reader->Read(p0 * ps, live.size(), live.data(), &got));
        std::fill(live.begin() + static_cast<std::ptrdiff_t>(got), live.end(), '\0');
      }
      for (uint64_t p = p0; p < pn; ++p) {
        const PageEntry& e = f.pages[p];
        const uint64_t len = std::min<uint64_t>(ps, f.size - p * ps);
        bool differs;
        if (b != nullptr) {
          // Live == basis. A page the truncate changed (the last, partial one,
          // or pages that used to be past the end) is rewritten unless zero.
          const bool last_partial = len < ps || (b->size % ps != 0 && p == b->size / ps);
          if (p < bpages && !last_partial) {
            differs = b->pages[p].checksum != e.checksum;
          } else {
            differs = p >= bpages ? e.segment != 0 : true;
          }
        } else if (compare_live) {
          ++stats.pages_compared;
          differs = Checksum64(live.data() + (p - p0) * ps, ps) != e.checksum;
        } else {
          differs = e.segment != 0;  // a new file is all zeros after the truncate
        }
        if (differs) need.push_back(p);
      }
    }
    // Phase 2: copy them in segment order (sequential reads), coalescing runs
    // that are contiguous both in the segment and in the file.
    std::sort(need.begin(), need.end(), [&f](uint64_t x, uint64_t y) {
      const PageEntry& a = f.pages[x];
      const PageEntry& c = f.pages[y];
      return a.segment != c.segment ? a.segment < c.segment : a.slot != c.slot ? a.slot < c.slot : x < y;
    });
    const uint32_t slots_per_page = ps / kSlotBytes;
    for (size_t i = 0; i < need.size();) {
      const PageEntry& e0 = f.pages[need[i]];
      size_t j = i + 1;
      while (j < need.size() && j - i < 256 && e0.segment != 0 && need[j] == need[j - 1] + 1 &&
             f.pages[need[j]].segment == e0.segment &&
             f.pages[need[j]].slot == f.pages[need[j - 1]].slot + slots_per_page) {
        ++j;
      }
      const size_t run = j - i;
      page.resize(run * ps);
      if (e0.segment == 0) {
        std::fill(page.begin(), page.end(), '\0');
      } else {
        SAIL_ASSIGN_OR_RETURN(const RandomAccessFile* seg, Segment(e0.segment));
        const uint64_t soff = kSegmentHeaderBytes + uint64_t{e0.slot} * kSlotBytes;
        Status rs = seg->ReadExact(soff, page.size(), page.data());
        for (size_t k = 0; rs.ok() && k < run; ++k) {
          if (Checksum64(page.data() + k * ps, ps) != f.pages[need[i + k]].checksum) {
            rs = Status::Corruption("page " + std::to_string(need[i + k]) + ": checksum mismatch in segment " +
                                    SegmentName(e0.segment) + " at offset " + std::to_string(soff + k * ps));
          }
        }
        if (!rs.ok()) return rs.WithContext(where + ", file " + f.name);
      }
      const uint64_t off = need[i] * ps;
      const uint64_t len = std::min<uint64_t>(run * ps, f.size - off);
      SAIL_RETURN_IF_ERROR(w->Write(off, std::string_view(page.data(), len)).WithContext(where));
      stats.pages_written += run;
      i = j;
    }
    SAIL_RETURN_IF_ERROR(w->Close());
  }
  // The live files are a cache of (head snapshot + journal): they need not be
  // durable, but their names should be, so a restart finds the same set.
  for (const std::string& d : dirs_changed) {
    SAIL_RETURN_IF_ERROR(env_->SyncDir(d.empty() ? live_dir : live_dir + "/" + d));
  }
  if (stats_out != nullptr) *stats_out = stats;
  return Status::Ok();
}

StatusOr<SnapshotRow> SnapshotStore::Rollback(uint64_t id, std::span<PagedFile* const> files,
                                              const std::string& live_dir, const SnapshotMeta& current,
                                              RestoreStats* stats) {
  auto lock = Lock();
  {
    auto target = LoadIndex(id);  // refuse early if the target is unreadable
    if (!target.ok()) return target.status().WithContext("rollback");
  }
  SnapshotMeta pre = current;
  pre.kind = "pre-rollback";
  if (pre.label.empty()) pre.label = "before rollback to " + std::to_string(id);
  SAIL_ASSIGN_OR_RETURN(SnapshotRow undo, Create(files, pre, /*set_head=*/true));
  // From here the head is `undo` and the files' dirty sets are empty. If the
  // restore or the head change fails, put the live files back to `undo` so
  // that they equal the head again (a partly restored directory would make
  // the next snapshot, built from empty dirty sets, silently wrong). basis 0:
  // compare every page, whatever the failed restore left.
  Status s = Restore(id, live_dir, undo.id, stats);
  if (s.ok()) s = catalog_->SetHead(Head{id, current.journal_seq});
  if (!s.ok()) {
    Status back = Restore(undo.id, live_dir, /*basis=*/0);
    if (!back.ok()) {
      return s.WithContext("rollback (and putting the live files back to snapshot " + std::to_string(undo.id) +
                           " failed too: " + back.ToString() + "; restart to recover them)");
    }
    return s.WithContext("rollback (live files left at snapshot " + std::to_string(undo.id) + ", the head)");
  }
  return undo;
}

Status SnapshotStore::Verify(uint64_t id, VerifyReport* report) {
  auto lock = Lock();
  // Verify reads every stored page (seconds at 1 GB). It gives the mutex up
  // every kVerifyStride pages, and waits there while another thread wants it
  // (the tick thread's Capture, the I/O thread's List/Get), so those never
  // wait for a whole verify. What it uses across those windows is its own:
  // the rows and indexes it loaded (immutable shared_ptrs), and the segment
  // files, which garbage collection does not unlink while a verify runs
  // (verifiers_; deferred_unlinks_).
  ++verifiers_;
  struct Unpin {
    SnapshotStore* s;
    ~Unpin() { --s->verifiers_; }
  } unpin{this};
  uint64_t since_yield = 0;
  auto window = [&] {
    if (++since_yield < kVerifyStride) return;
    since_yield = 0;
    lock.unlock();
    if (verify_hook_) verify_hook_(report->pages_checked);
    while (waiting_.load() > 0) std::this_thread::yield();
    lock.lock();
  };
  *report = VerifyReport{};
  std::vector<SnapshotRow> rows;
  if (id != 0) {
    SAIL_ASSIGN_OR_RETURN(SnapshotRow r, catalog_->GetSnapshot(id));
    rows.push_back(std::move(r));
  } else {
    SAIL_ASSIGN_OR_RETURN(rows, catalog_->ListSnapshots(false));
  }
  // Verification must read the disk, not trust indexes decoded earlier.
  index_cache_.clear();
  segments_.clear();
  std::map<std::pair<uint32_t, uint32_t>, bool> checked;  // (segment, slot) -> intact
  auto problem = [report](std::string m) {
    if (report->problems.size() < kMaxProblems) report->problems.push_back(std::move(m));
  };
  std::string page;
  Status first;
  for (const SnapshotRow& row : rows) {
    ++report->snapshots_checked;
    bool ok = true;
    auto index = LoadIndex(row);
    if (!index.ok()) {
      problem(index.status().ToString());
      if (first.ok()) first = index.status();
      report->intact.emplace_back(row.id, false);
      continue;
    }
    for (const FileIndex& f : (*index)->files) {
      page.resize(f.page_size);
      for (size_t p = 0; p < f.pages.size(); ++p) {
        const PageEntry& e = f.pages[p];
        if (e.segment == 0) {
          if (e.checksum != ZeroChecksum(f.page_size)) {
            ok = false;
            problem("snapshot " + std::to_string(row.id) + " file " + f.name + " page " + std::to_string(p) +
                    ": zero-page entry with a wrong checksum");
          }
          continue;
        }
        auto key = std::make_pair(e.segment, e.slot);
        auto it = checked.find(key);
        if (it == checked.end()) {
          window();
          Status s = ReadStoredPage(e, f.page_size, page.data());
          ++report->pages_checked;
          report->bytes_checked += f.page_size;
          it = checked.emplace(key, s.ok()).first;
          if (!s.ok()) {
            problem("snapshot " + std::to_string(row.id) + " file " + f.name + " page " + std::to_string(p) + ": " +
                    s.ToString());
            if (first.ok()) first = s;
          }
        }
        if (!it->second) ok = false;
      }
    }
    report->intact.emplace_back(row.id, ok);
  }
  // Whole-file checksums of every segment the checked snapshots use (all
  // catalogued segments when verifying everything).
  std::set<uint32_t> segs;
  if (id == 0) {
    SAIL_ASSIGN_OR_RETURN(std::vector<SegmentRow> all, catalog_->ListSegments());
    for (const SegmentRow& r : all) segs.insert(r.id);
  } else {
    for (const auto& [key, good] : checked) segs.insert(key.first);
    for (const SnapshotRow& row : rows) segs.insert(row.segment);
  }
  for (uint32_t seg : segs) {
    uint64_t bytes = 0;
    Status s = CheckWholeSegment(env_, SegmentPath(seg), &bytes);
    report->bytes_checked += bytes;
    if (!s.ok()) {
      problem(s.ToString());
      if (first.ok()) first = s;
      // Every snapshot that uses the segment is suspect.
      for (auto& [sid, good] : report->intact) {
        auto r = catalog_->GetSnapshot(sid);
        if (!r.ok()) continue;
        auto idx = LoadIndex(*r);
        if (!idx.ok()) {
          good = false;
          continue;
        }
        bool uses = r->segment == seg;
        for (const FileIndex& f : (*idx)->files) {
          for (const BlockRef& b : f.blocks) uses = uses || b.segment == seg;
          for (const PageEntry& e : f.pages) uses = uses || e.segment == seg;
        }
        if (uses) good = false;
      }
    }
  }
  index_cache_.clear();
  if (!report->problems.empty()) {
    std::string intact;
    for (const auto& [sid, good] : report->intact) {
      if (good) intact += (intact.empty() ? "" : ",") + std::to_string(sid);
    }
    return Status::Corruption(report->problems.front() + " (" + std::to_string(report->problems.size()) +
                              " problem(s); intact snapshots: " + (intact.empty() ? "none" : intact) + ")");
  }
  return first;
}

Status SnapshotStore::Retain(size_t keep, GcStats* stats) {
  auto lock = Lock();
  if (keep == 0) return Status::InvalidArgument("retain: --keep must be at least 1");
  SAIL_ASSIGN_OR_RETURN(std::vector<SnapshotRow> rows, catalog_->ListSnapshots(false));
  SAIL_ASSIGN_OR_RETURN(std::optional<Head> head, catalog_->GetHead());
  std::vector<uint64_t> doomed;
  for (size_t i = 0; i + keep < rows.size(); ++i) {
    if (head && rows[i].id == head->snapshot_id) continue;
    doomed.push_back(rows[i].id);
  }
  if (!doomed.empty()) SAIL_RETURN_IF_ERROR(catalog_->DeleteSnapshots(doomed).WithContext("retain"));
  for (uint64_t d : doomed) index_cache_.erase(d);
  GcStats local;
  GcStats* st = stats != nullptr ? stats : &local;
  Status s = CollectGarbage(st);
  st->snapshots_deleted = doomed.size();
  return s;
}

Status SnapshotStore::CollectGarbage(GcStats* stats_out) {
  auto lock = Lock();
  GcStats stats;
  SAIL_ASSIGN_OR_RETURN(std::vector<SnapshotRow> rows, catalog_->ListSnapshots(false));
  std::set<uint32_t> referenced;
  std::set<std::pair<uint32_t, uint32_t>> live_pages;
  for (const SnapshotRow& row : rows) {
    auto index = LoadIndex(row);
    if (!index.ok()) return index.status().WithContext("garbage collection refused (nothing deleted)");
    referenced.insert(row.segment);
    for (const FileIndex& f : (*index)->files) {
      for (const BlockRef& b : f.blocks) referenced.insert(b.segment);
      for (const PageEntry& e : f.pages) {
        if (e.segment == 0) continue;
        referenced.insert(e.segment);
        if (live_pages.insert({e.segment, e.slot}).second) stats.live_page_bytes += f.page_size;
      }
    }
  }
  SAIL_ASSIGN_OR_RETURN(std::vector<SegmentRow> segs, catalog_->ListSegments());
  std::vector<uint32_t> doomed;
  for (const SegmentRow& sr : segs) {
    if (referenced.count(sr.id) != 0) {
      ++stats.segments_live;
      stats.bytes_live += sr.bytes;
    } else {
      doomed.push_back(sr.id);
      stats.bytes_freed += sr.bytes;
    }
  }
  if (!doomed.empty()) {
    // Catalog first: a crash after it leaves only unreferenced files, which
    // Open() deletes; the reverse order could leave rows pointing at nothing.
    SAIL_RETURN_IF_ERROR(catalog_->DeleteSegments(doomed).WithContext("garbage collection"));
  }
  // A verify running (it reads segment files between its lock windows)
  // keeps them: they are unlinked by a later collection, or by Open's sweep
  // (unknown files) after a restart.
  deferred_unlinks_.insert(doomed.begin(), doomed.end());
  if (verifiers_ == 0 && !deferred_unlinks_.empty()) {
    for (uint32_t id : deferred_unlinks_) {
      segments_.erase(id);
      Status s = env_->RemoveFile(SegmentPath(id));
      if (!s.ok() && s.code() != StatusCode::kNotFound) return s.WithContext("garbage collection");
    }
    deferred_unlinks_.clear();
    SAIL_RETURN_IF_ERROR(env_->SyncDir(dir_ + "/segments"));
  }
  stats.segments_deleted = doomed.size();
  if (stats_out != nullptr) *stats_out = stats;
  return Status::Ok();
}

Status SnapshotStore::Compact(double max_live_fraction, CompactStats* stats_out) {
  auto lock = Lock();
  CompactStats stats;
  if (!(max_live_fraction > 0 && max_live_fraction <= 1)) {
    return Status::InvalidArgument("compact: live fraction must be in (0, 1]");
  }
  SAIL_ASSIGN_OR_RETURN(std::vector<SnapshotRow> rows, catalog_->ListSnapshots(false));
  SAIL_ASSIGN_OR_RETURN(std::vector<SegmentRow> segs, catalog_->ListSegments());
  index_cache_.clear();
  std::vector<std::shared_ptr<const Index>> indexes;
  for (const SnapshotRow& row : rows) {
    auto index = LoadIndex(row);
    if (!index.ok()) return index.status().WithContext("compact refused (nothing changed)");
    indexes.push_back(*index);
  }
  // Live bytes per segment: distinct pages, distinct blocks, manifests.
  std::map<uint32_t, uint64_t> live;
  std::set<std::pair<uint32_t, uint32_t>> seen_pages;
  std::set<std::pair<uint32_t, uint64_t>> seen_blocks;
  for (size_t i = 0; i < rows.size(); ++i) {
    live[rows[i].segment] += rows[i].manifest_length;
    for (const FileIndex& f : indexes[i]->files) {
      for (const BlockRef& b : f.blocks) {
        if (seen_blocks.insert({b.segment, b.offset}).second) live[b.segment] += b.length;
      }
      for (const PageEntry& e : f.pages) {
        if (e.segment != 0 && seen_pages.insert({e.segment, e.slot}).second) live[e.segment] += f.page_size;
      }
    }
  }
  std::set<uint32_t> victims;
  uint64_t victim_bytes = 0;
  for (const SegmentRow& sr : segs) {
    auto it = live.find(sr.id);
    if (it == live.end()) continue;  // unreferenced: plain GC deletes it
    // Header and footer count as live: a small segment that is all live
    // (e.g. a snapshot that changed nothing) is never worth rewriting.
    const uint64_t used = it->second + kSegmentHeaderBytes + kFooterBytes;
    if (static_cast<double>(used) < max_live_fraction * static_cast<double>(sr.bytes)) {
      victims.insert(sr.id);
      victim_bytes += sr.bytes;
    }
  }
  if (victims.empty()) {
    if (stats_out != nullptr) *stats_out = stats;
    return Status::Ok();
  }
  const uint32_t seg_id = next_segment_++;
  const std::string final_path = SegmentPath(seg_id);
  const std::string tmp_path = final_path + ".tmp";
  const int64_t now = env_->NowUnixMillis();
  std::vector<SnapshotRow> changed_rows;
  Status s = [&]() -> Status {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> wf, env_->NewWritableFile(tmp_path));
    SegmentWriter w(std::move(wf), options_.write_buffer_bytes);
    SAIL_RETURN_IF_ERROR(w.Append(EncodeSegmentHeader(seg_id, now)));
    // 1. Live pages of the victims, each copied once (checksummed on the way).
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> moved;  // old (segment, slot) -> new slot
    uint32_t slot = 0;
    std::string page;
    for (const auto& index : indexes) {
      for (const FileIndex& f : index->files) {
        page.resize(f.page_size);
        for (const PageEntry& e : f.pages) {
          if (victims.count(e.segment) == 0 || moved.count({e.segment, e.slot}) != 0) continue;
          SAIL_RETURN_IF_ERROR(ReadStoredPage(e, f.page_size, page.data()).WithContext("compact"));
          SAIL_RETURN_IF_ERROR(w.Append(page));
          moved[{e.segment, e.slot}] = slot;
          slot += f.page_size / kSlotBytes;
          ++stats.pages_copied;
        }
      }
    }
    // 2. Blocks stored in a victim or pointing into one; 3. manifests.
    std::map<std::pair<uint32_t, uint64_t>, BlockRef> new_blocks;  // old (segment, offset) -> new ref
    for (size_t i = 0; i < rows.size(); ++i) {
      Index updated = *indexes[i];
      bool touched = victims.count(rows[i].segment) != 0;
      for (FileIndex& f : updated.files) {
        for (size_t b = 0; b < f.blocks.size(); ++b) {
          const size_t first = b * f.pages_per_block;
          const size_t n = f.blocks[b].entries;
          bool redo = victims.count(f.blocks[b].segment) != 0;
          for (size_t p = first; p < first + n; ++p) {
            auto m = moved.find({f.pages[p].segment, f.pages[p].slot});
            if (f.pages[p].segment != 0 && m != moved.end()) {
              f.pages[p].segment = seg_id;
              f.pages[p].slot = m->second;
              redo = true;
            }
          }
          if (!redo) continue;
          touched = true;
          const auto key = std::make_pair(f.blocks[b].segment, f.blocks[b].offset);
          auto nb = new_blocks.find(key);
          if (nb == new_blocks.end()) {
            std::string enc = EncodeBlock(f.pages, first, n);
            BlockRef r{seg_id, static_cast<uint32_t>(n), w.offset(), static_cast<uint32_t>(enc.size()),
                       Checksum64(enc.data(), enc.size())};
            SAIL_RETURN_IF_ERROR(w.Append(enc));
            ++stats.blocks_rewritten;
            nb = new_blocks.emplace(key, r).first;
          }
          f.blocks[b] = nb->second;
        }
      }
      if (!touched) continue;
      std::string manifest = EncodeManifest(updated);
      SnapshotRow r = rows[i];
      r.segment = seg_id;
      r.manifest_offset = w.offset();
      r.manifest_length = manifest.size();
      r.manifest_checksum = Checksum64(manifest.data(), manifest.size());
      SAIL_RETURN_IF_ERROR(w.Append(manifest));
      ++stats.manifests_rewritten;
      changed_rows.push_back(std::move(r));
    }
    SAIL_RETURN_IF_ERROR(w.Finish());
    stats.bytes_written = w.offset();
    SAIL_RETURN_IF_ERROR(env_->RenameFile(tmp_path, final_path));
    SAIL_RETURN_IF_ERROR(env_->SyncDir(dir_ + "/segments"));
    return catalog_->UpdateManifests(changed_rows, SegmentRow{seg_id, stats.bytes_written, now});
  }();
  index_cache_.clear();
  if (!s.ok()) {
    DiscardSegment(seg_id, tmp_path, final_path);
    return s.WithContext("compact");
  }
  stats.segments_compacted = victims.size();
  stats.bytes_reclaimed = victim_bytes > stats.bytes_written ? victim_bytes - stats.bytes_written : 0;
  if (stats_out != nullptr) *stats_out = stats;
  return CollectGarbage(nullptr);
}

}  // namespace sail::storage
