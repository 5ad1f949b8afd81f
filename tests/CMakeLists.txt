# Every area registers its tests in tests/<area>.cmake with bcs_add_test().
# Tests use cmocka; CTest prints the pass/fail count.
function(bcs_add_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS;ARGS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_include_directories(${name} PRIVATE ${CMOCKA_INC} ${CMAKE_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE ${T_LIBS} ${CMOCKA_LIB} m)
  add_test(NAME ${name} COMMAND ${name} ${T_ARGS} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  set_tests_properties(${name} PROPERTIES TIMEOUT ${T_TIMEOUT}
    ENVIRONMENT "BCS_SOURCE_DIR=${CMAKE_SOURCE_DIR};BCS_BINARY_DIR=${CMAKE_BINARY_DIR};BCS_SHARED_DIR=${CMAKE_SOURCE_DIR}/../shared;BCSPLAN=$<TARGET_FILE:bcsplan>")
endfunction()

file(GLOB BCS_TEST_CMAKES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cmake)
foreach(f ${BCS_TEST_CMAKES})
  include(${f})
endforeach()
