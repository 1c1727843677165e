# ihdr_bench: IHDR vs brute force vs hnswlib vs FAISS IndexHNSWFlat, on speech
# contexts and synthetic clustered 540-d data, at 1e4/1e5/1e6 prototypes.
# One command (docs/ihdr.md "Benchmark"):
#   OMP_NUM_THREADS=1 build/release/bench/ihdr/ihdr_bench --json docs/ihdr_bench.json
add_executable(ihdr_bench ihdr_bench.cc)
target_link_libraries(ihdr_bench PRIVATE sail_ihdr sail_audio faiss nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_options(ihdr_bench PRIVATE -mavx2 -mfma)
sail_warnings(ihdr_bench)

# Item 2 at full size: `build/release/bench/ihdr/ihdr_irrelevant_dims --samples 20000`
add_executable(ihdr_irrelevant_dims irrelevant_dims.cc)
target_link_libraries(ihdr_irrelevant_dims PRIVATE sail_ihdr nlohmann_json::nlohmann_json CLI11::CLI11)
sail_warnings(ihdr_irrelevant_dims)

# What a query's prototype reads cost by memory size (cache vs DRAM, page size),
# apart from IHDR; compiled like the engine (-mavx2 -mfma). docs/ihdr.md "Shortfalls".
#   taskset -c 0 build/release/bench/ihdr/row_fetch_probe --json FILE
add_executable(row_fetch_probe row_fetch_probe.cc)
target_link_libraries(row_fetch_probe PRIVATE nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_options(row_fetch_probe PRIVATE -mavx2 -mfma)
sail_warnings(row_fetch_probe)

# The row sketch's one-off (basis, rebuild at open) and per-call costs
# (docs/ihdr.md "Session 18"); compiled like the engine.
#   taskset -c 0 build/release/bench/ihdr/row_sketch_bench --json FILE
add_executable(row_sketch_bench row_sketch_bench.cc)
target_link_libraries(row_sketch_bench PRIVATE sail_ihdr nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_options(row_sketch_bench PRIVATE -mavx2 -mfma)
sail_warnings(row_sketch_bench)
