// TickLoop: the thread that owns the Agent and the simulated arm and runs the
// agent one tick (200 samples, 18.14 ms) at a time. Everything else (sessions,
// I/O) talks to it through two queues and the telemetry ring:
//  - Submit(Input): learning inputs (audio, silence, impose, reward, freeze),
//    applied in arrival order. Their completions are called ON THE TICK THREAD
//    and must only hand the result off (e.g. asio::post); they must not block.
//  - Query(fn): read-only requests (status), answered between two ticks.
//  - ring(): per-tick telemetry (TelemetryRing), read by anyone.
// The tick thread never performs I/O and never waits for a client: it holds
// its own mutex only to swap queues, and the ring's mutex only for one copy.
//
// Clocks (contract `--clock`):
//  - kRealtime: tick i starts at t0 + i * 200/11025 s (steady clock, computed
//    from i, so there is no accumulated drift). Buffered audio is consumed one
//    hop per tick; when none is buffered the tick is fed silence. Teacher
//    events take effect at the next tick. A tick that ends after the next
//    tick's start counts as a deadline miss; a late loop catches up by running
//    ticks back to back (more than 5 s behind, e.g. after a suspend, it
//    resynchronises and counts the skipped ticks).
//  - kStepped: time advances only by audio and silence. Inputs are applied
//    strictly in order: an input's audio is ticked (every complete hop) before
//    the next input is looked at, so an event applies at the exact tick in
//    whose samples it arrived (the tick that will hold the buffered partial
//    hop, if any). Same inputs in the same order => same states (determinism).
//
// Completion of audio inputs (say, silence): when every complete hop holding
// its samples has been applied. In stepped mode a trailing partial hop stays
// buffered (reported as pending_samples) until more audio completes it.
//
// Shutdown: Stop() lets the current tick finish, fails all unapplied inputs
// with shutting_down, answers audio that was applied (journaled) but not yet
// played to its end with an ok reply carrying "persisted": true,
// "resumes_after_restart": true and pending_samples > 0 (it is in the journal
// and the shutdown snapshot and plays after the restart; without a journal it
// is shutting_down), snapshots, calls Agent::Flush() and ends the thread. When
// refused ticks (the trees cannot grow) kept the loop from the in-flight
// batch's tick, that batch is answered the same way without being applied,
// and no shutdown snapshot is taken: the restart replays it from the journal.
#ifndef SAIL_DAEMON_TICK_LOOP_H_
#define SAIL_DAEMON_TICK_LOOP_H_

#include <atomic>
#include <chrono>
#include <map>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/idempotency.h"
#include "daemon/telemetry_ring.h"
#include "engine/agent/agent.h"
#include "sim/arm.h"
#include "storage/journal.h"
#include "storage/snapshot_store.h"
#include "util/status.h"

