# agent_bench: the whole two-level agent tick at 1e4/1e5/1e6 prototypes per tree
# (figures in docs/agent.md "Benchmark"). One command:
#   build/release/bench/agent/agent_bench --sizes 10000,100000,1000000 --json docs/agent_bench.json
add_executable(agent_bench agent_bench.cc)
target_link_libraries(agent_bench PRIVATE sail_agent nlohmann_json::nlohmann_json CLI11::CLI11)
sail_warnings(agent_bench)

# stress_probe: issue 7 item 7 in process (docs/experiments.md §7, Session 6):
#   taskset -c 1 build/release/bench/agent/stress_probe --wav OUT/sound/all.wav [--corpus DIR --basic ...]
add_executable(stress_probe stress_probe.cc)
target_link_libraries(stress_probe PRIVATE sail_agent sail_audio sail_teacher nlohmann_json::nlohmann_json CLI11::CLI11)
sail_warnings(stress_probe)
