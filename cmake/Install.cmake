# `cmake --install build [--prefix P]`: the binaries, the OIIO module, the systemd unit (with
# the installed paths), sysusers.d / tmpfiles.d entries, udev rules, the bundled rigs as
# examples, man pages (help2man, at build time) and bash completion (written by
# `photorig completion bash` from the command tree, at build time).
include(GNUInstallDirs)
if(NOT TARGET photorig OR NOT TARGET photorigd)
  return()
endif()
install(TARGETS photorig photorigd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# core/oiio_loader.cpp looks for the module in ../lib beside the executable.
install(TARGETS photorig_oiio LIBRARY DESTINATION lib)

set(PHOTORIG_BINDIR ${CMAKE_INSTALL_FULL_BINDIR})
set(PHOTORIG_SYSCONFDIR ${CMAKE_INSTALL_FULL_SYSCONFDIR})
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(PHOTORIG_SYSCONFDIR /etc)
endif()
configure_file(${PROJECT_SOURCE_DIR}/capture/systemd/photorigd.service.in
               ${PROJECT_BINARY_DIR}/install/photorigd.service @ONLY)
# systemd, sysusers.d, tmpfiles.d and udev read these under the prefix's lib/ (/usr/lib for
# packages, /usr/local/lib is not read: install with --prefix /usr or link them).
set(PHOTORIG_SYSTEM_LIBDIR lib)
# `cmake --install --prefix P` sets the prefix only at install time: the unit is written again
# then, with the paths under the prefix actually used.
install(CODE "
  set(PHOTORIG_BINDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}\")
  set(PHOTORIG_SYSCONFDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_SYSCONFDIR}\")
  if(CMAKE_INSTALL_PREFIX STREQUAL \"/usr\")
    set(PHOTORIG_SYSCONFDIR /etc)
  endif()
  configure_file(\"${PROJECT_SOURCE_DIR}/capture/systemd/photorigd.service.in\"
                 \"${PROJECT_BINARY_DIR}/install/photorigd.service\" @ONLY)
")
install(FILES ${PROJECT_BINARY_DIR}/install/photorigd.service DESTINATION ${PHOTORIG_SYSTEM_LIBDIR}/systemd/system)
install(FILES ${PROJECT_SOURCE_DIR}/capture/systemd/photorig.sysusers DESTINATION ${PHOTORIG_SYSTEM_LIBDIR}/sysusers.d
        RENAME photorig.conf)
install(FILES ${PROJECT_SOURCE_DIR}/capture/systemd/photorig.tmpfiles DESTINATION ${PHOTORIG_SYSTEM_LIBDIR}/tmpfiles.d
        RENAME photorig.conf)
install(FILES ${PROJECT_SOURCE_DIR}/capture/systemd/60-photorig.rules DESTINATION ${PHOTORIG_SYSTEM_LIBDIR}/udev/rules.d)
foreach(rig arc-8 dome-24 dome-40)
  install(FILES ${PROJECT_SOURCE_DIR}/rig-config/${rig}.yaml DESTINATION ${CMAKE_INSTALL_DATADIR}/photorig/rigs)
endforeach()

# Bash completion, from the built photorig's command tree.
set(completion ${PROJECT_BINARY_DIR}/install/photorig.bash)
add_custom_command(OUTPUT ${completion}
  COMMAND $<TARGET_FILE:photorig> completion bash > ${completion}
  DEPENDS photorig COMMENT "bash completion from photorig's command tree")
set(generated ${completion})
install(FILES ${completion} DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions RENAME photorig)

# Man pages: help2man (Debian package 'help2man', scripts/setup.sh) on each command's --help.
find_program(PHOTORIG_HELP2MAN help2man)
if(PHOTORIG_HELP2MAN)
  set(pages "")
  set(commands info simulate calibrate capture leds fit eval render export bench view demo batch)
  foreach(cmd "" ${commands})
    if(cmd STREQUAL "")
      set(name photorig)
      set(wrapper $<TARGET_FILE:photorig>)
    else()
      set(name photorig-${cmd})
      # help2man runs one program: a wrapper that runs `photorig CMD`.
      set(wrapper ${PROJECT_BINARY_DIR}/install/${name})
      file(GENERATE OUTPUT ${wrapper} CONTENT "#!/bin/sh\nexec \"$<TARGET_FILE:photorig>\" ${cmd} \"$@\"\n"
           FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE WORLD_READ WORLD_EXECUTE)
    endif()
    set(page ${PROJECT_BINARY_DIR}/install/man/${name}.1)
    if(NOT cmd STREQUAL "")
      add_custom_command(OUTPUT ${page}
        COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/install/man
        COMMAND ${PHOTORIG_HELP2MAN} --no-info --no-discard-stderr --version-string=${PROJECT_VERSION}
                --name=${cmd} --output=${page} ${wrapper}
        DEPENDS photorig COMMENT "man page ${name}.1 (help2man)")
    else()
      add_custom_command(OUTPUT ${page}
        COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/install/man
        COMMAND ${PHOTORIG_HELP2MAN} --no-info --no-discard-stderr
                "--name=capture, calibrate, fit and relight materials with a homemade photometric rig"
                --output=${page} ${wrapper}
        DEPENDS photorig COMMENT "man page photorig.1 (help2man)")
    endif()
    list(APPEND pages ${page})
  endforeach()
  set(page ${PROJECT_BINARY_DIR}/install/man/photorigd.1)
  add_custom_command(OUTPUT ${page}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/install/man
    COMMAND ${PHOTORIG_HELP2MAN} --no-info --no-discard-stderr "--name=the photorig capture daemon"
            --output=${page} $<TARGET_FILE:photorigd>
    DEPENDS photorigd COMMENT "man page photorigd.1 (help2man)")
  list(APPEND pages ${page})
  list(APPEND generated ${pages})
  install(FILES ${pages} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1)
else()
  message(STATUS "help2man not found (Debian package 'help2man'): no man pages")
endif()
add_custom_target(photorig_install_files ALL DEPENDS ${generated})
