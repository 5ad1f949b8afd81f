file(GLOB BCS_SOLVER_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)
add_library(bcs_solver STATIC ${BCS_SOLVER_SRC})
target_include_directories(bcs_solver PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${SUITESPARSE_INC} ${LAPACKE_INC} ${GSL_INCLUDE_DIRS})
target_link_libraries(bcs_solver PUBLIC bcs_common ${SUITESPARSE_LIBS} ${LAPACKE_LIB} ${OPENBLAS_LIB} GSL::gsl Threads::Threads ${CMAKE_DL_LIBS} m)