namespace sail::daemon {

enum class ClockMode { kRealtime, kStepped };
const char* ClockName(ClockMode m) noexcept;

inline constexpr double kTickSeconds =
    static_cast<double>(engine::kHopSamples) / engine::kSampleRate;  // 0.018140589...

struct TickLoopConfig {
  ClockMode clock = ClockMode::kRealtime;
  size_t telemetry_capacity = 33075;          // 10 minutes of ticks
  uint64_t max_backlog_samples = 11025 * 600;  // queued real audio (10 min); silence is free
  size_t idempotency_capacity = IdempotencyKeys::kDefaultCapacity;
  size_t step_window = 4096;                   // ticks behind step_us percentiles
  // Realtime: SCHED_FIFO priority for the tick thread (0 = leave it normal).
  // Best effort: without CAP_SYS_NICE or RLIMIT_RTPRIO it stays normal (logged).
  int rt_priority = 10;
};

// The outcome of one input, given to its completion.
struct InputResult {
  Status status;                // OK, or why it was not applied
  bool shutting_down = false;   // not applied because the daemon is stopping
  nlohmann::json result = nlohmann::json::object();
};
using Completion = std::function<void(InputResult)>;

// Where the loop keeps its snapshots (docs/storage.md §9c).
struct SnapshotBinding {
  storage::SnapshotStore* store = nullptr;  // must outlive the loop
  Env* env = nullptr;                       // for reading the live files
  std::string live_dir;                     // the agent's memory_dir (DIR/live)
  // Reopens the agent over live_dir after a rollback rewrote its files.
  std::function<StatusOr<std::unique_ptr<engine::Agent>>()> reopen;
  size_t keep = 0;            // retention after each snapshot (0 = keep all)
  uint64_t compact_every = 8; // Compact(0.5) after every this many snapshots
};

// The trees JSON a snapshot's app_meta holds (for `snapshot show`), or null
// if the blob is not one saild wrote.
nlohmann::json SnapshotTreesJson(std::string_view app_meta);

// What a snapshot operation answers (on the tick or the writer thread).
using SnapshotDone = std::function<void(StatusOr<nlohmann::json>)>;

struct Input {
  enum class Kind { kAudio, kSilence, kImpose, kReward, kFreeze };
  Kind kind = Kind::kAudio;
  std::vector<float> samples;  // kAudio: mono 11025 Hz, finite
  uint64_t silence_samples = 0;  // kSilence (with until_idle: the most it may run)
  int value = 0;   // kImpose: action 0..K; kReward: -1|+1; kFreeze: 1 freeze, 0 unfreeze
  int ticks = 1;   // kImpose: duration
  std::string key; // idempotency key ("" = none)
  Completion done; // may be empty
  // kSilence: end early, after the first of its ticks at which the arm is idle
  // (executed action 0) following one of its ticks at which the arm moved
  // (protocol `silence` "until": "idle"). The ticks it runs depend only on the
  // state, so a replay runs the same ones; a snapshot keeps the flags of one
  // that a shutdown left half-played (loop blob v2). REQUIRES the stepped
  // clock (the handler refuses it in realtime mode, where the loop feeds
  // silence itself and nothing else may be queued behind it).
  bool until_idle = false;
  // kAudio / kSilence: the reply lists each of its ticks' executed action
  // ("executed"), so a teacher needs no telemetry round trip.
  bool want_executed = false;
};

class TickLoop {
 public:
  // Takes ownership of the agent. The arm gets agent->effectors() effectors.
  TickLoop(std::unique_ptr<engine::Agent> agent, const TickLoopConfig& config);
  ~TickLoop();  // Stop()s and joins.
  TickLoop(const TickLoop&) = delete;
  TickLoop& operator=(const TickLoop&) = delete;

  // Makes every learning input durable before it is applied and
  // acknowledged (docs/storage.md §9b): Apply appends it to `journal` (type,
  // --id key, daemon/input_codec.h payload with the apply tick) and, if the
  // append fails, replies "cannot persist input: ..." (kNoSpace / kIOError)
  // and applies nothing; the next input retries. In realtime mode the ticks
  // that run without input are journaled as idle records every
  // kIdleRecordTicks ticks. `journal` must outlive the loop.
  // REQUIRES: before Start(); called at most once.
  void AttachJournal(storage::Journal* journal) noexcept { journal_ = journal; }
  static constexpr uint64_t kIdleRecordTicks = 6;  // ~109 ms
  // Stepped mode: how often a tick the agent refused (its trees cannot grow)
  // is tried again; status, watch and the queries keep being answered.
  static constexpr std::chrono::milliseconds kRefusedTickRetry{10};
  // Realtime with a journal: inputs taken at tick t are journaled (one
  // AppendBatch: all or none) for tick t + kJournalLeadTicks and applied
  // there (~54 ms later). The append and its fdatasync run on a helper thread
  // meanwhile, so a slow disk costs a deadline only when it takes longer than
  // that; the tick thread then waits for it at that tick (durable before
  // applied, as in stepped mode). One batch is in flight at a time (inputs
  // arriving meanwhile form the next); while it is, no idle record is
  // written (its records cover the ticks before them) and snapshot controls
  // wait, and a batch stops before an input queued after a pending control.
  static constexpr uint64_t kJournalLeadTicks = 3;

