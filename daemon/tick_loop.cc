#include "daemon/tick_loop.h"

#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <cstring>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string_view>
#include <utility>

#include <spdlog/spdlog.h>

#include "daemon/input_codec.h"
#include "util/hash.h"

namespace sail::daemon {
namespace {

using Clock = std::chrono::steady_clock;

// The grid, exactly: tick i starts at t0 + i * 200/11025 s.
Clock::duration GridOffset(uint64_t i) {
  // i * 200e9 / 11025 without overflow: split i by the sample rate.
  constexpr uint64_t kNsPerRate = uint64_t{engine::kHopSamples} * 1'000'000'000;  // ns of 11025 ticks
  const uint64_t q = i / engine::kSampleRate, r = i % engine::kSampleRate;
  const auto ns = static_cast<int64_t>(q * kNsPerRate + r * kNsPerRate / engine::kSampleRate);
  return std::chrono::duration_cast<Clock::duration>(std::chrono::nanoseconds(ns));
}

int64_t ToUs(Clock::duration d) { return std::chrono::duration_cast<std::chrono::microseconds>(d).count(); }

template <class T>
nlohmann::json Percentiles(std::vector<T> v) {
  if (v.empty()) return {{"p50", 0}, {"p99", 0}, {"max", 0}};
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    size_t i = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size()))) ;
    return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
  };
  return {{"p50", at(0.50)}, {"p99", at(0.99)}, {"max", v.back()}};
}

uint64_t ResidentBytes() {
  std::ifstream f("/proc/self/statm");
  uint64_t size = 0, resident = 0;
  if (!(f >> size >> resident)) return 0;
  return resident * 4096;
}

}  // namespace

const char* ClockName(ClockMode m) noexcept { return m == ClockMode::kRealtime ? "realtime" : "stepped"; }

TickLoop::TickLoop(std::unique_ptr<engine::Agent> agent, const TickLoopConfig& config)
    : agent_(std::move(agent)),
      config_(config),
      effectors_(agent_->effectors()),
      arm_([&] {
        sim::ArmConfig a;
        a.effectors = agent_->effectors();
        return a;
      }()),
      ring_(config.telemetry_capacity),
      keys_(config.idempotency_capacity),
      hop_(engine::kHopSamples, 0.0f) {
  step_us_.reserve(config_.step_window);
  late_us_.reserve(config_.step_window);
  heartbeat_ns_.store(Clock::now().time_since_epoch().count());
}

TickLoop::~TickLoop() { (void)Stop(); }

void TickLoop::Start() { thread_ = std::thread([this] { Run(); }); }

