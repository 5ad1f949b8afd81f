# Cohort studies (issue 10): design files, the row runner, collection, Slurm scripts.
file(GLOB BCS_COHORT_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)
add_library(bcs_cohort STATIC ${BCS_COHORT_SRC})
target_include_directories(bcs_cohort PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${JSONC_INC} ${GSL_INCLUDE_DIRS})
target_link_libraries(bcs_cohort PUBLIC bcs_pipeline bcs_report bcs_common GSL::gsl m)
