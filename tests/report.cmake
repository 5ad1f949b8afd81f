# Clinical report stage (report/, issue 5).
#  test_report_metrics : metrics on synthetic fields with known answers (seconds)
#  test_report_run     : synthetic complete and partial run folders; leaves the complete one in
#                        build/tests/report_synth_run for the Chromium check (fixture)
#  test_report_model   : the model section (params.json absent / calibrated / overrides /
#                        uncalibrated / unreadable), V/V0 against the calibration targets, rho and
#                        phi against the porcine histology, data-file citations, no absolute paths
#  test_report_contour : contour-line extraction against analytic fields (x + y: on the line to
#                        round-off, the right length), saddles, NaN cells; the contour map's PNG
#  test_report_html    : report.html in headless Chromium (skips, exit 77, without chromium)
#  test_report_realrun : bcsplan plan --fidelity coarse --until 72 + report (skips, exit 77,
#                        while `bcsplan solve` is not implemented)
# The unit tests compile report/*.c directly (they need only bcs_common and cairo), so they
# build while other stages are being edited; without the mesher's CGAL shim the RMS/Hausdorff
# distances are reported as null there (the library bcs_report enables them).
file(GLOB BCS_REPORT_TEST_SRC CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/report/*.c)
foreach(t test_report_metrics test_report_run test_report_model test_report_contour)
  bcs_add_test(${t} SOURCES ${CMAKE_CURRENT_LIST_DIR}/${t}.c ${BCS_REPORT_TEST_SRC}
               LIBS bcs_common ${CAIRO_LIB} TIMEOUT 300)
  target_include_directories(${t} PRIVATE ${CMAKE_SOURCE_DIR}/report ${CAIRO_INC})
endforeach()
set_tests_properties(test_report_run PROPERTIES FIXTURES_SETUP report_synth_run)
add_test(NAME test_report_html
         COMMAND sh ${CMAKE_CURRENT_LIST_DIR}/report_html_check.sh
                 ${CMAKE_BINARY_DIR}/tests/report_synth_run/report.html
                 ${CMAKE_BINARY_DIR}/tests/report_html_artefacts)
set_tests_properties(test_report_html PROPERTIES FIXTURES_REQUIRED report_synth_run
                     SKIP_RETURN_CODE 77 TIMEOUT 180)
bcs_add_test(test_report_realrun SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_report_realrun.c
             LIBS bcs_common TIMEOUT 900)
set_tests_properties(test_report_realrun PROPERTIES SKIP_RETURN_CODE 77)
add_dependencies(test_report_realrun bcsplan)
