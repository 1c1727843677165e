#include "daemon/tick_loop.h"

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <time.h>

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

int64_t ThreadCpuUs() {
  timespec ts{};
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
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
  const auto t0 = Clock::now();
  std::lock_guard lk(mu_);
  pre_.lock_us += ToUs(Clock::now() - t0);
  return stop_;
}

void TickLoop::AnswerQueries() {
  if (!has_queries_.load()) return;
  const auto t0 = Clock::now();
  std::vector<std::function<void(const nlohmann::json&)>> q;
  {
    std::lock_guard lk(mu_);
    pre_.lock_us += ToUs(Clock::now() - t0);
    q.swap(queries_);
    has_queries_.store(false);
  }
  if (!q.empty()) {
    const nlohmann::json& s = BuildStatus();
    for (auto& fn : q) fn(s);
  }
  pre_.queries_us += ToUs(Clock::now() - t0);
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
      {"tick_error", tick_error_},
      {"inputs_applied", inputs_applied_},
      {"duplicates", duplicates_},
      {"idempotency_keys", keys_.size()},
      {"buffered_samples", buffered_},
      {"journal", journal_ == nullptr ? nlohmann::json(nullptr)
                                      : nlohmann::json{{"last_seq", inflight_ ? journal_seq_seen_ : journal_->last_seq()},
                                                       {"replayed", replayed_},
                                                       {"persist_errors", persist_errors_},
                                                       {"idle_errors", idle_errors_},
                                                       {"in_flight", inflight_ ? inflight_->inputs.size() : 0},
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
        // Where the lateness comes from (docs/daemon.md "Where a tick's time goes").
        {"wake_us", Percentiles(wake_us_)},
        {"between_ticks_us", Percentiles(pre_us_)},
        {"miss_causes", miss_causes_},
    };
    nlohmann::json recent = nlohmann::json::array();
    for (size_t i = 0; i < misses_recent_.size(); ++i) {
      // Oldest first.
      const size_t k = misses_recent_.size() < kMissRecords ? i : (miss_pos_ + i) % kMissRecords;
      recent.push_back(MissJson(misses_recent_[k]));
    }
    s["realtime"]["recent_misses"] = std::move(recent);
  }
  cached_status_ = std::move(s);
  cached_version_ = status_version_;
  cached_ticks_ = ticks_run_;
  return cached_status_;
}

bool TickLoop::AnswerDuplicate(Input& in) {
  if (in.key.empty()) return false;
  auto t = keys_.Find(in.key);
  if (!t) return false;
  ++duplicates_;
  if (in.kind == Input::Kind::kAudio) backlog_.fetch_sub(in.samples.size());
  if (in.done) {
    in.done({Status::Ok(), false, {{"duplicate", true}, {"applied_tick", *t}, {"tick", agent_->tick()}}});
  }
  return true;
}

bool TickLoop::Journaled(Input& in, const StatusOr<uint64_t>& seq, uint64_t tick) {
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
    return false;
  }
  if (!persist_error_.empty()) {
    spdlog::info("the journal accepts inputs again");
    persist_error_.clear();
  }
  journaled_tick_ = tick;
  return true;
}

void TickLoop::Apply(Input& in) {
  if (AnswerDuplicate(in)) return;
  if (journal_ != nullptr && !replaying_) {
    // Durable before applied: a crash after this line replays the input,
    // and a re-send with the same key then finds it already applied.
    const uint64_t t = agent_->tick();
    const auto j0 = Clock::now();
    auto seq = journal_->Append(static_cast<uint8_t>(JournalTypeOf(in)), in.key, EncodeInput(in, t));
    pre_.journal_us += ToUs(Clock::now() - j0);
    if (!Journaled(in, seq, t)) return;
  }
  ApplyDurable(in);
}

