#include "storage/journal.h"

#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <utility>

#include "storage/coding.h"
#include "util/hash.h"

namespace sail::storage {

namespace {

constexpr char kMagic[8] = {'S', 'A', 'I', 'L', 'J', 'N', 'L', '\0'};

std::string SegmentName(uint64_t first_seq) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%020" PRIu64 ".jnl", first_seq);
  return buf;
}

bool ParseSegmentName(const std::string& name, uint64_t* first_seq) {
  if (name.size() != 24 || name.compare(20, 4, ".jnl") != 0) return false;
  uint64_t v = 0;
  for (int i = 0; i < 20; ++i) {
    if (name[i] < '0' || name[i] > '9') return false;
    v = v * 10 + static_cast<uint64_t>(name[i] - '0');
  }
  *first_seq = v;
  return true;
}

std::string EncodeHeader(uint64_t first_seq) {
  std::string h(kMagic, 8);
  PutFixed32(&h, kJournalVersion);
  PutFixed32(&h, static_cast<uint32_t>(kJournalHeaderBytes));
  PutFixed64(&h, first_seq);
  PutFixed64(&h, Checksum64(h.data(), h.size()));
  return h;
}

void EncodeRecord(std::string* out, uint64_t seq, const Journal::Entry& e) {
  const size_t start = out->size();
  PutFixed64(out, 0);  // checksum, filled below
  PutFixed64(out, seq);
  PutFixed32(out, static_cast<uint32_t>(e.payload.size()));
  PutFixed16(out, static_cast<uint16_t>(e.key.size()));
  out->push_back(static_cast<char>(e.type));
  out->push_back('\0');
  out->append(e.key);
  out->append(e.payload);
  const uint64_t c = Checksum64(out->data() + start + 8, out->size() - start - 8);
  EncodeFixed64(out->data() + start, c);
}

enum class Parse { kOk, kTruncated, kBad };

// Parses the record at data[pos..]; on kOk fills rec (if non-null) and *len.
Parse ParseRecord(std::string_view data, size_t pos, JournalRecord* rec, size_t* len) {
  if (data.size() - pos < kJournalRecordHeaderBytes) return Parse::kTruncated;
  const char* p = data.data() + pos;
  const uint64_t checksum = DecodeFixed64(p);
  const uint32_t plen = DecodeFixed32(p + 16);
  const uint16_t klen = DecodeFixed16(p + 20);
  const auto type = static_cast<uint8_t>(p[22]);
  if (type == 0 || p[23] != 0 || klen > kMaxKeyBytes || plen > kMaxPayloadBytes) return Parse::kBad;
  const size_t total = kJournalRecordHeaderBytes + klen + plen;
  if (data.size() - pos < total) return Parse::kTruncated;
  if (Checksum64(p + 8, total - 8) != checksum) return Parse::kBad;
  if (rec != nullptr) {
    rec->seq = DecodeFixed64(p + 8);
    rec->type = type;
    rec->key.assign(p + kJournalRecordHeaderBytes, klen);
    rec->payload.assign(p + kJournalRecordHeaderBytes + klen, plen);
  }
  *len = total;
  return Parse::kOk;
}

// True if a valid record with seq in [lo, hi] starts anywhere in data[from..]:
// then damage before it is not a torn tail but lost acknowledged data.
bool ValidRecordAfter(std::string_view data, size_t from, uint64_t lo, uint64_t hi) {
  for (size_t pos = from; pos + kJournalRecordHeaderBytes <= data.size(); ++pos) {
    const uint64_t seq = DecodeFixed64(data.data() + pos + 8);
    if (seq < lo || seq > hi) continue;
    size_t len = 0;
    if (ParseRecord(data, pos, nullptr, &len) == Parse::kOk) return true;
  }
  return false;
}

struct SegmentScan {
  uint64_t valid_bytes = 0;
  uint64_t last_seq = 0;  // 0 = no records
  JournalTail::Kind kind = JournalTail::Kind::kClean;
};

// Scans one segment. expected_seq: the seq its first record must carry.
Status ScanSegment(const std::string& path, std::string_view data, uint64_t name_seq, bool is_last,
                   uint64_t after_seq, const std::function<Status(const JournalRecord&)>& fn, SegmentScan* out) {
  *out = SegmentScan{};
  if (data.size() < kJournalHeaderBytes) {
    // Only the creation of the newest segment can be torn this early.
    bool zero_or_prefix = std::memcmp(data.data(), kMagic, std::min<size_t>(data.size(), 8)) == 0 ||
                          data.find_first_not_of('\0') == std::string_view::npos;
    if (is_last && zero_or_prefix) {
      out->kind = JournalTail::Kind::kTruncated;
      out->last_seq = name_seq - 1;
      return Status::Ok();
    }
    return Status::Corruption(path + ": journal segment shorter than its header");
  }
  if (std::memcmp(data.data(), kMagic, 8) != 0) {
    if (is_last && data.find_first_not_of('\0') == std::string_view::npos) {
      out->kind = JournalTail::Kind::kTruncated;
      out->last_seq = name_seq - 1;
      return Status::Ok();
    }
    return Status::Corruption(path + ": not a journal segment (bad magic)");
  }
  const uint32_t version = DecodeFixed32(data.data() + 8);
  if (Checksum64(data.data(), 24) != DecodeFixed64(data.data() + 24)) {
    return Status::Corruption(path + ": journal segment header checksum mismatch");
  }
  if (version != kJournalVersion) {
    return Status::Unsupported(path + ": journal format version " + std::to_string(version) +
                               " (this build reads version " + std::to_string(kJournalVersion) + ")");
  }
  const uint64_t first_seq = DecodeFixed64(data.data() + 16);
  if (first_seq != name_seq) return Status::Corruption(path + ": header first_seq disagrees with file name");

  uint64_t expect = first_seq;
  size_t pos = kJournalHeaderBytes;
  JournalRecord rec;
  while (pos < data.size()) {
    size_t len = 0;
    Parse p = ParseRecord(data, pos, &rec, &len);
    if (p == Parse::kOk && rec.seq != expect) {
      return Status::Corruption(path + ": record at offset " + std::to_string(pos) + " has seq " +
                                std::to_string(rec.seq) + ", expected " + std::to_string(expect));
    }
    if (p != Parse::kOk) {
      std::string where = path + ": damaged record at offset " + std::to_string(pos);
      if (!is_last) return Status::Corruption(where + " in a sealed segment");
      // Also for kTruncated: a flipped bit in a record's length field makes it
      // look as if it ran past the end, and must not silently drop the
      // acknowledged records behind it. A real torn tail has none after it.
      if (ValidRecordAfter(data, pos + 1, expect, expect + 1)) {
        return Status::Corruption(where + " followed by valid records (not a torn tail)");
      }
      out->kind = p == Parse::kTruncated ? JournalTail::Kind::kTruncated : JournalTail::Kind::kBadChecksum;
      break;
    }
    if (rec.seq > after_seq && fn) SAIL_RETURN_IF_ERROR(fn(rec));
    pos += len;
    ++expect;
  }
  out->valid_bytes = pos;
  out->last_seq = expect - 1;
  return Status::Ok();
}

StatusOr<std::vector<uint64_t>> ListSegments(Env* env, const std::string& dir) {
  SAIL_ASSIGN_OR_RETURN(std::vector<std::string> names, env->GetChildren(dir));
  std::vector<uint64_t> out;
  for (const std::string& n : names) {
    uint64_t s = 0;
    if (ParseSegmentName(n, &s)) out.push_back(s);
  }
  return out;  // GetChildren sorts; fixed-width names sort numerically
}

Status ScanAll(Env* env, const std::string& dir, const std::vector<uint64_t>& segs, uint64_t after_seq,
               const std::function<Status(const JournalRecord&)>& fn, JournalTail* tail) {
  *tail = JournalTail{};
  uint64_t prev_last = 0;
  for (size_t i = 0; i < segs.size(); ++i) {
    const std::string path = dir + "/" + SegmentName(segs[i]);
    std::string data;
    SAIL_RETURN_IF_ERROR(env->ReadFileToString(path, &data));
    if (i > 0 && segs[i] != prev_last + 1) {
      return Status::Corruption(path + ": gap in journal (previous segment ends at seq " +
                                std::to_string(prev_last) + ")");
    }
    SegmentScan scan;
    SAIL_RETURN_IF_ERROR(ScanSegment(path, data, segs[i], i + 1 == segs.size(), after_seq, fn, &scan));
    prev_last = scan.last_seq;
    tail->segment = path;
    tail->valid_bytes = scan.valid_bytes;
    tail->dropped_bytes = data.size() - scan.valid_bytes;
    tail->kind = scan.kind;
    tail->last_seq = scan.last_seq;
  }
  return Status::Ok();
}

}  // namespace

