// sail::storage::Journal: the input journal. Every learning input is appended
// here, durably (write + fdatasync), BEFORE the daemon applies and acknowledges
// it. Restarting replays the records after the head snapshot's journal
// position, so the state after a crash equals the state after the last
// acknowledged input (or one more, if an input was durable but its ack was
// lost; its idempotency key then answers the client's re-send).
//
// Files (docs/storage.md, "Journal"): DIR/<first_seq, 20 digits>.jnl segment
// files, each a 32-byte header (magic "SAILJNL\0", version, first sequence
// number, checksum) followed by records:
//   u64 checksum   Checksum64 of every byte of the record after this field
//   u64 seq        1, 2, 3 ... contiguous across segments
//   u32 payload_len
//   u16 key_len    <= kMaxKeyBytes
//   u8  type       1..255, chosen by the caller (the daemon's input kinds)
//   u8  reserved   0
//   key bytes, payload bytes
//
// Recovery: a damaged record at the end of the last segment (truncated, or a
// bad checksum, with nothing valid after it) is a torn tail: Open() reports it
// in JournalTail and truncates it. Damage anywhere else (a sealed segment, or a
// bad record followed by a valid one) is kCorruption: acknowledged data would
// be lost, so the journal refuses to open.
//
// Thread-safety: a Journal is used by one thread at a time.
// Failure: a failed Append leaves no record behind (the partial bytes are cut
// off, now or at the next Append, which first repairs the tail); the caller
// must not acknowledge the input. Once the disk accepts writes again, Append
// works again.
#ifndef SAIL_STORAGE_JOURNAL_H_
#define SAIL_STORAGE_JOURNAL_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "util/env.h"
#include "util/status.h"

namespace sail::storage {

inline constexpr uint32_t kJournalVersion = 1;
inline constexpr size_t kJournalHeaderBytes = 32;
inline constexpr size_t kJournalRecordHeaderBytes = 24;
inline constexpr size_t kMaxKeyBytes = 256;
inline constexpr size_t kMaxPayloadBytes = 64u << 20;

struct JournalOptions {
  // A new segment starts once the active one holds at least this many bytes.
  uint64_t max_segment_bytes = 64u << 20;
  // fdatasync after each Append/AppendBatch. Only benchmarks turn it off.
  bool sync = true;
};

struct JournalRecord {
  uint64_t seq = 0;
  uint8_t type = 0;
  std::string key;      // idempotency key ("" = none)
  std::string payload;  // opaque to the journal
};

// What a scan found at the end of the journal.
struct JournalTail {
  enum class Kind { kClean, kTruncated, kBadChecksum };
  Kind kind = Kind::kClean;
  std::string segment;         // path of the last segment ("" if none)
  uint64_t valid_bytes = 0;    // length of its valid prefix
  uint64_t dropped_bytes = 0;  // bytes after it (cut off by Open)
  uint64_t last_seq = 0;       // last valid record (0 = none)
};
std::string_view JournalTailKindName(JournalTail::Kind k) noexcept;

// Reads the journal in dir without modifying it, calling fn for each record
// with seq > after_seq in order. Stops at the first non-OK fn result and
// returns it. kCorruption / kUnsupported as described above; a torn tail is
// not an error (see *tail).
Status ScanJournal(Env* env, const std::string& dir, uint64_t after_seq,
                   const std::function<Status(const JournalRecord&)>& fn, JournalTail* tail);

class Journal {
 public:
  struct Entry {
    uint8_t type = 0;
    std::string_view key;
    std::string_view payload;
  };

  // Opens (creating dir and a first segment if absent) and recovers the
  // journal: a torn tail is truncated (and reported in *tail if non-null).
  // If the journal is empty, the first record gets sequence number
  // first_seq_if_empty (so a journal recreated after loss continues the
  // snapshot's numbering).
  static StatusOr<std::unique_ptr<Journal>> Open(Env* env, const std::string& dir, JournalOptions options = {},
                                                 JournalTail* tail = nullptr, uint64_t first_seq_if_empty = 1);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  // Appends one record and (options.sync) makes it durable; returns its seq.
  // sync = false writes it without the fdatasync: it is durable once a later
  // synced Append/AppendBatch (or a segment roll) has synced the file, and a
  // power loss before that may lose it (a kill -9 does not: the write is in
  // the page cache). Only for records whose loss acknowledges nothing: the
  // daemon's idle-tick records, so that no fdatasync sits on the realtime
  // tick thread between inputs.
  // REQUIRES: type != 0, key.size() <= kMaxKeyBytes, payload.size() <= kMaxPayloadBytes
  // (else kInvalidArgument, nothing written).
  StatusOr<uint64_t> Append(uint8_t type, std::string_view key, std::string_view payload, bool sync = true);
  // Group commit: one write and one sync for all entries; all or none become
  // durable. Returns the seq of the last one. REQUIRES: !entries.empty().
  StatusOr<uint64_t> AppendBatch(std::span<const Entry> entries);

  // Calls fn for each record with seq > after_seq, in order.
  Status Replay(uint64_t after_seq, const std::function<Status(const JournalRecord&)>& fn) const;

  // Removes whole segments all of whose records have seq < seq (never the
  // active segment), then syncs the directory. Used once a snapshot makes
  // them unnecessary.
  Status DropBefore(uint64_t seq);

  uint64_t last_seq() const { return next_seq_ - 1; }  // 0 = nothing appended ever
  uint64_t first_seq() const;                            // first seq of the oldest segment
  size_t segment_count() const { return segments_.size(); }
  const std::string& dir() const { return dir_; }
  // OK, or the error that keeps the tail from being repaired (Append retries).
  const Status& health() const { return health_; }

 private:
  Journal(Env* env, std::string dir, JournalOptions options);
  Status OpenActive();
  Status StartSegment(uint64_t first_seq);
  Status Repair();
  StatusOr<uint64_t> WriteRecords(std::span<const Entry> entries, bool sync);

  Env* env_;
  std::string dir_;
  JournalOptions options_;
  std::vector<uint64_t> segments_;  // first seqs, ascending; back() is active
  std::unique_ptr<WritableFile> active_;
  uint64_t durable_size_ = 0;  // size of the active segment's valid prefix
  uint64_t next_seq_ = 1;
  bool needs_repair_ = false;
  bool unsynced_ = false;  // the active segment holds records written with sync = false
  Status health_;
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_JOURNAL_H_
