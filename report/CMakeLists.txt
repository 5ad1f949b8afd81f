file(GLOB BCS_REPORT_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)
add_library(bcs_report STATIC ${BCS_REPORT_SRC})
target_include_directories(bcs_report PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${CAIRO_INC})
target_link_libraries(bcs_report PUBLIC bcs_common bcs_mesher PRIVATE ${CAIRO_LIB} m)