  // Re-applies the journal's records with seq > after_seq through the same
  // code path as live inputs (Apply, and the ticks between them), rebuilding
  // the idempotency keys; nothing is re-journaled and no completion fires.
  // The agent must be in the state it had when record after_seq + 1 was
  // journaled (for after_seq = 0: a fresh agent). Returns the number of
  // records in *records. kCorruption for a record that cannot be decoded or
  // lies before the agent's tick (the state is then part-replayed: the
  // caller must not serve it). REQUIRES: before Start().
  Status Replay(const storage::Journal& journal, uint64_t after_seq, uint64_t* records);

  // Snapshots through the store (docs/storage.md §9c). REQUIRES: before
  // Start(), after AttachJournal(); called at most once.
  void AttachSnapshots(SnapshotBinding binding);
  // Loads the loop and agent state of a snapshot row (restart recovery:
  // the live files already hold the row's trees; Restore did that). Checks
  // that the result's state_hash equals the row's. REQUIRES: before Start().
  Status LoadSnapshot(const storage::SnapshotRow& row);

  // Queues a snapshot of the whole state (trees, agent blob, loop state,
  // idempotency keys, journal position), captured between two ticks on the
  // tick thread and written by a writer thread; done gets
  // {id, label, kind, tick, state_hash, journal_seq, bytes, written_bytes,
  // pages_total, pages_examined, pages_written, arena_bytes_marked,
  // capture_ms (the tick thread was held that long; flush_ms, files_ms and
  // meta_ms are parts of it), commit_ms, snapshots_deleted,
  // segments_deleted}. Thread-safe.
  void SnapshotCreate(std::string label, std::string kind, SnapshotDone done);
  // Queues a rollback to snapshot id: the current state is snapshotted first
  // (kind "pre-rollback", label "pre-rollback-<id>"), then the snapshot's
  // trees, agent and loop state become live. done gets {snapshot, undo,
  // tick, state_hash, ms}. Thread-safe.
  void SnapshotRollback(uint64_t id, SnapshotDone done);
  // Waits for a snapshot being written (tests, shutdown). Tick thread or
  // before Start()/after Stop() only.
  void WaitForWriter();
  // The store (nullptr = none); its methods are thread-safe.
  storage::SnapshotStore* snapshot_store() const noexcept { return snap_.store; }
  // The head snapshot id (0 = none), readable from any thread.
  uint64_t head_id() const noexcept { return head_id_.load(); }
  // The loop's own state (not the agent's) as a versioned blob: simulated arm
  // pose and petal phase, imposed action and ticks left, pending reward,
  // buffered audio, idempotency keys. Tick thread (or before Start()).
  std::string SaveLoopState() const;
  Status LoadLoopState(std::string_view blob);

  void Start();
  // Asks the thread to stop after the current tick, waits for it and returns
  // the status of Agent::Flush(). Idempotent (later calls return the same).
  Status Stop();

  // Queues a learning input. Thread-safe; never blocks on the tick thread's work.
  // REQUIRES: the input is valid (the session checked ranges and audio).
  void Submit(Input input);
  // Runs fn(status_json) on the tick thread between ticks. Thread-safe.
  void Query(std::function<void(const nlohmann::json&)> fn);

  // Real audio samples queued or buffered and not yet ticked (for admission).
  uint64_t backlog_samples() const noexcept { return backlog_.load(std::memory_order_relaxed); }
  const TickLoopConfig& config() const noexcept { return config_; }
  int effectors() const noexcept { return effectors_; }
  const sim::ArmConfig& arm_config() const noexcept { return arm_.config(); }
  TelemetryRing& ring() noexcept { return ring_; }
  // Called on the tick thread after every tick (e.g. to post a watch fan-out);
  // set before Start(). Must not block.
  void set_on_tick(std::function<void()> fn) { on_tick_ = std::move(fn); }
  // steady_clock time of the tick thread's last loop iteration (watchdog).
  std::chrono::steady_clock::time_point heartbeat() const noexcept;

 private:
  struct PendingAudio {
    uint64_t end = 0;         // cumulative sample index one past its last sample
    uint64_t first_tick = 0;
    Completion done;
    bool want_executed = false;
    bool until_idle = false;
    bool ended_idle = false;  // until_idle: cut short because the arm went idle
    std::vector<int> executed;  // want_executed: executed action of each tick from first_tick
  };
  struct Segment {
    std::vector<float> data;  // real audio, or empty for zeros
    uint64_t zeros = 0;
    size_t pos = 0;           // samples of this segment already consumed
    bool until_idle = false;  // zeros of a silence "until idle" (Input::until_idle)
    bool moved = false;       // until_idle: the arm moved at one of its ticks
    uint64_t end = 0;         // cumulative sample index one past its last sample
    uint64_t remaining() const { return data.empty() ? zeros - pos : data.size() - pos; }
  };

