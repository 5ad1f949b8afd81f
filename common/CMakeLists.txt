file(GLOB BCS_COMMON_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)
add_library(bcs_common STATIC ${BCS_COMMON_SRC})
target_include_directories(bcs_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${HDF5_C_INCLUDE_DIRS} ${JSONC_INC})
target_link_libraries(bcs_common PUBLIC ${HDF5_C_LIBRARIES} ${JSONC_LIB} m)
