# Transport of rho and c (solver/transport.c): issue 4.
bcs_add_test(test_transport_space SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_transport_space.c
             LIBS bcs_solver bcs_common TIMEOUT 120)
bcs_add_test(test_transport_time SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_transport_time.c
             LIBS bcs_solver bcs_common TIMEOUT 120)
# Timing helper (not a test): build-*/tests/test_transport_bench N order
add_executable(test_transport_bench ${CMAKE_CURRENT_SOURCE_DIR}/test_transport_bench.c)
target_link_libraries(test_transport_bench PRIVATE bcs_solver bcs_common m)
# Cytokine-enhanced migration of harbin2025 (D_rho(phi, c), issue 8): kernel and Newton
# Jacobian against finite differences, Newton convergence, same bits at zero amplitude.
bcs_add_test(test_transport_cyt SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/test_transport_cyt.c
             LIBS bcs_solver bcs_common TIMEOUT 300)