  // Realtime accounting of where each grid period goes (docs/daemon.md
  // "Where a tick's time goes"). Costs between two ticks accumulate in
  // pre_; RunTick moves them into the tick's record.
  struct Between {
    int64_t wake_us = 0;      // the sleep's wake-up came this late after the tick's start time
    int64_t lock_us = 0;      // waiting for mu_ (outside the sleep)
    int64_t journal_us = 0;   // journal appends (inputs and idle records)
    int64_t queries_us = 0;   // status queries answered
    int64_t controls_us = 0;  // snapshot controls and writer results
    int64_t complete_us = 0;  // audio completions fired
    bool slept = false;       // the loop slept before this tick (false: caught up back to back)
  };
  struct MissRecord {
    uint64_t tick = 0;
    int64_t scheduled_us = 0; // the tick's scheduled start, steady clock (CLOCK_MONOTONIC) in µs
    int64_t late_us = 0;      // start minus scheduled start
    int64_t overrun_us = 0;   // end minus the next tick's scheduled start
    Between pre;
    int64_t step_us = 0;
    int64_t publish_us = 0;   // telemetry ring push + on_tick (the watch fan-out's post)
    int64_t ring_us = 0;      //   of which the ring push
    int64_t step_cpu_us = 0;  // the tick thread's CPU time in the step (step_us - this: not running)
    // Tick thread, from the previous tick's start to this tick's end (getrusage).
    int64_t minor_faults = 0, major_faults = 0, vol_switches = 0, invol_switches = 0;
    const char* cause = "";
  };
  static const char* MissCause(const MissRecord& m);
  nlohmann::json MissJson(const MissRecord& m) const;

