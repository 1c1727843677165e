// saild: the sail daemon (contract: docs/daemon.md, docs/protocol.md).
//
//   saild --memory DIR [--socket PATH] [--clock realtime|stepped] [--effectors K]
//         [--ablate ptree|attention|level2|ihdr]... [--tcp 127.0.0.1:PORT --token-file F]
//         [--idle-timeout SECONDS] [--watch-buffer BYTES] [--telemetry-seconds S]
//         [--param NAME=VALUE]...
//
// Threads: main = the I/O thread (io_context: sockets, sessions, signals,
// watchdog); the tick thread (TickLoop: the Agent and the arm); one background
// thread for drawing pictures. SIGTERM/SIGINT: the tick in progress finishes,
// unapplied inputs are refused with shutting_down, the agent is flushed, exit 0.
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <utility>

#include <CLI/CLI.hpp>
#include <boost/asio.hpp>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "daemon/handlers.h"
#include "daemon/notify.h"
#include "daemon/server.h"
#include "daemon/tick_loop.h"
#include "engine/agent/agent.h"
#include "protocol/commands.h"
#include "storage/growth_fault_file_system.h"
#include "storage/journal.h"
#include "storage/live_file_system.h"
#include "storage/snapshot_store.h"
#include "util/env.h"

namespace {

namespace asio = boost::asio;
using namespace sail;

int Die(const std::string& message) {
  std::fprintf(stderr, "saild: %s\n", message.c_str());
  return 1;
}

// Reads the token: the file must not be readable by group or others.
StatusOr<std::string> ReadToken(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return Status::FromErrno(errno, "token file " + path);
  if ((st.st_mode & 077) != 0) {
    return Status::FailedPrecondition("token file " + path + " is accessible by other users (chmod 600 it)");
  }
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  std::string t = ss.str();
  while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ')) t.pop_back();
  if (t.empty()) return Status::InvalidArgument("token file " + path + " is empty");
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"saild: the sail developmental agent daemon"};
  std::string memory, socket_path, clock = "realtime", tcp, token_file, log_level = "info";
  int effectors = 4;
  std::vector<std::string> ablate;
  std::vector<std::string> agent_params;
  double idle_timeout = 300, telemetry_seconds = 600;
  size_t watch_buffer = 256 * 1024;
  int rt_priority = 10;
  double snapshot_every = 0;
  size_t keep = 0;
  uint64_t journal_segment_bytes = 64ull << 20;
  std::string test_faults;
  uint64_t rollback_to = 0;
  app.add_option("--memory", memory, "directory of all persistent state (created if absent)")->required();
  app.add_option("--socket", socket_path, "Unix socket path (default DIR/saild.sock)");
  app.add_option("--clock", clock, "realtime | stepped")->check(CLI::IsMember({"realtime", "stepped"}));
  app.add_option("--effectors", effectors, "K external effectors")->check(CLI::Range(1, protocol::kMaxEffectors));
  app.add_option("--param", agent_params,
                 "agent parameter NAME=VALUE, e.g. value.theta=0.1 (repeatable; names in docs/agent.md)");
  app.add_option("--ablate", ablate, "ptree | attention | level2 | ihdr (repeatable)")
      ->check(CLI::IsMember({"ptree", "attention", "level2", "ihdr"}));
  app.add_option("--tcp", tcp, "also listen on loopback TCP, 127.0.0.1:PORT (needs --token-file)");
  app.add_option("--token-file", token_file, "file holding the TCP token (mode 0600)");
  app.add_option("--idle-timeout", idle_timeout, "seconds a silent client may stay connected")
      ->check(CLI::Range(0.05, 86400.0));
  app.add_option("--watch-buffer", watch_buffer, "unsent bytes after which a watch client is cut off")
      ->check(CLI::Range(size_t{4096}, size_t{1} << 30));
  app.add_option("--telemetry-seconds", telemetry_seconds, "seconds of per-tick telemetry kept for plot/arm")
      ->check(CLI::Range(1.0, 86400.0));
  app.add_option("--rt-priority", rt_priority, "realtime: SCHED_FIFO priority of the tick thread (0 = off)")
      ->check(CLI::Range(0, 99));
  app.add_option("--snapshot-every", snapshot_every, "take a snapshot every SECONDS (0 = only on request)")
      ->check(CLI::Range(0.0, 86400.0 * 365));
  app.add_option("--keep", keep, "retain the newest N snapshots (and the head); 0 = keep all")
      ->check(CLI::Range(size_t{0}, size_t{1} << 30));
  app.add_option("--journal-segment-bytes", journal_segment_bytes, "input journal segment size (default 64 MiB)")
      ->check(CLI::Range(uint64_t{4096}, uint64_t{1} << 34));
  app.add_option("--test-faults", test_faults,
                 "TESTS ONLY: on SIGUSR1 read FILE ('OP ERRNO' lines, OP write|sync|syncdir|rename|create|truncate, "
                 "ERRNO ENOSPC|EIO; empty = none) and inject those faults into the journal and snapshot I/O; OP grow "
                 "fails every growth of the live trees' files");
  app.add_option("--rollback-to", rollback_to,
                 "start from snapshot ID instead of the head (e.g. when the head is damaged); inputs journaled "
                 "after it are not replayed")
      ->check(CLI::Range(uint64_t{1}, UINT64_MAX));
  app.add_option("--log-level", log_level, "trace|debug|info|warn|error");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  auto logger = spdlog::stderr_color_mt("saild");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::from_str(log_level));

  if (!protocol::CommandTableIsSorted() || !daemon::EveryCommandHasAHandler()) {
    return Die("internal error: the command table is unsorted or a command has no handler");
  }
  std::signal(SIGPIPE, SIG_IGN);

  // The memory directory is private to this user: it also holds the socket.
  namespace fs = std::filesystem;
  std::error_code fec;
  fs::create_directories(memory, fec);
  if (fec) return Die("cannot create --memory " + memory + ": " + fec.message());
  if (::chmod(memory.c_str(), 0700) != 0) return Die("chmod 700 " + memory + ": " + std::strerror(errno));
  const std::string lock_path = (fs::path(memory) / "saild.lock").string();
  const int lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (lock_fd < 0) return Die("cannot open " + lock_path + ": " + std::strerror(errno));
  if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) return Die("another saild uses --memory " + memory);
  if (socket_path.empty()) socket_path = (fs::path(memory) / "saild.sock").string();

  daemon::ServerOptions sopt;
  sopt.socket_path = socket_path;
  sopt.idle_timeout = std::chrono::milliseconds(static_cast<int64_t>(idle_timeout * 1000));
  sopt.watch_buffer_bytes = watch_buffer;
  sopt.version = SAIL_VERSION;
  if (!tcp.empty()) {
    const auto colon = tcp.rfind(':');
    if (colon == std::string::npos) return Die("--tcp wants HOST:PORT, got " + tcp);
    sopt.tcp_host = tcp.substr(0, colon);
    if (sopt.tcp_host.size() > 2 && sopt.tcp_host.front() == '[') sopt.tcp_host = sopt.tcp_host.substr(1, sopt.tcp_host.size() - 2);
    int port = 0;
    try {
      port = std::stoi(tcp.substr(colon + 1));
    } catch (const std::exception&) {
      port = -1;
    }
    if (port <= 0 || port > 65535) return Die("--tcp: bad port in " + tcp);
    sopt.tcp_port = static_cast<uint16_t>(port);
    if (token_file.empty()) return Die("--tcp needs --token-file");
    auto token = ReadToken(token_file);
    if (!token.ok()) return Die(token.status().ToString());
    sopt.token = *token;
  }

  // Recovery (docs/storage.md §9c): the durable state is the head snapshot
  // plus the journal records after head.journal_seq. The live files are a
  // cache: they are restored from the head (every page compared), or, with
  // no snapshot yet, rebuilt from the empty state by replaying the journal.
  // Tests only (--test-faults): every journal and snapshot file operation goes
  // through a FaultInjectionEnv whose faults SIGUSR1 reloads from a file.
  std::unique_ptr<FaultInjectionEnv> fault_env;
  if (!test_faults.empty()) fault_env = std::make_unique<FaultInjectionEnv>(Env::Default());
  Env* env = fault_env ? fault_env.get() : Env::Default();
  const std::string journal_dir = (fs::path(memory) / "journal").string();
  const std::string live_dir = (fs::path(memory) / "live").string();
  const std::string store_dir = (fs::path(memory) / "store").string();
  auto store = storage::SnapshotStore::Open(env, store_dir);
  if (!store.ok()) return Die("cannot open the snapshot store " + store_dir + ": " + store.status().ToString());
  storage::JournalOptions jopt;
  jopt.max_segment_bytes = journal_segment_bytes;
  // --rollback-to ID: start from snapshot ID with the journal position at the
  // journal's end (as a rollback does: the inputs after ID's are not replayed;
  // they stay in the journal until compaction). The snapshot is verified
  // first, and the head is moved only after the restore, the load and the
  // replay have succeeded: a start that fails leaves the head (and the journal
  // tail it still needs) as it was.
  std::optional<storage::Head> rollback_head;
  if (rollback_to != 0) {
    auto row = store.value()->Get(rollback_to);
    if (!row.ok()) return Die("--rollback-to " + std::to_string(rollback_to) + ": " + row.status().ToString());
    storage::VerifyReport rep;
    if (Status v = store.value()->Verify(rollback_to, &rep); !v.ok()) {
      return Die("--rollback-to " + std::to_string(rollback_to) + ": the snapshot is damaged: " + v.ToString());
    }
    uint64_t last = row->journal_seq;
    {
      auto j = storage::Journal::Open(env, journal_dir, jopt, nullptr, row->journal_seq + 1);
      if (!j.ok()) return Die("cannot open the input journal " + journal_dir + ": " + j.status().ToString());
      last = std::max(last, j.value()->last_seq());
    }
    rollback_head = storage::Head{rollback_to, last};
  }
  StatusOr<std::optional<storage::Head>> head =
      rollback_head ? StatusOr<std::optional<storage::Head>>(rollback_head) : store.value()->GetHead();
  if (!head.ok()) return Die("cannot read the head snapshot in " + store_dir + ": " + head.status().ToString());
  std::optional<storage::SnapshotRow> head_row;
  if (head->has_value()) {
    const uint64_t hid = (*head)->snapshot_id;
    auto row = store.value()->Get(hid);
    Status rs = row.ok() ? store.value()->Restore(hid, live_dir, /*basis=*/0) : row.status();
    if (!rs.ok()) {
      // Never start from damaged data: say what is damaged and what is intact.
      storage::VerifyReport rep;
      (void)store.value()->Verify(0, &rep);
      std::string intact;
      for (const auto& [id, ok] : rep.intact) {
        if (ok) intact += (intact.empty() ? "" : ", ") + std::to_string(id);
      }
      return Die("cannot restore the head snapshot " + std::to_string(hid) + " into " + live_dir + ": " +
                 rs.ToString() + (intact.empty() ? "; no snapshot is intact"
                                                 : "; intact snapshots: " + intact +
                                                       " (start with --rollback-to ID to use one)"));
    }
    head_row = std::move(*row);
  }
  storage::JournalTail tail;
  const uint64_t head_seq = head_row ? (*head)->journal_seq : 0;
  auto journal = storage::Journal::Open(env, journal_dir, jopt, &tail, head_seq + 1);
  if (!journal.ok()) return Die("cannot open the input journal " + journal_dir + ": " + journal.status().ToString());
  if (tail.kind != storage::JournalTail::Kind::kClean) {
    spdlog::warn("journal: cut a {} tail of {} bytes after seq {} in {}", storage::JournalTailKindName(tail.kind),
                 tail.dropped_bytes, tail.last_seq, tail.segment);
  }
  if (journal.value()->last_seq() > head_seq && journal.value()->first_seq() > head_seq + 1) {
    return Die("the input journal in " + journal_dir + " starts at seq " +
               std::to_string(journal.value()->first_seq()) + " but the state to replay it onto ends at seq " +
               std::to_string(head_seq) + (head_row ? " (head snapshot " + std::to_string(head_row->id) + ")" : " (no snapshot)"));
  }
  if (journal.value()->last_seq() < head_seq) {
    return Die("the input journal in " + journal_dir + " ends at seq " + std::to_string(journal.value()->last_seq()) +
               " but the head snapshot contains inputs up to seq " + std::to_string(head_seq) + " (journal lost)");
  }
  if (fs::exists(fs::path(memory) / "l1.r")) {
    spdlog::warn("{} holds trees of an older saild (l1.r, ...); they are not used (trees live in {})", memory, live_dir);
  }
  if (!head_row) {
    fs::remove_all(live_dir, fec);
    if (fec) return Die("cannot clear " + live_dir + " for the replay: " + fec.message());
  }

  engine::AgentConfig acfg;
  acfg.effectors = effectors;
  acfg.memory_dir = live_dir;
  // The live trees are a cache of head snapshot + journal: no syncs
  // (storage/live_file_system.h; docs/storage.md §9c).
  acfg.fs = storage::DefaultLiveFileSystem();
  // Tests only (--test-faults, op "grow"): the live trees' growth can fail.
  std::unique_ptr<storage::GrowthFaultFileSystem> growth_faults;
  if (fault_env) {
    growth_faults = std::make_unique<storage::GrowthFaultFileSystem>(storage::DefaultLiveFileSystem());
    acfg.fs = growth_faults.get();
  }
  for (const auto& a : ablate) {
    if (a == "ptree") acfg.ablate.ptree = true;
    if (a == "attention") acfg.ablate.attention = true;
    if (a == "level2") acfg.ablate.level2 = true;
    if (a == "ihdr") acfg.ablate.ihdr = true;
  }
  for (const auto& p : agent_params) {
    const auto eq = p.find('=');
    if (eq == std::string::npos) return Die("--param wants NAME=VALUE, got '" + p + "'");
    if (Status s = engine::SetParam(&acfg.params, p.substr(0, eq), p.substr(eq + 1)); !s.ok()) {
      return Die("--param: " + s.ToString());
    }
  }
  auto agent = engine::Agent::Open(acfg);
  if (!agent.ok()) return Die("cannot open the agent in " + memory + ": " + agent.status().ToString());

  daemon::TickLoopConfig tcfg;
  tcfg.clock = clock == "stepped" ? daemon::ClockMode::kStepped : daemon::ClockMode::kRealtime;
  tcfg.rt_priority = rt_priority;
  tcfg.telemetry_capacity = static_cast<size_t>(telemetry_seconds / daemon::kTickSeconds) + 1;
  daemon::TickLoop loop(std::move(agent).value(), tcfg);
  loop.AttachJournal(journal.value().get());
  daemon::SnapshotBinding sb;
  sb.store = store.value().get();
  sb.env = env;
  sb.live_dir = live_dir;
  sb.keep = keep;
  sb.reopen = [acfg] { return engine::Agent::Open(acfg); };
  loop.AttachSnapshots(std::move(sb));
  if (head_row) {
    if (Status s = loop.LoadSnapshot(*head_row); !s.ok()) {
      if (rollback_head) {
        return Die("--rollback-to " + std::to_string(rollback_to) + ": cannot load the snapshot's state: " +
                   s.ToString() + " (the head is unchanged)");
      }
      return Die("cannot load the state of the head snapshot " + std::to_string(head_row->id) + ": " + s.ToString());
    }
    spdlog::info("restored head snapshot {} (tick {}, journal seq {})", head_row->id, head_row->tick, head_seq);
  }
  {
    uint64_t replayed = 0;
    const auto t0 = std::chrono::steady_clock::now();
    if (Status s = loop.Replay(*journal.value(), head_seq, &replayed); !s.ok()) {
      return Die("cannot replay the input journal " + journal_dir + ": " + s.ToString());
    }
    spdlog::info("journal: replayed {} inputs in {:.1f} s", replayed,
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  if (rollback_head) {
    if (Status h = store.value()->SetHead(*rollback_head); !h.ok()) {
      return Die("--rollback-to " + std::to_string(rollback_to) + ": " + h.ToString());
    }
    spdlog::warn("starting from snapshot {} (--rollback-to): inputs journaled after seq {} are not replayed",
                 rollback_to, head_row->journal_seq);
  }

  asio::io_context io(1);
  daemon::Server server(io, loop, sopt);
  if (Status s = server.Listen(); !s.ok()) return Die(s.ToString());

  bool stopping = false;
  Status flush_status;
  asio::signal_set signals(io, SIGTERM, SIGINT);
  asio::signal_set usr1(io);
  std::function<void()> arm_usr1 = [&] {
    if (!fault_env) return;
    usr1.async_wait([&](const boost::system::error_code& ec, int) {
      if (ec) return;
      std::ifstream f(test_faults);
      std::string op, err, applied;
      fault_env->ClearFaults();
      growth_faults->SetGrowthError(0);
      while (f >> op >> err) {
        static const std::pair<const char*, FaultOp> kOps[] = {
            {"write", FaultOp::kWrite},   {"sync", FaultOp::kSync},     {"syncdir", FaultOp::kSyncDir},
            {"rename", FaultOp::kRename}, {"create", FaultOp::kCreate}, {"truncate", FaultOp::kTruncate}};
        const int e = err == "ENOSPC" ? ENOSPC : err == "EIO" ? EIO : 0;
        if (op == "grow" && e != 0) {
          growth_faults->SetGrowthError(e);
          applied += (applied.empty() ? "" : ", ") + op + " " + err;
        }
        for (const auto& [name, fop] : kOps) {
          if (op == name && e != 0) {
            fault_env->SetError(fop, e);
            applied += (applied.empty() ? "" : ", ") + op + " " + err;
          }
        }
      }
      spdlog::warn("test faults now: {}", applied.empty() ? "none" : applied);
      arm_usr1();
    });
  };
  if (fault_env) {
    usr1.add(SIGUSR1);
    arm_usr1();
  }
  asio::steady_timer watchdog(io);
  asio::steady_timer snapshot_timer(io);
  auto shutdown = [&](const char* why) {
    if (stopping) return;
    stopping = true;
    spdlog::info("{}: stopping (finishing the tick, flushing)", why);
    daemon::NotifyStopping();
    flush_status = loop.Stop();
    watchdog.cancel();
    snapshot_timer.cancel();
    usr1.cancel();
    // Replies posted by the loop's last completions go out before the sessions close.
    asio::post(io, [&] {
      server.CloseAll();
      io.stop();
    });
  };
  signals.async_wait([&](const boost::system::error_code& ec, int sig) {
    if (!ec) shutdown(sig == SIGTERM ? "SIGTERM" : "SIGINT");
  });

  const auto wd = daemon::WatchdogInterval();
  std::function<void()> arm_watchdog = [&] {
    if (!wd) return;
    watchdog.expires_after(*wd / 2);
    watchdog.async_wait([&](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      // Only a live tick thread earns the ping: a hung loop lets systemd restart us.
      if (std::chrono::steady_clock::now() - loop.heartbeat() < *wd) daemon::NotifyWatchdog();
      arm_watchdog();
    });
  };

  std::function<void()> arm_snapshot_timer = [&] {
    if (snapshot_every <= 0) return;
    snapshot_timer.expires_after(std::chrono::milliseconds(static_cast<int64_t>(snapshot_every * 1000)));
    snapshot_timer.async_wait([&](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      loop.SnapshotCreate("", "timer", {});
      arm_snapshot_timer();
    });
  };

  loop.Start();
  arm_watchdog();
  arm_snapshot_timer();
  spdlog::info("saild {} (protocol {}) listening on {}{}; clock {}, {} effectors, memory {}", SAIL_VERSION,
               protocol::kProtocolVersion, socket_path,
               sopt.tcp_port ? " and tcp " + sopt.tcp_host + ":" + std::to_string(*sopt.tcp_port) : "",
               clock, loop.effectors(), memory);
  daemon::NotifyReady("listening on " + socket_path);
  io.run();
  if (!stopping) flush_status = loop.Stop();
  ::close(lock_fd);
  if (!flush_status.ok()) return Die("final flush failed: " + flush_status.ToString());
  spdlog::info("stopped cleanly");
  return 0;
}