std::string_view JournalTailKindName(JournalTail::Kind k) noexcept {
  switch (k) {
    case JournalTail::Kind::kClean: return "clean";
    case JournalTail::Kind::kTruncated: return "truncated";
    case JournalTail::Kind::kBadChecksum: return "bad-checksum";
  }
  return "unknown";
}

Status ScanJournal(Env* env, const std::string& dir, uint64_t after_seq,
                   const std::function<Status(const JournalRecord&)>& fn, JournalTail* tail) {
  SAIL_ASSIGN_OR_RETURN(std::vector<uint64_t> segs, ListSegments(env, dir));
  JournalTail local;
  return ScanAll(env, dir, segs, after_seq, fn, tail != nullptr ? tail : &local);
}

Journal::Journal(Env* env, std::string dir, JournalOptions options)
    : env_(env), dir_(std::move(dir)), options_(options) {}

Journal::~Journal() = default;

StatusOr<std::unique_ptr<Journal>> Journal::Open(Env* env, const std::string& dir, JournalOptions options,
                                                 JournalTail* tail_out, uint64_t first_seq_if_empty) {
  if (first_seq_if_empty == 0) return Status::InvalidArgument("journal: first sequence number must be >= 1");
  SAIL_RETURN_IF_ERROR(env->CreateDirIfMissing(dir));
  std::unique_ptr<Journal> j(new Journal(env, dir, options));
  SAIL_ASSIGN_OR_RETURN(j->segments_, ListSegments(env, dir));
  JournalTail tail;
  SAIL_RETURN_IF_ERROR(ScanAll(env, dir, j->segments_, UINT64_MAX, nullptr, &tail));
  if (tail_out != nullptr) *tail_out = tail;
  if (j->segments_.empty()) {
    j->next_seq_ = first_seq_if_empty;
    SAIL_RETURN_IF_ERROR(j->StartSegment(first_seq_if_empty));
    return j;
  }
  j->next_seq_ = tail.last_seq + 1;
  const std::string active = dir + "/" + SegmentName(j->segments_.back());
  if (tail.valid_bytes < kJournalHeaderBytes) {
    // The newest segment's header itself was torn: rewrite it.
    const uint64_t first = j->segments_.back();
    j->segments_.pop_back();
    SAIL_RETURN_IF_ERROR(j->StartSegment(first));
    return j;
  }
  SAIL_ASSIGN_OR_RETURN(j->active_, env->NewAppendableFile(active));
  j->durable_size_ = tail.valid_bytes;
  if (tail.dropped_bytes > 0) {
    SAIL_RETURN_IF_ERROR(j->active_->Truncate(tail.valid_bytes));
    SAIL_RETURN_IF_ERROR(j->active_->Sync());
  }
  return j;
}