  void Run();
  // Stepped mode, replay, and no journal: duplicate check, journal append
  // (synchronous), ApplyDurable.
  void Apply(Input& in);
  // Answers a duplicate key (true) or returns false.
  bool AnswerDuplicate(Input& in);
  // The outcome of in's append: false = refused and answered.
  bool Journaled(Input& in, const StatusOr<uint64_t>& seq, uint64_t tick);
  // Applies an input that is journaled (or needs no journal) at this tick.
  void ApplyDurable(Input& in);
  // Realtime: takes waiting_ inputs in order (duplicates answered, without a
  // journal applied now); with a journal, the next ones become one batch
  // whose append runs on a helper thread (none while a batch is in flight).
  void StartRealtimeInputs();
  // Waits for the in-flight batch (at its tick) and applies or refuses it.
  void FinishRealtimeInput(bool run_controls);
  // Shutdown, when refused ticks (the trees cannot grow) kept the loop from
  // the in-flight batch's tick: waits for its append and answers its
  // journaled inputs as persisted, to be applied by the replay after the
  // restart, without applying them.
  void HoldInflightForRestart();
  // Stepped: runs every whole hop buffered (retrying refused ticks every
  // kRefusedTickRetry, answering queries). False when a stop request ended
  // it with whole hops still buffered.
  bool DrainSteppedHops();
  // Realtime, between ticks with no batch in flight: the controls that may
  // run, then the next inputs.
  void PumpRealtime();
  // Runs one tick. False when the agent refused it because its trees cannot
  // grow (kNoSpace/kIOError; state unchanged): then nothing is consumed or
  // moved either (the hop stays buffered, the arm, the imposed action and
  // the reward wait), so the same tick runs at the next try, as a replay of
  // the journal runs it. Another refusal (malformed audio) consumes the hop
  // as a tick with no action, as before, and counts as run.
  bool RunTick(int64_t lateness_us);
  // Copies the next hop (up to kHopSamples samples from the buffer, zero
  // padded) without consuming it; returns how many came from the buffer.
  size_t PeekHop(float* out) const;
  void ConsumeHop(size_t got);  // consumes what PeekHop returned
  // After a tick with executed action `executed`: cut the front "until idle"
  // silence short if this tick ended the arm's movement.
  void EndSilenceIfIdle(int executed);
  void FireAudioCompletions(bool stepped_tail);
  // The reply of an audio input (say, silence) at the current tick; moves
  // its executed actions out.
  nlohmann::json AudioReply(PendingAudio& p) const;
  void AnswerQueries();
  nlohmann::json BuildStatus();
  void FailAll(std::vector<Input>& inputs);
  bool stop_requested();
  // Realtime: journals the ticks run since journaled_tick_ as one idle record.
  void JournalIdleTicks(bool force);
  // Snapshot internals (tick_loop_snapshot.cc), all on the tick thread.
  // Runs the writer results, then the queued controls in order, each only
  // once every input queued before it has been applied (inputs_passed_ has
  // reached its mark): a snapshot or rollback requested after an input never
  // overtakes it (docs/storage.md §11 known problem 5). The rest stay queued.
  void RunControls();
  bool PushControl(std::function<void()> fn);  // false when closing
  void RunWriterResults();
  bool closing();
  // Why a snapshot or rollback cannot run now (shutting down, no store), or Ok.
  Status SnapshotRefusal();
  void DoSnapshotCreate(const std::string& label, const std::string& kind, const SnapshotDone& done);
  void DoRollback(uint64_t id, const SnapshotDone& done);
  // Chunk checksums of the live IHDR arenas ("<tree>/<file>" -> the side
  // file's table), as of the head.
  using ArenaSums = std::map<std::string, std::vector<uint64_t>>;
  // The live files as PagedFiles with what changed since the head marked
  // dirty (arenas: by chunk-checksum diff against sums_base_; the rest:
  // everything). *sums_now gets the arenas' current tables.
  StatusOr<std::vector<std::unique_ptr<storage::PagedFile>>> OpenLiveFiles(ArenaSums* sums_now = nullptr,
                                                                           uint64_t* arena_bytes_marked = nullptr);
  // sums_base_ = the live arenas' tables (the live files equal the head).
  void ResetArenaSums();
  // *state_hash = Agent::StateHash() (read from the agent blob).
  std::string BuildAppMeta(uint64_t* state_hash) const;
  storage::SnapshotMeta CurrentMeta(const std::string& label, const std::string& kind) const;
  Status LoadAppMeta(std::string_view app_meta, uint64_t expect_hash);
  // Checks a loop blob made at tick expect_tick; applies it only if apply.
  Status ParseLoopState(std::string_view blob, uint64_t expect_tick, bool apply);
  void AfterCommit(uint64_t head_journal_seq);

  storage::Journal* journal_ = nullptr;
  bool replaying_ = false;
  struct InFlight {
    std::vector<Input> inputs;          // in order, one AppendBatch
    uint64_t tick = 0;                  // the records' (and the apply) tick
    std::future<StatusOr<uint64_t>> seq;  // the helper's Append
  };
  std::unique_ptr<InFlight> inflight_;  // tick thread
  std::deque<Input> waiting_;           // tick thread: realtime inputs behind it
  uint64_t journal_seq_seen_ = 0;       // journal last_seq when the append started (status)
  uint64_t journaled_tick_ = 0;    // ticks before this are covered by journal records
  uint64_t persist_errors_ = 0;    // inputs refused because the journal append failed
  uint64_t idle_errors_ = 0;       // idle records that could not be appended
  std::string persist_error_;      // the last append error ("" after a success)
  uint64_t replayed_ = 0;          // records replayed at start
  std::unique_ptr<engine::Agent> agent_;
  const TickLoopConfig config_;
  const int effectors_;
  sim::Arm arm_;
  TelemetryRing ring_;
  std::function<void()> on_tick_;

  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Input> inputs_;                                     // GUARDED_BY(mu_)
  std::vector<std::function<void(const nlohmann::json&)>> queries_;  // GUARDED_BY(mu_)
  bool stop_ = false;                                             // GUARDED_BY(mu_)
  std::atomic<bool> has_queries_{false};
  std::atomic<uint64_t> backlog_{0};
  std::atomic<int64_t> heartbeat_ns_{0};

