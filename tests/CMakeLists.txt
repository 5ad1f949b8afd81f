# Every area registers its tests in tests/<area>.cmake with bcs_add_test().
# Tests use cmocka; CTest prints the pass/fail count.
# Under -DBCS_SANITIZE=ON every test (and the bcsplan it starts) stops at the first report.
if(BCS_SANITIZE)
  set(BCS_SAN_ENV "ASAN_OPTIONS=abort_on_error=1:detect_leaks=1:strict_string_checks=1"
                  "UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1"
                  "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp:print_suppressions=0")
endif()
function(bcs_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;ARGS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${CMOCKA_INC} ${CMAKE_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${T_LIBS} ${CMOCKA_LIB} m)
  add_test(NAME ${name} COMMAND ${name} ${T_ARGS} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  set(bcs_env "BCS_SOURCE_DIR=${CMAKE_SOURCE_DIR};BCS_BINARY_DIR=${CMAKE_BINARY_DIR};BCS_SHARED_DIR=${CMAKE_SOURCE_DIR}/../shared")
  if(TARGET bcsplan)
    list(APPEND bcs_env "BCSPLAN=$<TARGET_FILE:bcsplan>")
  endif()
  list(APPEND bcs_env ${BCS_SAN_ENV})
  set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT} ENVIRONMENT "${bcs_env}")
endfunction()

file(GLOB BCS_TEST_CMAKES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${BCS_TEST_CMAKES})
  include(${f})
endforeach()

# The "fast" label: tests of a few seconds to a minute each (unit tests, the command line,
# short coarse runs), which scripts/test.sh also runs in the sanitizer build (build-asan).
# test_healing (the time loop, BDF2, checkpoint/resume on the box; 83 s under ASan on a loaded
# 2-core machine) and test_transport_time are in it for the solver's own memory checks.
set(BCS_FAST_TESTS test_fem_mesh test_inputs test_cli test_material test_paramset
    test_mesher_unit test_report_metrics test_report_run test_report_model test_stiffness
    test_mech test_transport_space test_transport_cyt test_transport_time test_healing)
foreach(t ${BCS_FAST_TESTS})
  if(TEST ${t})
    set_tests_properties(${t} PROPERTIES LABELS fast)
  endif()
endforeach()
