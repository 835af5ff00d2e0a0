photorig_add_test(MODULE cli NAME info SRCS info_test.cpp LINK photorig_core nlohmann_json::nlohmann_json)
add_dependencies(test_cli_info photorig)
photorig_add_test(MODULE cli NAME hardening SRCS hardening_test.cpp LINK photorig_core nlohmann_json::nlohmann_json
                  TIMEOUT 900)
add_dependencies(test_cli_hardening photorig)
photorig_add_test(MODULE cli NAME flat_field SRCS flat_field_test.cpp LINK photorig_core nlohmann_json::nlohmann_json)
add_dependencies(test_cli_flat_field photorig)
photorig_add_test(MODULE cli NAME commands SRCS commands_test.cpp LINK photorig_core)
add_dependencies(test_cli_commands photorig photorigd)