void TickLoop::StartRealtimeInputs() {
  if (inflight_) return;
  auto f = std::make_unique<InFlight>();
  while (!waiting_.empty()) {
    // A snapshot control queued before this input must run before it: the
    // batch stops there (the control runs once the inputs ahead have passed).
    uint64_t barrier = UINT64_MAX;
    {
      std::lock_guard lk(mu_);
      if (!controls_.empty()) barrier = controls_.front().after;
    }
    if (inputs_passed_ + f->inputs.size() >= barrier) break;
    Input& in = waiting_.front();
    const bool known = !in.key.empty() && keys_.Find(in.key).has_value();
    const bool in_batch = !in.key.empty() && std::any_of(f->inputs.begin(), f->inputs.end(),
                                                         [&](const Input& o) { return o.key == in.key; });
    // A duplicate is answered in order, so the batch ends before it; a key
    // twice in one batch: the second waits for the first's outcome.
    if ((known || in_batch) && !f->inputs.empty()) break;
    if (known || journal_ == nullptr) {
      Input x = std::move(in);
      waiting_.pop_front();
      if (!AnswerDuplicate(x)) ApplyDurable(x);
      ++inputs_passed_;
      RunControls();
      continue;
    }
    f->inputs.push_back(std::move(in));
    waiting_.pop_front();
  }
  if (f->inputs.empty()) return;
  // The records name the tick they will be applied at, kJournalLeadTicks
  // ahead, so the append and its fdatasync (one for the batch) run on a
  // helper thread while the ticks in between run on time; a replay applies
  // them at the same tick, in the same order.
  f->tick = agent_->tick() + kJournalLeadTicks;
  journal_seq_seen_ = journal_->last_seq();
  // The helper reads f->inputs, which the tick thread leaves alone until get().
  f->seq = std::async(std::launch::async, [j = journal_, p = f.get()]() -> StatusOr<uint64_t> {
    std::vector<std::string> payloads;
    payloads.reserve(p->inputs.size());
    std::vector<storage::Journal::Entry> entries;
    for (const Input& in : p->inputs) payloads.push_back(EncodeInput(in, p->tick));
    for (size_t i = 0; i < p->inputs.size(); ++i) {
      entries.push_back({static_cast<uint8_t>(JournalTypeOf(p->inputs[i])), p->inputs[i].key, payloads[i]});
    }
    return j->AppendBatch(entries);
  });
  inflight_ = std::move(f);
  ++status_version_;  // journal.in_flight
}

void TickLoop::PumpRealtime() {
  if (inflight_) return;
  RunControls();
  StartRealtimeInputs();
}

void TickLoop::FinishRealtimeInput(bool run_controls) {
  const auto j0 = Clock::now();
  StatusOr<uint64_t> seq = inflight_->seq.get();
  pre_.journal_us += ToUs(Clock::now() - j0);
  std::unique_ptr<InFlight> f = std::move(inflight_);
  ++status_version_;  // journal.in_flight
  // Tick f->tick has come (or shutdown ran the ticks up to it). All or none
  // of the batch is durable.
  for (Input& in : f->inputs) {
    if (Journaled(in, seq, f->tick)) ApplyDurable(in);
    ++inputs_passed_;
    if (run_controls) RunControls();  // those queued behind this input
  }
}

void TickLoop::HoldInflightForRestart() {
  StatusOr<uint64_t> seq = inflight_->seq.get();
  std::unique_ptr<InFlight> f = std::move(inflight_);
  spdlog::warn("shutdown: {} journaled input(s) for tick {} not applied (the trees cannot grow at tick {}); "
               "the restart replays them", f->inputs.size(), f->tick, agent_->tick());
  for (Input& in : f->inputs) {
    ++inputs_passed_;
    if (!Journaled(in, seq, f->tick)) continue;
    nlohmann::json r = {{"persisted", true}, {"resumes_after_restart", true}, {"tick", agent_->tick()}};
    if (in.kind == Input::Kind::kAudio || in.kind == Input::Kind::kSilence) {
      const uint64_t n = in.kind == Input::Kind::kAudio ? in.samples.size() : in.silence_samples;
      if (in.kind == Input::Kind::kAudio) backlog_.fetch_sub(n);
      // Where the replay will buffer it: behind what is buffered now.
      r["first_tick"] = f->tick + buffered_ / static_cast<uint64_t>(engine::kHopSamples);
      r["ticks"] = 0;
      r["pending_samples"] = n;
    }
    if (in.done) in.done({Status::Ok(), false, std::move(r)});
  }
}