Status Journal::StartSegment(uint64_t first_seq) {
  const std::string path = dir_ + "/" + SegmentName(first_seq);
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> f, env_->NewWritableFile(path));
  Status s = f->Append(EncodeHeader(first_seq));
  if (s.ok()) s = f->Sync();
  if (s.ok()) s = env_->SyncDir(dir_);
  if (!s.ok()) {
    f.reset();
    (void)env_->RemoveFile(path);
    return s;
  }
  active_ = std::move(f);
  durable_size_ = kJournalHeaderBytes;
  segments_.push_back(first_seq);
  return Status::Ok();
}

Status Journal::Repair() {
  // Cut whatever a failed write left after the last durable record. Until this
  // succeeds no record may follow (it would sit behind garbage).
  Status s = active_ ? active_->Truncate(durable_size_) : Status::Ok();
  if (s.ok() && active_) s = active_->Sync();
  if (s.ok()) {
    needs_repair_ = false;
    health_ = Status::Ok();
  } else {
    health_ = s;
  }
  return s;
}

uint64_t Journal::first_seq() const { return segments_.empty() ? next_seq_ : segments_.front(); }

StatusOr<uint64_t> Journal::Append(uint8_t type, std::string_view key, std::string_view payload, bool sync) {
  Entry e{type, key, payload};
  return WriteRecords(std::span<const Entry>(&e, 1), sync);
}

