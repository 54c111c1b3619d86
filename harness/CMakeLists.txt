# pthead_harness: what the integration tests and the benchmarks share, header
# only: a ptheadd on the simulated head in a folder of its own, and a client
# of its socket. Built by neither the daemon nor the tools.
add_library(pthead_harness INTERFACE)
add_library(pthead::harness ALIAS pthead_harness)
target_include_directories(pthead_harness INTERFACE include)
target_link_libraries(pthead_harness INTERFACE pthead::protocol nlohmann_json::nlohmann_json)