void TickLoop::ApplyDurable(Input& in) {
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

size_t TickLoop::PeekHop(float* out) const {
  size_t got = 0;
  for (auto it = segments_.begin(); got < static_cast<size_t>(engine::kHopSamples) && it != segments_.end(); ++it) {
    const Segment& s = *it;
    const size_t want = static_cast<size_t>(engine::kHopSamples) - got;
    const size_t n = static_cast<size_t>(std::min<uint64_t>(want, s.remaining()));
    if (s.data.empty()) {
      std::fill(out + got, out + got + n, 0.0f);
    } else {
      std::copy(s.data.begin() + static_cast<std::ptrdiff_t>(s.pos),
                s.data.begin() + static_cast<std::ptrdiff_t>(s.pos + n), out + got);
    }
    got += n;
  }
  std::fill(out + got, out + engine::kHopSamples, 0.0f);
  return got;
}

void TickLoop::ConsumeHop(size_t got) {
  size_t left = got;
  while (left > 0 && !segments_.empty()) {
    Segment& s = segments_.front();
    const size_t n = static_cast<size_t>(std::min<uint64_t>(left, s.remaining()));
    if (!s.data.empty()) backlog_.fetch_sub(n);
    s.pos += n;
    left -= n;
    if (s.remaining() == 0) segments_.pop_front();
  }
  buffered_ -= got;
  audio_out_ += got;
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

bool TickLoop::RunTick(int64_t lateness_us) {
  const auto start = Clock::now();
  const int64_t cpu0 = ThreadCpuUs();
  const uint64_t tick_index = agent_->tick();
  const size_t got = PeekHop(hop_.data());
  engine::TickInput in;
  in.audio = hop_;
  in.imposed_action = imposed_left_ > 0 ? imposed_action_ : 0;
  in.reward = reward_;
  in.effector_sensors = arm_.executed();
  engine::TickTelemetry tel;
  Status s = agent_->Tick(in, &tel);
  if (!s.ok()) {
    ++tick_errors_;
    if (tick_errors_ <= 10 || tick_errors_ % 1000 == 0) {
      spdlog::error("tick {}: agent refused the tick ({} errors so far): {}", agent_->tick(),
                    tick_errors_, s.ToString());
    }
  }
  if (s.code() == StatusCode::kNoSpace || s.code() == StatusCode::kIOError) {
    // Refused before anything changed (a tree cannot grow, engine/agent/
    // agent.h): the hop stays buffered and nothing else moves, so the tick is
    // run again at the next try and the live state stays the journal's.
    ++status_version_;  // tick_errors moved, and ticks_run_ did not
    tick_error_ = s.ToString();
    last_pre_ = pre_;
    pre_ = Between{};
    return false;
  }
  if (!tick_error_.empty()) {
    tick_error_.clear();
    ++status_version_;
  }
  // Any other refusal (malformed audio that got this far) is deterministic:
  // a replay refuses the same hop the same way, so it is consumed as it was.
  ConsumeHop(got);
  TelemetryRecord rec;
  if (!s.ok()) {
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
  last_step_cpu_us_ = ThreadCpuUs() - cpu0;
  const auto step = static_cast<uint32_t>(std::min<int64_t>(ToUs(end - start), UINT32_MAX));
  const int64_t pre_us = pre_.lock_us + pre_.journal_us + pre_.queries_us + pre_.controls_us + pre_.complete_us;
  last_pre_ = pre_;
  pre_ = Between{};
  if (step_us_.size() < config_.step_window) {
    step_us_.push_back(step);
    late_us_.push_back(lateness_us);
    wake_us_.push_back(last_pre_.wake_us);
    pre_us_.push_back(pre_us);
  } else {
    step_us_[step_pos_] = step;
    late_us_[step_pos_] = lateness_us;
    wake_us_[step_pos_] = last_pre_.wake_us;
    pre_us_[step_pos_] = pre_us;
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
  const auto p0 = Clock::now();
  ring_.Push(rec);
  const auto p1 = Clock::now();
  if (on_tick_) on_tick_();
  last_ring_us_ = ToUs(p1 - p0);
  last_publish_us_ = ToUs(Clock::now() - p0);
  return true;
}

TickLoop::Usage TickLoop::ThreadUsage() {
  rusage ru{};
  if (getrusage(RUSAGE_THREAD, &ru) != 0) return {};
  return {ru.ru_minflt, ru.ru_majflt, ru.ru_nvcsw, ru.ru_nivcsw};
}

const char* TickLoop::MissCause(const MissRecord& m) {
  const Between& p = m.pre;
  const int64_t work = p.lock_us + p.journal_us + p.queries_us + p.controls_us + p.complete_us;
  // The part of the start's lateness that none of the measured work explains:
  // after a sleep, the wake-up; without one, the previous ticks' overrun.
  const int64_t rest = std::max<int64_t>(0, m.late_us - work - (p.slept ? p.wake_us : 0));
  const std::pair<const char*, int64_t> parts[] = {
      {"wake_up", p.slept ? p.wake_us : 0},
      {"lock", p.lock_us},
      {"journal", p.journal_us},
      {"queries", p.queries_us},
      {"controls", p.controls_us},
      {"completions", p.complete_us},
      {"step", m.step_us},
      {"publish", m.publish_us},
      {p.slept ? "unexplained" : "catch_up", rest},
  };
  const auto* best = std::max_element(std::begin(parts), std::end(parts),
                                      [](const auto& a, const auto& b) { return a.second < b.second; });
  return best->first;
}

nlohmann::json TickLoop::MissJson(const MissRecord& m) const {
  const Between& p = m.pre;
  return {{"tick", m.tick},
          {"scheduled_us", m.scheduled_us},
          {"cause", m.cause},
          {"late_us", m.late_us},
          {"overrun_us", m.overrun_us},
          {"slept", p.slept},
          {"wake_us", p.wake_us},
          {"lock_us", p.lock_us},
          {"journal_us", p.journal_us},
          {"queries_us", p.queries_us},
          {"controls_us", p.controls_us},
          {"completions_us", p.complete_us},
          {"step_us", m.step_us},
          {"step_cpu_us", m.step_cpu_us},
          {"publish_us", m.publish_us},
          {"ring_us", m.ring_us},
          {"minor_faults", m.minor_faults},
          {"major_faults", m.major_faults},
          {"vol_switches", m.vol_switches},
          {"invol_switches", m.invol_switches}};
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
  if (pending_audio_.empty()) return;
  const auto t0 = Clock::now();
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
  pre_.complete_us += ToUs(Clock::now() - t0);
}

void TickLoop::JournalIdleTicks(bool force) {
  if (journal_ == nullptr || config_.clock != ClockMode::kRealtime) return;
  // The helper owns the journal; the input's record covers these ticks.
  if (inflight_) return;
  const uint64_t now = agent_->tick();
  // now < journaled_tick_ only when refused ticks kept the loop from a held
  // batch's tick (HoldInflightForRestart): its records cover the ticks up to
  // it, and a record going back would make the replay fail.
  if (now <= journaled_tick_ || (!force && now - journaled_tick_ < kIdleRecordTicks)) return;
  // Without an fdatasync (but synced at shutdown): an idle record acknowledges
  // nothing, and the next input's synced append makes it durable with itself.
  // A sync here, ~9 per second on the realtime tick thread, made every slow
  // disk flush a deadline miss (docs/storage.md "Idle records").
  const auto j0 = Clock::now();
  auto seq = journal_->Append(static_cast<uint8_t>(JournalType::kIdle), "",
                              EncodeIdle(journaled_tick_, now - journaled_tick_), /*sync=*/force);
  pre_.journal_us += ToUs(Clock::now() - j0);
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
      if (!RunTick(0)) return Status::IOError("replay: the agent refused tick " + std::to_string(before) + ": " + tick_error_);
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
          if (!RunTick(0)) return Status::IOError("replay: the agent refused tick " + std::to_string(agent_->tick()) + ": " + tick_error_);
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

bool TickLoop::DrainSteppedHops() {
  while (buffered_ >= static_cast<uint64_t>(engine::kHopSamples)) {
    if (!RunTick(0)) {
      // The trees cannot grow: retry until they can. The next input waits
      // (unjournaled), because stepped mode runs an input's hops before the
      // next input applies, and a replay does the same.
      heartbeat_ns_.store(Clock::now().time_since_epoch().count());
      AnswerQueries();
      if (stop_requested()) return false;
      std::this_thread::sleep_for(kRefusedTickRetry);
      continue;
    }
    FireAudioCompletions(false);
    if ((ticks_run_ & 15) == 0) {
      heartbeat_ns_.store(Clock::now().time_since_epoch().count());
      AnswerQueries();
      if (stop_requested()) return buffered_ < static_cast<uint64_t>(engine::kHopSamples);
    }
  }
  return true;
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
  usage_at_tick_ = ThreadUsage();
  while (!stopping) {
    {
      const auto t_lock = Clock::now();
      std::unique_lock lk(mu_);
      // Controls and writer results wait while a journal batch is in flight
      // (they run after it), so they must not end the sleep meanwhile.
      auto ready = [&] { return stop_ || !inputs_.empty() || !queries_.empty() ||
                          (!inflight_ && (!controls_.empty() || !writer_results_.empty())); };
      if (realtime) {
        const auto t_locked = Clock::now();
        pre_.lock_us += ToUs(t_locked - t_lock);
        const auto scheduled = t0_ + GridOffset(grid_index_);
        cv_.wait_until(lk, scheduled, ready);
        if (t_locked < scheduled) {
          // It slept: how late after the tick's start time did it run again
          // (timer slack, scheduling, re-taking mu_)?
          pre_.slept = true;
          const auto t_woken = Clock::now();
          if (t_woken > scheduled) pre_.wake_us = std::max(pre_.wake_us, ToUs(t_woken - scheduled));
        }
      } else {
        cv_.wait_for(lk, std::chrono::milliseconds(500), ready);
      }
      batch.swap(inputs_);
      stopping = stop_;
    }
    heartbeat_ns_.store(Clock::now().time_since_epoch().count());
    AnswerQueries();
    if (stopping) break;
    if (realtime) {
      for (auto& in : batch) waiting_.push_back(std::move(in));
      batch.clear();
      PumpRealtime();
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
        if (inflight_ && agent_->tick() >= inflight_->tick) {
          FinishRealtimeInput(true);
          PumpRealtime();
        }
        const bool ran = RunTick(ToUs(now - scheduled));
        ++grid_index_;
        const auto end = Clock::now();
        const Usage u = ThreadUsage();
        // A refused tick (its trees cannot grow) ran nothing to be late with.
        if (ran && end > t0_ + GridOffset(grid_index_)) {
          ++deadline_misses_;
          MissRecord m;
          m.tick = agent_->tick() - 1;
          m.scheduled_us = ToUs(scheduled.time_since_epoch());
          m.late_us = ToUs(now - scheduled);
          m.overrun_us = ToUs(end - (t0_ + GridOffset(grid_index_)));
          m.pre = last_pre_;
          m.step_us = step_us_[(step_pos_ + config_.step_window - 1) % config_.step_window];
          m.publish_us = last_publish_us_;
          m.ring_us = last_ring_us_;
          m.step_cpu_us = last_step_cpu_us_;
          m.minor_faults = u.minflt - usage_at_tick_.minflt;
          m.major_faults = u.majflt - usage_at_tick_.majflt;
          m.vol_switches = u.nvcsw - usage_at_tick_.nvcsw;
          m.invol_switches = u.nivcsw - usage_at_tick_.nivcsw;
          m.cause = MissCause(m);
          ++miss_causes_[m.cause];
          if (misses_recent_.size() < kMissRecords) {
            misses_recent_.push_back(m);
          } else {
            misses_recent_[miss_pos_] = m;
          }
          miss_pos_ = (miss_pos_ + 1) % kMissRecords;
          ++status_version_;
        }
        usage_at_tick_ = u;
        FireAudioCompletions(false);
        JournalIdleTicks(false);
        AnswerQueries();
        PumpRealtime();
        if (stop_requested()) break;
      }
    } else {
      RunControls();
      for (size_t i = 0; i < batch.size(); ++i) {
        // Whole hops are left over only when a stop came while the trees
        // could not grow (the shutdown snapshot keeps them): they are the
        // previous input's, so they run before this one applies.
        if (!DrainSteppedHops()) {
          std::vector<Input> rest(std::make_move_iterator(batch.begin() + static_cast<std::ptrdiff_t>(i)),
                                  std::make_move_iterator(batch.end()));
          FailAll(rest);
          break;
        }
        Apply(batch[i]);
        DrainSteppedHops();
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
  // Shutdown. An input whose record is being appended is journaled for a
  // tick at most kJournalLeadTicks ahead: run the ticks up to it and apply it
  // as a replay would (its reply must not say "not applied" if the record is
  // durable). Then nothing more is applied: fail what is waiting, then flush.
  bool batch_held = false;
  if (inflight_) {
    while (agent_->tick() < inflight_->tick) {
      if (!RunTick(0)) break;
      FireAudioCompletions(false);
    }
    if (agent_->tick() >= inflight_->tick) {
      FinishRealtimeInput(false);
    } else {
      // The trees cannot grow, so the batch's tick was not reached: applied
      // now it would land on an earlier tick than its record says. The
      // journal keeps it for the replay after the restart, and no shutdown
      // snapshot is taken (its journal position would cover the batch).
      batch_held = true;
      HoldInflightForRestart();
    }
  }
  for (auto& in : waiting_) batch.push_back(std::move(in));
  waiting_.clear();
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
  if (snap_.store != nullptr && journal_ != nullptr && !batch_held) {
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