StatusOr<uint64_t> Journal::AppendBatch(std::span<const Entry> entries) {
  if (entries.empty()) return Status::InvalidArgument("journal: empty batch");
  return WriteRecords(entries, true);
}

StatusOr<uint64_t> Journal::WriteRecords(std::span<const Entry> entries, bool sync) {
  for (const Entry& e : entries) {
    if (e.type == 0) return Status::InvalidArgument("journal: record type 0 is reserved");
    if (e.key.size() > kMaxKeyBytes) return Status::InvalidArgument("journal: idempotency key longer than 256 bytes");
    if (e.payload.size() > kMaxPayloadBytes) return Status::InvalidArgument("journal: payload larger than 64 MiB");
  }
  if (needs_repair_ || !active_) {
    if (!active_) {
      SAIL_RETURN_IF_ERROR(StartSegment(next_seq_));
    } else {
      Status s = Repair();
      if (!s.ok()) return s.WithContext("journal cannot persist (tail repair failed)");
    }
  }
  if (durable_size_ >= options_.max_segment_bytes && durable_size_ > kJournalHeaderBytes) {
    // Records of the old segment written without a sync become durable
    // before any record of the new one can.
    if (unsynced_ && options_.sync) {
      Status s = active_->Sync();
      if (!s.ok()) {
        health_ = s;
        return s.WithContext("journal: syncing the segment before a roll");
      }
      unsynced_ = false;
    }
    std::unique_ptr<WritableFile> old = std::move(active_);
    Status s = StartSegment(next_seq_);
    if (!s.ok()) {
      // Keep the old segment active; this input is refused (not written) and
      // the next Append retries the roll (NewWritableFile truncates any
      // half-made file of the same name).
      active_ = std::move(old);
      return s.WithContext("journal: starting a new segment");
    }
  }
  std::string buf;
  uint64_t seq = next_seq_;
  for (const Entry& e : entries) EncodeRecord(&buf, seq++, e);
  Status s = active_->Write(durable_size_, buf);
  if (s.ok() && options_.sync && sync) s = active_->Sync();
  if (s.ok() && options_.sync) unsynced_ = !sync;
  if (!s.ok()) {
    needs_repair_ = true;
    (void)Repair();  // best effort now; Append retries it
    health_ = s;
    return s;
  }
  durable_size_ += buf.size();
  next_seq_ = seq;
  health_ = Status::Ok();
  return seq - 1;
}

Status Journal::Replay(uint64_t after_seq, const std::function<Status(const JournalRecord&)>& fn) const {
  JournalTail tail;
  SAIL_RETURN_IF_ERROR(ScanAll(env_, dir_, segments_, after_seq, fn, &tail));
  return Status::Ok();
}

Status Journal::DropBefore(uint64_t seq) {
  bool removed = false;
  while (segments_.size() > 1 && segments_[1] <= seq) {
    SAIL_RETURN_IF_ERROR(env_->RemoveFile(dir_ + "/" + SegmentName(segments_.front())));
    segments_.erase(segments_.begin());
    removed = true;
  }
  if (removed) SAIL_RETURN_IF_ERROR(env_->SyncDir(dir_));
  return Status::Ok();
}

}  // namespace sail::storage
