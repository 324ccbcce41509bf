# Writes the version header with the current git commit; run at every build so that a run
# directory always names the code that produced it. The file is rewritten only when it changes.
execute_process(COMMAND git rev-parse --short=12 HEAD WORKING_DIRECTORY ${SRC}
                OUTPUT_VARIABLE GRANFLOW_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT GRANFLOW_GIT_COMMIT)
  set(GRANFLOW_GIT_COMMIT "unknown")
else()
  execute_process(COMMAND git diff --quiet HEAD -- WORKING_DIRECTORY ${SRC} RESULT_VARIABLE dirty ERROR_QUIET)
  if(dirty)
    set(GRANFLOW_GIT_COMMIT "${GRANFLOW_GIT_COMMIT}-dirty")
  endif()
endif()
configure_file(${SRC}/common/version.hpp.in ${OUT} @ONLY)