  struct Control {
    uint64_t after = 0;  // inputs_queued_ when it was pushed
    std::function<void()> fn;
  };
  std::vector<Control> controls_;                                 // GUARDED_BY(mu_)
  uint64_t inputs_queued_ = 0;  // GUARDED_BY(mu_): inputs accepted by Submit
  uint64_t inputs_passed_ = 0;  // tick thread: of those, applied (or refused by Apply), in order
  std::vector<std::function<void()>> writer_results_;            // GUARDED_BY(mu_)
  std::atomic<bool> has_controls_{false};  // controls_ or writer_results_ non-empty
  bool closing_ = false;  // GUARDED_BY(mu_) (written once, at shutdown); read on the tick thread
  SnapshotBinding snap_;
  std::atomic<uint64_t> head_id_{0};
  std::atomic<bool> timer_pending_{false};
  ArenaSums sums_base_;            // tick thread: the arenas' chunk checksums as of the head  // a "timer" snapshot is queued or being written
  std::thread writer_;             // commits the last capture
  std::thread buffer_warmer_;      // SnapshotStore::PrepareCaptureBuffer at attach (joined by Stop)
  uint64_t snapshots_taken_ = 0;   // by this process
  uint64_t snapshots_committed_ = 0;  // writer thread only (writers are joined in turn)
  uint64_t snapshot_errors_ = 0;
  std::string snapshot_error_;     // last snapshot failure ("" after a success)
  int arm_phase_ = 0;              // mirrors sim::Arm's petal phase (restore)
  int arm_last_primitive_ = 0;

  std::thread thread_;
  std::mutex stop_mu_;
  bool stopped_ = false;
  Status flush_status_;

  // Tick-thread state (no lock: only the tick thread touches it).
  std::deque<Segment> segments_;
  uint64_t buffered_ = 0;    // samples in segments_
  uint64_t audio_in_ = 0;    // cumulative samples appended
  uint64_t audio_out_ = 0;   // cumulative samples consumed
  std::deque<PendingAudio> pending_audio_;
  int imposed_action_ = 0;
  int imposed_left_ = 0;
  int reward_ = 0;
  IdempotencyKeys keys_;
  std::vector<float> hop_;
  std::vector<uint32_t> step_us_;  // ring of the last step_window step times
  std::vector<int64_t> late_us_;   // realtime lateness, same ring
  std::vector<int64_t> wake_us_;   // realtime: the breakdown of late_us_, same ring
  std::vector<int64_t> pre_us_;    //   (wake-up; journal + queries + controls + completions + lock)
  Between pre_;                    // realtime: costs since the last tick
  Between last_pre_;               // those of the last tick (RunTick moves pre_ here)
  int64_t last_publish_us_ = 0;    // of the last tick
  int64_t last_ring_us_ = 0;
  int64_t last_step_cpu_us_ = 0;   // of the last tick
  struct Usage { int64_t minflt = 0, majflt = 0, nvcsw = 0, nivcsw = 0; };
  Usage usage_at_tick_;            // tick thread's rusage after the last tick
  static Usage ThreadUsage();
  std::vector<MissRecord> misses_recent_;  // ring of the last kMissRecords misses
  size_t miss_pos_ = 0;
  std::map<std::string, uint64_t> miss_causes_;
  static constexpr size_t kMissRecords = 64;
  size_t step_pos_ = 0;
  uint64_t ticks_run_ = 0;         // ticks run by this process
  uint64_t deadline_misses_ = 0;
  uint64_t ticks_skipped_ = 0;
  uint64_t tick_errors_ = 0;
  std::string tick_error_;  // why the last tick was refused; empty once one runs
  uint64_t inputs_applied_ = 0;
  uint64_t duplicates_ = 0;
  std::chrono::steady_clock::time_point t0_;
  uint64_t grid_index_ = 0;        // realtime: the next tick's index on the grid
  // Status cache: recomputed only when something changed.
  uint64_t status_version_ = 1;
  uint64_t cached_version_ = 0;
  uint64_t cached_ticks_ = 0;
  nlohmann::json cached_status_;
};

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_TICK_LOOP_H_
