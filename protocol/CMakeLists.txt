# pthead_protocol: JSON-RPC 2.0 messages of the daemon's socket. Depends on
# nothing of ours but base.
add_library(pthead_protocol src/jsonrpc.cc)
add_library(pthead::protocol ALIAS pthead_protocol)
target_include_directories(pthead_protocol PUBLIC include)
target_link_libraries(pthead_protocol PUBLIC pthead::base nlohmann_json::nlohmann_json)
pthead_warnings(pthead_protocol)
