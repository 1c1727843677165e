# Audio front end benchmarks (figures in docs/audio.md).
add_executable(audio_bench front_end_bench.cc)
target_link_libraries(audio_bench PRIVATE sail_audio benchmark::benchmark)
sail_warnings(audio_bench)
