file(GLOB BCS_MESHER_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(bcs_mesher STATIC ${BCS_MESHER_SRC})
target_include_directories(bcs_mesher PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${GMSH_INC})
target_link_libraries(bcs_mesher PUBLIC bcs_common PRIVATE ${GMSH_LIB} CGAL::CGAL)