Status TickLoop::Stop() {
  std::lock_guard sl(stop_mu_);
  if (stopped_) return flush_status_;
  {
    std::lock_guard lk(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (writer_.joinable()) writer_.join();  // only if the loop never ran its shutdown
  if (buffer_warmer_.joinable()) buffer_warmer_.join();
  stopped_ = true;
  return flush_status_;
}

void TickLoop::Submit(Input input) {
  if (input.kind == Input::Kind::kAudio) backlog_.fetch_add(input.samples.size());
  {
    std::lock_guard lk(mu_);
    if (!stop_) {
      inputs_.push_back(std::move(input));
      ++inputs_queued_;
      cv_.notify_one();
      return;
    }
  }
  // Stopping: refuse here, outside the lock.
  if (input.kind == Input::Kind::kAudio) backlog_.fetch_sub(input.samples.size());
  if (input.done) input.done({Status::FailedPrecondition("saild is shutting down"), true, {}});
}

void TickLoop::Query(std::function<void(const nlohmann::json&)> fn) {
  {
    std::lock_guard lk(mu_);
    queries_.push_back(std::move(fn));
    has_queries_.store(true);
  }
  cv_.notify_one();
}

std::chrono::steady_clock::time_point TickLoop::heartbeat() const noexcept {
  return Clock::time_point(Clock::duration(heartbeat_ns_.load()));
}

bool TickLoop::stop_requested() {
  std::lock_guard lk(mu_);
  return stop_;
}

void TickLoop::AnswerQueries() {
  if (!has_queries_.load()) return;
  std::vector<std::function<void(const nlohmann::json&)>> q;
  {
    std::lock_guard lk(mu_);
    q.swap(queries_);
    has_queries_.store(false);
  }
  if (q.empty()) return;
  const nlohmann::json& s = BuildStatus();
  for (auto& fn : q) fn(s);
}

nlohmann::json TickLoop::BuildStatus() {
  if (cached_version_ == status_version_ && cached_ticks_ == ticks_run_ && !cached_status_.is_null()) {
    return cached_status_;
  }
  nlohmann::json trees = nlohmann::json::array();
  uint64_t memory = 0;
  for (const auto& t : agent_->Trees()) {
    trees.push_back({{"name", t.name},
                     {"prototypes", t.stats.prototypes},
                     {"nodes", t.stats.nodes},
                     {"depth", t.stats.depth}});
    memory += t.stats.memory_bytes;
  }
  nlohmann::json s = {
      {"tick", agent_->tick()},
      {"clock", ClockName(config_.clock)},
      {"frozen", agent_->frozen()},
      {"state_hash", HexU64(agent_->StateHash())},
      {"trees", trees},
      {"step_us", Percentiles(step_us_)},
      {"deadline_misses", deadline_misses_},
      {"memory_bytes", memory},
      {"head", head_id_.load() == 0 ? nlohmann::json(nullptr) : nlohmann::json(std::to_string(head_id_.load()))},
      // Extras (not in the contract's list; documented in docs/protocol.md).
      {"effectors", effectors_},
      {"rss_bytes", ResidentBytes()},
      {"ticks_run", ticks_run_},
      {"tick_errors", tick_errors_},
      {"inputs_applied", inputs_applied_},
      {"duplicates", duplicates_},
      {"idempotency_keys", keys_.size()},
      {"buffered_samples", buffered_},
      {"journal", journal_ == nullptr ? nlohmann::json(nullptr)
                                      : nlohmann::json{{"last_seq", journal_->last_seq()},
                                                       {"replayed", replayed_},
                                                       {"persist_errors", persist_errors_},
                                                       {"idle_errors", idle_errors_},
                                                       {"error", persist_error_}}},
      {"snapshots", snap_.store == nullptr ? nlohmann::json(nullptr)
                                           : nlohmann::json{{"taken", snapshots_taken_},
                                                            {"errors", snapshot_errors_},
                                                            {"error", snapshot_error_},
                                                            {"writing", writer_.joinable()}}},
      {"imposed", {{"action", imposed_left_ > 0 ? imposed_action_ : 0}, {"ticks_left", imposed_left_}}},
  };
  if (config_.clock == ClockMode::kRealtime) {
    const int64_t up = ToUs(Clock::now() - t0_);
    const double expected = static_cast<double>(up) / (kTickSeconds * 1e6);
    s["realtime"] = {
        {"uptime_us", up},
        {"grid_ticks", grid_index_},
        {"expected_ticks", expected},
        // How far the loop is behind the wall clock's grid, in ticks (< 1 = on the grid).
        {"drift_ticks", expected - static_cast<double>(grid_index_)},
        {"lateness_us", Percentiles(late_us_)},
        {"ticks_skipped", ticks_skipped_},
    };
  }
  cached_status_ = std::move(s);
  cached_version_ = status_version_;
  cached_ticks_ = ticks_run_;
  return cached_status_;
}

void TickLoop::Apply(Input& in) {
  if (!in.key.empty()) {
    if (auto t = keys_.Find(in.key)) {
      ++duplicates_;
      if (in.kind == Input::Kind::kAudio) backlog_.fetch_sub(in.samples.size());
      if (in.done) {
        in.done({Status::Ok(), false,
                 {{"duplicate", true}, {"applied_tick", *t}, {"tick", agent_->tick()}}});
      }
      return;
    }
  }
  if (journal_ != nullptr && !replaying_) {
    // Durable before applied: a crash after this line replays the input,
    // and a re-send with the same key then finds it already applied.
    const uint64_t t = agent_->tick();
    auto seq = journal_->Append(static_cast<uint8_t>(JournalTypeOf(in)), in.key, EncodeInput(in, t));
    if (!seq.ok()) {
      ++persist_errors_;
      ++status_version_;
      persist_error_ = seq.status().ToString();
      if (persist_errors_ <= 10 || persist_errors_ % 1000 == 0) {
        spdlog::error("cannot persist input ({} refused so far): {}", persist_errors_, persist_error_);
      }
      if (in.kind == Input::Kind::kAudio) backlog_.fetch_sub(in.samples.size());
      if (in.done) {
        in.done({Status(seq.status().code(), "cannot persist input: " + seq.status().message()), false, {}});
      }
      return;
    }
    if (!persist_error_.empty()) {
      spdlog::info("the journal accepts inputs again");
      persist_error_.clear();
    }
    journaled_tick_ = t;
  }
  if (!in.key.empty()) keys_.Insert(in.key, agent_->tick());
  ++inputs_applied_;
  ++status_version_;
  const uint64_t now_tick = agent_->tick();
  switch (in.kind) {
    case Input::Kind::kAudio:
    case Input::Kind::kSilence: {
      // first: the tick that will hold this input's first sample.
      const uint64_t first = now_tick + buffered_ / static_cast<uint64_t>(engine::kHopSamples);
      Segment seg;
      uint64_t n;
      if (in.kind == Input::Kind::kAudio) {
        n = in.samples.size();
        seg.data = std::move(in.samples);
      } else {
        n = in.silence_samples;
        seg.zeros = n;
        seg.until_idle = in.until_idle;
      }
      if (n > 0) {
        buffered_ += n;
        audio_in_ += n;
        seg.end = audio_in_;
        segments_.push_back(std::move(seg));
      }
      PendingAudio p;
      p.end = audio_in_;
      p.first_tick = first;
      p.done = std::move(in.done);
      p.want_executed = in.want_executed;
      p.until_idle = in.until_idle;
      pending_audio_.push_back(std::move(p));
      break;
    }
    case Input::Kind::kImpose:
      imposed_action_ = in.value;
      imposed_left_ = in.value == 0 ? 0 : in.ticks;
      if (in.done) {
        in.done({Status::Ok(), false,
                 {{"tick", now_tick}, {"action", in.value}, {"until_tick", now_tick + static_cast<uint64_t>(imposed_left_)}}});
      }
      break;
    case Input::Kind::kReward:
      reward_ = in.value;
      if (in.done) in.done({Status::Ok(), false, {{"tick", now_tick}, {"value", in.value}}});
      break;
    case Input::Kind::kFreeze:
      agent_->SetFrozen(in.value != 0);
      if (in.done) in.done({Status::Ok(), false, {{"tick", now_tick}, {"frozen", agent_->frozen()}}});
      break;
  }
}

size_t TickLoop::TakeHop(float* out) {
  size_t got = 0;
  while (got < static_cast<size_t>(engine::kHopSamples) && !segments_.empty()) {
    Segment& s = segments_.front();
    const size_t want = static_cast<size_t>(engine::kHopSamples) - got;
    const size_t n = static_cast<size_t>(std::min<uint64_t>(want, s.remaining()));
    if (s.data.empty()) {
      std::fill(out + got, out + got + n, 0.0f);
    } else {
      std::copy(s.data.begin() + static_cast<std::ptrdiff_t>(s.pos),
                s.data.begin() + static_cast<std::ptrdiff_t>(s.pos + n), out + got);
      backlog_.fetch_sub(n);
    }
    s.pos += n;
    got += n;
    if (s.remaining() == 0) segments_.pop_front();
  }
  buffered_ -= got;
  audio_out_ += got;
  std::fill(out + got, out + engine::kHopSamples, 0.0f);
  return got;
}

void TickLoop::EndSilenceIfIdle(int executed) {
  if (segments_.empty()) return;
  Segment& seg = segments_.front();
  // pos == 0: this tick's samples all came before the silence.
  if (!seg.until_idle || seg.pos == 0 || seg.remaining() == 0) return;
  if (executed != 0) {
    seg.moved = true;
    return;
  }
  if (!seg.moved) return;
  // Drop the rest of the silence as if it had never been sent: every later
  // sample moves up by `cut`. (In stepped mode nothing is queued behind it
  // yet: the next input is applied only once this one's hops have run.)
  const uint64_t cut = seg.remaining();
  const uint64_t seg_end = seg.end;
  segments_.pop_front();
  buffered_ -= cut;
  audio_in_ -= cut;
  for (Segment& later : segments_) later.end -= cut;
  for (PendingAudio& p : pending_audio_) {
    if (p.end == seg_end && p.until_idle) p.ended_idle = true;
    if (p.end >= seg_end) p.end -= cut;
  }
}

void TickLoop::RunTick(int64_t lateness_us) {
  const auto start = Clock::now();
  const uint64_t tick_index = agent_->tick();
  TakeHop(hop_.data());
  engine::TickInput in;
  in.audio = hop_;
  in.imposed_action = imposed_left_ > 0 ? imposed_action_ : 0;
  in.reward = reward_;
  in.effector_sensors = arm_.executed();
  engine::TickTelemetry tel;
  Status s = agent_->Tick(in, &tel);
  TelemetryRecord rec;
  if (!s.ok()) {
    ++tick_errors_;
    if (tick_errors_ <= 10 || tick_errors_ % 1000 == 0) {
      spdlog::error("tick {}: agent refused the tick ({} errors so far): {}", agent_->tick(),
                    tick_errors_, s.ToString());
    }
    tel = engine::TickTelemetry{};
    tel.tick = agent_->tick();
  }
  const int executed = arm_.Step(s.ok() ? tel.executed_action : 0);
  for (PendingAudio& p : pending_audio_) {
    if (p.want_executed && tick_index >= p.first_tick) p.executed.push_back(tel.executed_action);
  }
  EndSilenceIfIdle(tel.executed_action);
  // Mirror of sim::Arm's petal phase, which the arm does not expose: a
  // snapshot stores it so that a restored arm continues the same petal.
  if (executed != 0) {
    if (executed != arm_last_primitive_) arm_phase_ = 0;
    arm_phase_ = (arm_phase_ + 1) % arm_.config().steps_per_petal;
    arm_last_primitive_ = executed;
  }
  if (imposed_left_ > 0) --imposed_left_;
  reward_ = 0;
  const auto end = Clock::now();
  const auto step = static_cast<uint32_t>(std::min<int64_t>(ToUs(end - start), UINT32_MAX));
  if (step_us_.size() < config_.step_window) {
    step_us_.push_back(step);
    late_us_.push_back(lateness_us);
  } else {
    step_us_[step_pos_] = step;
    late_us_[step_pos_] = lateness_us;
  }
  step_pos_ = (step_pos_ + 1) % config_.step_window;
  ++ticks_run_;

  rec.t = tel;
  const auto& q = arm_.joints();
  rec.joints = {static_cast<float>(q[0]), static_cast<float>(q[1]), static_cast<float>(q[2])};
  const sim::Point tip = arm_.tip();
  rec.tip_x = static_cast<float>(tip.x);
  rec.tip_y = static_cast<float>(tip.y);
  rec.arm_action = executed;
  rec.step_us = step;
  rec.lateness_us = lateness_us;
  ring_.Push(rec);
  if (on_tick_) on_tick_();
}

nlohmann::json TickLoop::AudioReply(PendingAudio& p) const {
  const uint64_t tick = agent_->tick();
  nlohmann::json r = {{"first_tick", p.first_tick},
                      {"tick", tick},
                      {"ticks", tick > p.first_tick ? tick - p.first_tick : 0},
                      {"pending_samples", p.end > audio_out_ ? p.end - audio_out_ : 0}};
  if (p.want_executed) r["executed"] = std::move(p.executed);
  if (p.until_idle) r["ended"] = p.ended_idle ? "idle" : "max";
  return r;
}

void TickLoop::FireAudioCompletions(bool stepped_tail) {
  while (!pending_audio_.empty()) {
    PendingAudio& p = pending_audio_.front();
    const bool applied = audio_out_ >= p.end;
    // Stepped: only a partial hop is left in the buffer, so nothing more will
    // be ticked until more audio arrives; the input is as applied as it gets.
    const bool tail_only = stepped_tail && p.end - audio_out_ < static_cast<uint64_t>(engine::kHopSamples);
    if (!applied && !tail_only) break;
    if (p.done) p.done({Status::Ok(), false, AudioReply(p)});
    pending_audio_.pop_front();
  }
}

void TickLoop::JournalIdleTicks(bool force) {
  if (journal_ == nullptr || config_.clock != ClockMode::kRealtime) return;
  const uint64_t now = agent_->tick();
  if (now == journaled_tick_ || (!force && now - journaled_tick_ < kIdleRecordTicks)) return;
  // Without an fdatasync (but synced at shutdown): an idle record acknowledges
  // nothing, and the next input's synced append makes it durable with itself.
  // A sync here, ~9 per second on the realtime tick thread, made every slow
  // disk flush a deadline miss (docs/storage.md "Idle records").
  auto seq = journal_->Append(static_cast<uint8_t>(JournalType::kIdle), "",
                              EncodeIdle(journaled_tick_, now - journaled_tick_), /*sync=*/force);
  if (!seq.ok()) {
    // Time cannot be refused; the next idle record covers these ticks too.
    ++idle_errors_;
    if (idle_errors_ <= 10 || idle_errors_ % 1000 == 0) {
      spdlog::error("cannot journal idle ticks ({} failures so far): {}", idle_errors_, seq.status().ToString());
    }
    return;
  }
  journaled_tick_ = now;
}

Status TickLoop::Replay(const storage::Journal& journal, uint64_t after_seq, uint64_t* records) {
  const bool stepped = config_.clock == ClockMode::kStepped;
  uint64_t n = 0;
  replaying_ = true;
  auto run_until = [&](uint64_t until, uint64_t seq) -> Status {
    if (agent_->tick() > until) {
      return Status::Corruption("journal record " + std::to_string(seq) + " belongs at tick " + std::to_string(until) +
                                " but the replayed state is already at tick " + std::to_string(agent_->tick()));
    }
    while (agent_->tick() < until) {
      const uint64_t before = agent_->tick();
      RunTick(0);
      FireAudioCompletions(false);
      if (agent_->tick() == before) return Status::Internal("replay: the agent did not advance at tick " + std::to_string(before));
    }
    return Status::Ok();
  };
  Status st = journal.Replay(after_seq, [&](const storage::JournalRecord& rec) -> Status {
    SAIL_ASSIGN_OR_RETURN(DecodedRecord d, DecodeInput(rec.type, rec.key, rec.payload));
    SAIL_RETURN_IF_ERROR(run_until(d.idle ? d.tick + d.idle_ticks : d.tick, rec.seq));
    if (!d.idle) {
      if (d.input.kind == Input::Kind::kAudio) backlog_.fetch_add(d.input.samples.size());
      Apply(d.input);
      if (stepped) {
        while (buffered_ >= static_cast<uint64_t>(engine::kHopSamples)) {
          RunTick(0);
          FireAudioCompletions(false);
        }
        FireAudioCompletions(true);
      }
    }
    ++n;
    return Status::Ok();
  });
  replaying_ = false;
  journaled_tick_ = agent_->tick();
  replayed_ = n;
  ++status_version_;
  if (records != nullptr) *records = n;
  return st;
}

void TickLoop::FailAll(std::vector<Input>& inputs) {
  for (auto& in : inputs) {
    if (in.kind == Input::Kind::kAudio) backlog_.fetch_sub(in.samples.size());
    if (in.done) in.done({Status::FailedPrecondition("saild is shutting down"), true, {}});
  }
  inputs.clear();
}

void TickLoop::Run() {
  const bool realtime = config_.clock == ClockMode::kRealtime;
  if (realtime && config_.rt_priority > 0) {
    // The tick thread sleeps >95% of the time; a real-time class keeps other
    // processes on a busy machine from delaying its wake-ups.
    sched_param sp{};
    sp.sched_priority = config_.rt_priority;
    const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    if (err != 0) {
      spdlog::info("tick thread stays SCHED_OTHER (SCHED_FIFO {} refused: {})", config_.rt_priority,
                   std::strerror(err));
    } else {
      spdlog::info("tick thread runs SCHED_FIFO priority {}", config_.rt_priority);
    }
  }
  t0_ = Clock::now();
  grid_index_ = 0;
  std::vector<Input> batch;
  bool stopping = false;
  while (!stopping) {
    {
      std::unique_lock lk(mu_);
      auto ready = [&] { return stop_ || !inputs_.empty() || !queries_.empty() || !controls_.empty() ||
                          !writer_results_.empty(); };
      if (realtime) {
        cv_.wait_until(lk, t0_ + GridOffset(grid_index_), ready);
      } else {
        cv_.wait_for(lk, std::chrono::milliseconds(500), ready);
      }
      batch.swap(inputs_);
      stopping = stop_;
    }
    heartbeat_ns_.store(Clock::now().time_since_epoch().count());
    AnswerQueries();
    if (stopping) break;
    RunControls();
    if (realtime) {
      for (auto& in : batch) {
        Apply(in);
        ++inputs_passed_;
        RunControls();  // those queued behind this input
      }
      batch.clear();
      for (auto now = Clock::now(); now >= t0_ + GridOffset(grid_index_); now = Clock::now()) {
        const auto scheduled = t0_ + GridOffset(grid_index_);
        if (now - scheduled > std::chrono::seconds(5)) {
          // Far behind (suspend, debugger): resynchronise instead of a burst.
          const auto behind = static_cast<uint64_t>(
              std::chrono::duration<double>(now - scheduled).count() / kTickSeconds);
          ticks_skipped_ += behind;
          grid_index_ += behind;
          spdlog::warn("realtime loop was {} ticks behind; resynchronised", behind);
          continue;
        }
        RunTick(ToUs(now - scheduled));
        ++grid_index_;
        if (Clock::now() > t0_ + GridOffset(grid_index_)) ++deadline_misses_;
        FireAudioCompletions(false);
        JournalIdleTicks(false);
        AnswerQueries();
        RunControls();
        if (stop_requested()) break;
      }
    } else {
      for (size_t i = 0; i < batch.size(); ++i) {
        Apply(batch[i]);
        while (buffered_ >= static_cast<uint64_t>(engine::kHopSamples)) {
          RunTick(0);
          FireAudioCompletions(false);
          if ((ticks_run_ & 15) == 0) {
            heartbeat_ns_.store(Clock::now().time_since_epoch().count());
            AnswerQueries();
            if (stop_requested()) break;
          }
        }
        FireAudioCompletions(true);
        ++inputs_passed_;
        if (stop_requested()) {
          std::vector<Input> rest(std::make_move_iterator(batch.begin() + static_cast<std::ptrdiff_t>(i + 1)),
                                  std::make_move_iterator(batch.end()));
          FailAll(rest);
          break;
        }
        RunControls();  // those queued behind this input (after its ticks)
      }
      batch.clear();
    }
  }
  // Shutdown: nothing more is applied. Fail what is waiting, then flush.
  {
    std::lock_guard lk(mu_);
    batch.insert(batch.end(), std::make_move_iterator(inputs_.begin()), std::make_move_iterator(inputs_.end()));
    inputs_.clear();
  }
  FailAll(batch);
  // Audio that was applied but not played to its end: with a journal it is
  // persisted (journaled before it was buffered; the buffer is in the loop
  // blob of the shutdown snapshot below, and in the journal replay either
  // way), so it plays after the restart, and its key is remembered. The reply
  // must say so: "not applied" would make a client without --id send it
  // again and teach it twice. Without a journal it is lost: shutting_down.
  for (auto& p : pending_audio_) {
    if (!p.done) continue;
    if (journal_ == nullptr) {
      p.done({Status::FailedPrecondition("saild is shutting down"), true, {}});
      continue;
    }
    nlohmann::json r = AudioReply(p);
    r["persisted"] = true;
    r["resumes_after_restart"] = true;
    p.done({Status::Ok(), false, std::move(r)});
  }
  pending_audio_.clear();
  JournalIdleTicks(true);
  AnswerQueries();
  // A snapshot being written finishes; then, if inputs were journaled after
  // the head, a last snapshot makes the restart start from here.
  WaitForWriter();
  if (snap_.store != nullptr && journal_ != nullptr) {
    auto head = snap_.store->GetHead();
    if (head.ok() && (!head->has_value() || (*head)->journal_seq < journal_->last_seq())) {
      DoSnapshotCreate("", "shutdown", {});
      WaitForWriter();
    }
  }
  {
    // Snapshot requests that came too late are refused (closing_).
    std::vector<Control> late;
    {
      std::lock_guard lk(mu_);
      closing_ = true;
      late.swap(controls_);
      has_controls_.store(false);
    }
    for (auto& c : late) c.fn();
  }
  flush_status_ = agent_->Flush();
  if (!flush_status_.ok()) spdlog::error("flush at shutdown failed: {}", flush_status_.ToString());
}

}  // namespace sail::daemon
