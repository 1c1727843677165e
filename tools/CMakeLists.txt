# sail-ihdr: the regressor on its own (docs/contract.md).
add_executable(sail-ihdr sail_ihdr.cc npy.cc)
target_link_libraries(sail-ihdr PRIVATE sail_ihdr CLI11::CLI11 nlohmann_json::nlohmann_json)
sail_warnings(sail-ihdr)
